//! `intentmotion ablation`: the paper's ablation rows, each trained on all folds but
//! `--test-fold` and evaluated on it.

use std::path::PathBuf;

use intentmotion_trainer::eval::EvalConfig;
use intentmotion_trainer::model_file::load_predictor;
use intentmotion_trainer::train::History;
use intentmotion_trainer::{ablation, plot, report};

use super::CliResult;
use super::args::{DataArgs, RecipeArgs};
use super::data::load_data;
use super::output::write_file;

/// The arguments of `ablation`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    data: DataArgs,
    #[command(flatten)]
    recipe: RecipeArgs,
    /// A pretrained siMLPe weight file: the "siMLPe" row as is, "+ fine-tune" from it.
    #[arg(long)]
    pretrained: Option<PathBuf>,
    /// Output folder: ablation.json, ablation.md, per-row weight files, loss plot.
    #[arg(long, default_value = "ablation")]
    out: PathBuf,
}

/// Trains and evaluates every row; writes the rows' weight files, the tables and the loss plot.
pub fn run(args: &Args) -> CliResult {
    let Args { data, recipe, pretrained, out } = args;
    let fold = data.test_fold.ok_or("ablation needs --test-fold")?;
    let (dataset, line) = load_data(data)?;
    let (train, test) = dataset.split(fold)?;
    eprintln!("{line}; training on all folds but {fold}, testing on it");
    let pretrained = pretrained.as_deref().map(load_predictor).transpose()?;
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let cfg = recipe.config();
    let eval = EvalConfig { hand: recipe.hand, ..EvalConfig::default() };
    let setup = ablation::Setup {
        train: &train.trials,
        test: &test.trials,
        pretrained: pretrained.as_deref(),
        cfg: &cfg,
        stride: recipe.stride,
        eval: &eval,
        quiet: recipe.quiet,
    };
    let results = ablation::run(&setup, |row| eprintln!("ablation row {:?}", row.name))?;
    let mut rows = Vec::new();
    let mut json_rows = Vec::new();
    for r in &results {
        let name = r.row.name.replace(['+', ' '], "").to_lowercase();
        write_file(&out.join(format!("{name}.imw")), &r.weights.to_weight_file())?;
        let m = report::means(&r.folds);
        json_rows.push(serde_json::json!({
            "row": r.row.name,
            "conditioned": r.row.conditioned,
            "losses": format!("{:?}", r.row.losses),
            "train_seconds": r.history.seconds,
            "mean": m.true_intention,
        }));
        if let Some(t) = m.true_intention {
            rows.push((r.row.name.to_string(), t));
        }
    }
    let baselines = results.first().map(|r| report::means(&r.folds));
    if let Some(b) = &baselines {
        rows.push(("zero-velocity".into(), b.zero_velocity.clone()));
        rows.push(("constant-velocity".into(), b.constant_velocity.clone()));
    }
    let table = report::motion_rows(&rows.iter().map(|(n, m)| (n.clone(), m)).collect::<Vec<_>>());
    let histories: Vec<(String, &History)> =
        results.iter().filter(|r| !r.history.total.is_empty()).map(|r| (r.row.name.to_string(), &r.history)).collect();
    plot::losses(&out.join("loss.png"), &histories)?;
    write_file(&out.join("ablation.md"), table.as_bytes())?;
    let json = serde_json::json!({ "data": line, "test_fold": fold, "rows": json_rows });
    write_file(&out.join("ablation.json"), serde_json::to_string_pretty(&json)?.as_bytes())?;
    println!("{table}");
    Ok(())
}

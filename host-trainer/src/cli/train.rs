//! `intentmotion train`: a predictor or the intention classifier trained on the trials of `--data`.
//!
//! A predictor predicts `--horizon` frames per forward pass (10, the paper's; or 25, one-shot) and
//! trains on 50 + `H`-frame windows; the weight file records the horizon (`frames_out`).

use std::path::PathBuf;

use intentmotion_trainer::model_file::{load_classifier, load_predictor};
use intentmotion_trainer::report;
use intentmotion_trainer::train::{BatchOrder, BatchPlan, TrainConfig, train_classifier, train_predictor};

use super::CliResult;
use super::args::{DataArgs, RecipeArgs};
use super::data::training_trials;
use super::output::{predictor_kind, write_file};

/// The arguments of `train`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    data: DataArgs,
    #[command(flatten)]
    recipe: RecipeArgs,
    /// The weight file to write.
    #[arg(short, long)]
    output: PathBuf,
    /// Also write the loss history (JSON) here.
    #[arg(long)]
    history: Option<PathBuf>,
    /// Train on the batches and reversals in this file instead of the seeded ones (layout:
    /// `BatchPlan` in the library docs; made by `host-trainer/tools/pytorch_lockstep.py order`, for
    /// the 60-frame windows of --horizon 10). Its indices count this run's 50 + H-frame windows.
    #[arg(long)]
    batch_order: Option<PathBuf>,
}

/// Trains, writes the weight file (and the history), and reports the run on stderr.
pub fn run(args: &Args) -> CliResult {
    let Args { data, recipe, output, history, batch_order } = args;
    recipe.check()?;
    let (trials, line) = training_trials(data)?;
    eprintln!("{line}");
    let cfg = recipe.config();
    let plan = match batch_order {
        Some(path) => {
            let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
            Some(BatchPlan::from_bytes(&bytes, cfg.batch).map_err(|e| format!("{}: {e}", path.display()))?)
        }
        None => None,
    };
    let order = plan.as_ref().map_or(BatchOrder::Seeded, BatchOrder::Planned);
    let (bytes, history_data, what) = if recipe.is_classifier() {
        let init = recipe.init.as_deref().map(load_classifier).transpose()?;
        let mut t = train_classifier(&trials, recipe.stride, init.as_deref(), &cfg, order, recipe.quiet)?;
        // The decision threshold, folded into the weights: every reader of the file (host, firmware,
        // int8 tables) then turns its verdict at the same logit margin.
        t.weights.head.logits.bias[1] += recipe.intention_offset();
        let blocks = t.weights.backbone.depth;
        (
            t.weights.to_weight_file_with_note(&recipe.note(&cfg, &line)),
            t.history,
            format!("classifier ({blocks} blocks), {} windows", t.windows),
        )
    } else {
        let init = recipe.init.as_deref().map(load_predictor).transpose()?;
        let cfg = TrainConfig { horizon: recipe.predictor_horizon(init.as_deref())?, ..cfg };
        let t =
            train_predictor(&trials, recipe.stride, recipe.conditioned(), init.as_deref(), &cfg, order, recipe.quiet)?;
        let kind = predictor_kind(&t.weights);
        let (frames, blocks) = (t.weights.horizon.frames(), t.weights.backbone.depth);
        (
            t.weights.to_weight_file_with_note(&recipe.note(&cfg, &line)),
            t.history,
            format!("{kind} ({frames} frames per forward pass, {blocks} blocks), {} windows", t.windows),
        )
    };
    write_file(output, &bytes)?;
    if let Some(path) = history {
        write_file(path, report::history_json(&history_data).to_string().as_bytes())?;
    }
    eprintln!(
        "{what}: {} iterations in {:.1} s ({:.2} it/s), loss {:.4} → {:.4}; wrote {}",
        history_data.total.len(),
        history_data.seconds,
        history_data.total.len() as f64 / history_data.seconds.max(1e-9),
        history_data.head_mean(50),
        history_data.tail_mean(50),
        output.display()
    );
    Ok(())
}

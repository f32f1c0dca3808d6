//! `intentmotion ablation`: the paper's ablation rows × `--seeds`, each run trained on all folds
//! but `--test-fold` and evaluated on it; the table gives each row's mean ± std over the seeds
//! and whether each of the paper's claims holds.
//!
//! Every finished run writes `OUT/runs/<row>-s<seed>.json` (its evaluation, training time and
//! loss curve) and `.imw`; a run whose report exists is not run again, and the table is built
//! from the reports. So a study can be resumed, spread over `--jobs` local processes' worth of
//! runs, or handed to a scheduler: `--print-commands` prints one independent command line per
//! missing run (`--only ROW --seeds SEED`), and `--merge` afterwards builds the table without
//! training anything.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use intentmotion_trainer::ablation::{self, Run, Spread};
use intentmotion_trainer::eval::EvalConfig;
use intentmotion_trainer::model_file::load_predictor;
use intentmotion_trainer::train::History;
use intentmotion_trainer::{plot, report};
use serde_json::{Value, json};

use super::CliResult;
use super::args::{DataArgs, RecipeArgs};
use super::data::load_data;
use super::output::{note, write_file};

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
    /// Output folder: ablation.json, ablation.md, loss plot, and runs/ (one report and weight
    /// file per row and seed).
    #[arg(long, default_value = "ablation")]
    out_dir: PathBuf,
    /// Frames between evaluation windows (1: every window of the test fold; more for screening).
    #[arg(long, default_value_t = 1)]
    eval_stride: usize,
    /// Seeds, comma-separated: every row is trained once per seed (default: --seed).
    #[arg(long, value_delimiter = ',')]
    seeds: Option<Vec<u64>>,
    /// Runs trained at once on this machine (each with --threads threads; progress bars off
    /// when > 1).
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Only this row (by its slug: simlpe, finetune, intention, lc, lvr, lrer).
    #[arg(long)]
    only: Option<String>,
    /// Print one independent command line per run whose report is missing, and exit (for GNU
    /// parallel, a Slurm job array, …); then `--merge` builds the table.
    #[arg(long, conflicts_with = "merge")]
    print_commands: bool,
    /// Train nothing: build the table from the reports in OUT/runs (an error lists the missing ones).
    #[arg(long)]
    merge: bool,
}

/// The flags `--print-commands` replaces in the command lines it prints (with their values).
const PER_RUN_FLAGS: [&str; 4] = ["--seeds", "--jobs", "--only", "--print-commands"];

/// Runs (or prints, or merges) the study, then writes the tables and the loss plot.
pub fn run(args: &Args) -> CliResult {
    let Args { data, recipe, pretrained, out_dir: out, eval_stride, seeds, jobs, only, print_commands, merge } = args;
    let fold = data.test_fold.ok_or("ablation needs --test-fold")?;
    let seeds = seeds.clone().unwrap_or_else(|| vec![recipe.seed]);
    let mut rows = ablation::rows(pretrained.is_some(), recipe.hand);
    if let Some(only) = only {
        rows.retain(|r| r.slug() == *only);
        if rows.is_empty() {
            let slugs: Vec<String> =
                ablation::rows(pretrained.is_some(), recipe.hand).iter().map(|r| r.slug()).collect();
            return Err(format!("--only {only:?}: no such row (rows: {})", slugs.join(", ")).into());
        }
    }
    let runs = ablation::runs(&rows, &seeds);
    let runs_dir = out.join("runs");
    let missing: Vec<Run> = runs.iter().copied().filter(|r| !report_path(&runs_dir, r).exists()).collect();
    if *print_commands {
        for run in &missing {
            println!("{}", command_line(run));
        }
        return Ok(());
    }
    if *merge && !missing.is_empty() {
        let names: Vec<String> = missing.iter().map(Run::stem).collect();
        return Err(format!("--merge: no report yet for {} in {}", names.join(", "), runs_dir.display()).into());
    }
    // The data are read only to train: the tables come from the reports, which name their data.
    if !missing.is_empty() {
        let (dataset, line) = load_data(data)?;
        let (train, test) = dataset.split(fold)?;
        eprintln!("{line}; training on all folds but {fold}, testing on it: {} runs, {} at once", missing.len(), jobs);
        let pretrained = pretrained.as_deref().map(load_predictor).transpose()?;
        std::fs::create_dir_all(&runs_dir).map_err(|e| format!("cannot create {}: {e}", runs_dir.display()))?;
        let cfg = recipe.config();
        let eval = EvalConfig { hand: recipe.hand, stride: *eval_stride, ..EvalConfig::default() };
        let setup = ablation::Setup {
            train: &train.trials,
            test: &test.trials,
            pretrained: pretrained.as_deref(),
            cfg: &cfg,
            stride: recipe.stride,
            eval: &eval,
            quiet: recipe.quiet || *jobs > 1,
        };
        let failures = Mutex::new(Vec::new());
        ablation::run_parallel(&setup, &missing, *jobs, |run, result| {
            let saved = result.map_err(|e| e.to_string()).and_then(|r| save_run(&runs_dir, run, &r, &line));
            match saved {
                Ok(()) => eprintln!("ablation run {} done", run.stem()),
                Err(e) => failures.lock().unwrap_or_else(std::sync::PoisonError::into_inner).push(e),
            }
        });
        let failures = failures.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner);
        if !failures.is_empty() {
            return Err(failures.join("; ").into());
        }
    }
    let table = tables(out, &runs_dir, &rows, &seeds, fold)?;
    println!("{table}");
    Ok(())
}

fn report_path(runs_dir: &Path, run: &Run) -> PathBuf {
    runs_dir.join(format!("{}.json", run.stem()))
}

/// This invocation's command line for one run: the flags of [`PER_RUN_FLAGS`] replaced by
/// `--only ROW --seeds SEED`, each word shell-quoted.
fn command_line(run: &Run) -> String {
    let mut words: Vec<String> = Vec::new();
    let mut args = std::env::args();
    while let Some(arg) = args.next() {
        let flag = arg.split('=').next().unwrap_or_default();
        if PER_RUN_FLAGS.contains(&flag) {
            if !arg.contains('=') && flag != "--print-commands" {
                args.next();
            }
            continue;
        }
        words.push(arg);
    }
    words.extend(["--only".into(), run.row.slug(), "--seeds".into(), run.seed.to_string()]);
    words.iter().map(|w| shell_quote(w)).collect::<Vec<_>>().join(" ")
}

fn shell_quote(word: &str) -> String {
    if !word.is_empty() && word.chars().all(|c| c.is_ascii_alphanumeric() || "-_./=,:+".contains(c)) {
        word.to_string()
    } else {
        format!("'{}'", word.replace('\'', r"'\''"))
    }
}

/// Writes a finished run's weight file and report (`data`: the data source line).
fn save_run(runs_dir: &Path, run: Run, r: &ablation::RowResult, data: &str) -> Result<(), String> {
    let m = report::means(&r.folds);
    let report = json!({
        "data": data,
        "row": run.row.name,
        "slug": run.row.slug(),
        "seed": run.seed,
        "conditioned": run.row.conditioned,
        "losses": format!("{:?}", run.row.losses),
        "train_seconds": r.history.seconds,
        "mean": m.true_intention,
        "baselines": { "zero_velocity": m.zero_velocity, "constant_velocity": m.constant_velocity },
        "loss_total": r.history.total,
    });
    let note = note(&format!(
        "ablation row {:?} (embedding {}{}): {}; data {data}",
        run.row.name,
        if run.row.conditioned { "on" } else { "off" },
        if run.row.train { "" } else { ", the pretrained file as it is" },
        r.config.summary(false)
    ));
    write_file(&runs_dir.join(format!("{}.imw", run.stem())), &r.weights.to_weight_file_with_note(&note))
        .map_err(|e| e.to_string())?;
    let text = serde_json::to_string(&report).map_err(|e| e.to_string())?;
    write_file(&report_path(runs_dir, &run), text.as_bytes()).map_err(|e| e.to_string())
}

fn read_report(runs_dir: &Path, run: &Run) -> Result<Value, String> {
    let path = report_path(runs_dir, run);
    let text = std::fs::read_to_string(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

fn metric(report: &Value, pointer: &str) -> Result<f64, String> {
    report.pointer(pointer).and_then(Value::as_f64).ok_or_else(|| format!("a run report has no number at {pointer}"))
}

/// Builds ablation.md, ablation.json and loss.png from the runs' reports; returns the markdown.
fn tables(out: &Path, runs_dir: &Path, rows: &[ablation::Row], seeds: &[u64], fold: usize) -> Result<String, String> {
    const METRICS: [(&str, &str); 3] =
        [("body", "/mean/body_l2"), ("hand", "/mean/right_hand_l2"), ("final", "/mean/final_frame_body_l2")];
    let mut spreads = Vec::new();
    let mut json_rows = Vec::new();
    let mut histories = Vec::new();
    // The first run's report: the data line and the baselines, the same for every run.
    let mut first = None;
    for &row in rows {
        let reports: Vec<Value> =
            seeds.iter().map(|&seed| read_report(runs_dir, &Run { row, seed })).collect::<Result<_, _>>()?;
        let mut per_metric = Vec::new();
        for (_, pointer) in METRICS {
            let values: Vec<f64> = reports.iter().map(|r| metric(r, pointer)).collect::<Result<_, _>>()?;
            per_metric.push(Spread::of(&values).ok_or("no seeds")?);
        }
        let seconds: Vec<f64> = reports.iter().map(|r| metric(r, "/train_seconds")).collect::<Result<_, _>>()?;
        json_rows.push(json!({
            "row": row.name,
            "seeds": seeds,
            "body_l2": { "mean": per_metric[0].mean, "std": per_metric[0].std },
            "right_hand_l2": { "mean": per_metric[1].mean, "std": per_metric[1].std },
            "final_frame_body_l2": { "mean": per_metric[2].mean, "std": per_metric[2].std },
            "train_seconds": seconds,
        }));
        if let Some(total) = reports.first().and_then(|r| r.get("loss_total")).and_then(Value::as_array) {
            let total: Vec<f32> = total.iter().filter_map(Value::as_f64).map(|v| v as f32).collect();
            if !total.is_empty() {
                histories.push((row.name.to_string(), History { total, ..History::default() }));
            }
        }
        if first.is_none() {
            first = reports.into_iter().next();
        }
        spreads.push((row.name, per_metric[0], per_metric[1], per_metric[2]));
    }
    let first = first.ok_or("no runs")?;
    let line = first.get("data").and_then(Value::as_str).ok_or("a run report has no data line")?;
    let seed_list: Vec<String> = seeds.iter().map(u64::to_string).collect();
    let mut md = format!(
        "{line}; fold {fold}; seeds {}: mean ± std over the seeds\n\n| row | body L2 (m) | right hand L2 (m) | final frame L2 (m) |\n|---|---|---|---|\n",
        seed_list.join(", ")
    );
    for (name, body, hand, last) in &spreads {
        md.push_str(&format!("| {name} | {body} | {hand} | {last} |\n"));
    }
    for (name, key) in [("zero-velocity", "zero_velocity"), ("constant-velocity", "constant_velocity")] {
        let (body, hand) = (
            metric(&first, &format!("/baselines/{key}/body_l2"))?,
            metric(&first, &format!("/baselines/{key}/right_hand_l2"))?,
        );
        md.push_str(&format!("| {name} | {body:.4} | {hand:.4} | |\n"));
    }
    let claim_rows: Vec<(&str, Spread, Spread)> = spreads.iter().map(|&(n, b, h, _)| (n, b, h)).collect();
    let claims = ablation::claims(&claim_rows);
    if !claims.is_empty() {
        md.push_str("\n| claim | body | right hand |\n|---|---|---|\n");
        for (claim, body, hand) in &claims {
            md.push_str(&format!("| {claim} | {body} | {hand} |\n"));
        }
    }
    let json_claims: Vec<Value> = claims
        .iter()
        .map(|(c, b, h)| json!({ "claim": c, "body": b.to_string(), "right_hand": h.to_string() }))
        .collect();
    let history_refs: Vec<(String, &History)> = histories.iter().map(|(n, h)| (n.clone(), h)).collect();
    if !history_refs.is_empty() {
        plot::losses(&out.join("loss.png"), &history_refs)?;
    }
    write_file(&out.join("ablation.md"), md.as_bytes()).map_err(|e| e.to_string())?;
    let json = json!({ "data": line, "test_fold": fold, "seeds": seeds, "rows": json_rows, "claims": json_claims });
    let text = serde_json::to_string_pretty(&json).map_err(|e| e.to_string())?;
    write_file(&out.join("ablation.json"), text.as_bytes()).map_err(|e| e.to_string())?;
    Ok(md)
}

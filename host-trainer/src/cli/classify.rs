//! `intentmotion classify`: the intention in a window, optionally over a labelled rollout.

use std::io::Write as _;
use std::path::PathBuf;

use intentmotion_core::{RolloutScratch, Scratch};
use intentmotion_trainer::model_file::{load_classifier, load_predictor, load_window};

use super::CliResult;
use super::output::join;

/// The arguments of `classify`.
#[derive(clap::Args)]
pub struct Args {
    /// Classifier weight file.
    #[arg(long)]
    weights: PathBuf,
    /// Window CSV: 50 rows × 27 values, oldest first.
    #[arg(long)]
    window: PathBuf,
    /// Also roll out 3 steps with this predictor, labelling each step; prints the step labels and their mode.
    #[arg(long)]
    rollout: Option<PathBuf>,
}

/// Prints `logits,l0,l1` and `class,k`; with `--rollout`, `step_classes,…` and `mode_of_3,k`.
pub fn run(args: &Args) -> CliResult {
    let classifier = load_classifier(&args.weights)?;
    let window = load_window(&args.window)?;
    let class = classifier.classify(&window, &mut Box::new(Scratch::new()));
    let mut out = std::io::stdout().lock();
    writeln!(out, "logits,{}", join(&class.logits))?;
    writeln!(out, "class,{}", class.intention.label())?;
    if let Some(path) = &args.rollout {
        let predictor = load_predictor(path)?;
        let labelled = classifier.rollout_with(&predictor, &window, &mut Box::new(RolloutScratch::new()));
        let steps: Vec<String> = labelled.steps.iter().map(|s| s.intention.label().to_string()).collect();
        writeln!(out, "step_classes,{}", steps.join(","))?;
        writeln!(out, "mode_of_3,{}", labelled.intention.label())?;
    }
    Ok(())
}

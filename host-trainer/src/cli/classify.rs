//! `intentmotion classify`: the intention in a window, optionally over a labelled rollout.

use std::io::Write as _;
use std::path::PathBuf;

use intentmotion_core::{RolloutScratch, Scratch};
use intentmotion_trainer::model_file::{load_classifier, load_predictor, load_window};

use super::CliResult;
use super::args::{end_effector_error, end_effector_of};
use super::output::join;

/// The arguments of `classify`.
#[derive(clap::Args)]
pub struct Args {
    /// Classifier weight file.
    #[arg(long)]
    classifier: PathBuf,
    /// Window CSV: 50 rows × 27 values, oldest first, or × 30 with the end effector in each frame
    /// (needed by a classifier of the gripper's path, its note says "input gripper-path").
    #[arg(long)]
    window: PathBuf,
    /// The robot's end effector at the window's last frame, metres: needed by a classifier that sees
    /// the window from it (its note says "input end-effector"), unless the window's rows carry it
    /// (then it is their last row's, and this flag is refused).
    #[arg(long, value_name = "X,Y,Z", value_parser = super::args::parse_point)]
    end_effector: Option<[f32; 3]>,
    /// Also roll out 3 steps with this predictor weight file, labelling each step; prints the step
    /// labels and their mode.
    #[arg(long)]
    predictor: Option<PathBuf>,
}

/// Prints `logits,l0,l1` and `class,k`; with `--predictor`, `step_classes,…` and `mode_of_3,k`.
pub fn run(args: &Args) -> CliResult {
    let classifier = load_classifier(&args.classifier)?;
    let csv = load_window(&args.window)?;
    let (window, ee) = (&csv.window, end_effector_of(&csv, args.end_effector)?);
    let class = classifier
        .classify(window, ee, &mut Box::new(Scratch::new()))
        .map_err(|e| end_effector_error(&args.classifier, e))?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "logits,{}", join(&class.logits))?;
    writeln!(out, "class,{}", class.intention.label())?;
    if let Some(path) = &args.predictor {
        let predictor = load_predictor(path)?;
        predictor.check_end_effector(ee).map_err(|e| end_effector_error(path, e))?;
        let labelled = classifier.rollout_with(&predictor, window, ee, &mut Box::new(RolloutScratch::new()))?;
        let steps: Vec<String> = labelled.steps.iter().map(|s| s.intention.label().to_string()).collect();
        writeln!(out, "step_classes,{}", steps.join(","))?;
        writeln!(out, "mode_of_3,{}", labelled.intention.label())?;
    }
    Ok(())
}

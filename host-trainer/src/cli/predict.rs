//! `intentmotion predict`: the next 10 or 25 frames of a window, as CSV.
//!
//! The intention is `--intention`, or the classifier's (`--classifier`) for a predictor with an
//! intention embedding; a predictor without one (siMLPe) takes neither.

use std::io::Write as _;
use std::path::PathBuf;

use intentmotion_core::{ClassifierWeights, Frame, Intention, RolloutScratch, Scratch};
use intentmotion_trainer::model_file::{load_classifier, load_predictor, load_window};

use super::CliResult;
use super::args::{end_effector_error, end_effector_of};
use super::output::join;

/// The arguments of `predict`.
#[derive(clap::Args)]
pub struct Args {
    /// Predictor weight file.
    #[arg(long)]
    predictor: PathBuf,
    /// Window CSV: 50 rows × 27 values, oldest first, or × 30 with the end effector in each frame
    /// (needed by a classifier of the gripper's path, its note says "input gripper-path").
    #[arg(long)]
    window: PathBuf,
    /// 0 collaborative, 1 non-collaborative; needed unless --classifier, refused by a siMLPe predictor (no
    /// intention embedding).
    #[arg(long, value_parser = parse_intention)]
    intention: Option<Intention>,
    /// Let this intention classifier choose the intention (with --frames 25: at each of the 3 rollout steps).
    #[arg(long, conflicts_with = "intention")]
    classifier: Option<PathBuf>,
    /// The robot's end effector at the window's last frame, metres: needed by a predictor or a
    /// classifier that sees the window from it (its note says "input end-effector"), unless the
    /// window's rows carry it (then it is their last row's, and this flag is refused).
    #[arg(long, value_name = "X,Y,Z", value_parser = super::args::parse_point)]
    end_effector: Option<[f32; 3]>,
    /// 25 (one forward of a one-shot predictor, else a 3-step autoregressive rollout) or 10 (one
    /// forward of a 10-frame predictor, the first 10 frames of a one-shot one).
    #[arg(long, default_value_t = 25, value_parser = parse_frames)]
    frames: usize,
}

/// `--intention`: `0` or `1`.
fn parse_intention(s: &str) -> Result<Intention, String> {
    match s {
        "0" => Ok(Intention::Collaborative),
        "1" => Ok(Intention::NonCollaborative),
        _ => Err(format!("intention must be 0 (collaborative) or 1 (non-collaborative), not {s:?}")),
    }
}

/// `--frames`: `10` or `25`.
pub fn parse_frames(s: &str) -> Result<usize, String> {
    match s {
        "10" => Ok(10),
        "25" => Ok(25),
        _ => Err(format!("frames must be 10 (one forward) or 25 (one-shot forward or rollout), not {s:?}")),
    }
}

/// Where the intention comes from, once the flags are checked against the predictor.
enum IntentionSource {
    /// `--intention`; for a predictor without an embedding, which ignores it, any.
    Given(Intention),
    /// `--classifier`: the classifier labels the window (each rollout step's window).
    Classifier(Box<ClassifierWeights<f32>>),
}

impl IntentionSource {
    /// The source `args` give a predictor with (`conditioned`) or without an intention embedding.
    fn of(args: &Args, conditioned: bool) -> Result<Self, Box<dyn std::error::Error>> {
        let weights = args.predictor.display();
        match (conditioned, args.intention, &args.classifier) {
            (true, Some(intention), _) => Ok(Self::Given(intention)),
            (true, None, Some(path)) => Ok(Self::Classifier(load_classifier(path)?)),
            (true, None, None) => Err(format!(
                "{weights}: an IntentMotion predictor (with an intention embedding) needs --intention 0 \
                 (collaborative) or 1 (non-collaborative), or --classifier FILE to let a classifier choose"
            )
            .into()),
            (false, None, None) => Ok(Self::Given(Intention::Collaborative)),
            (false, given, _) => {
                let flag = if given.is_some() { "--intention" } else { "--classifier" };
                Err(format!("{weights}: a siMLPe predictor (no intention embedding) takes no {flag}; leave it out")
                    .into())
            }
        }
    }
}

/// Prints the predicted frames, one CSV row of 27 values each (and the classifier's choice on
/// stderr).
pub fn run(args: &Args) -> CliResult {
    let predictor = load_predictor(&args.predictor)?;
    let source = IntentionSource::of(args, predictor.conditioned)?;
    let csv = load_window(&args.window)?;
    let (window, ee) = (&csv.window, end_effector_of(&csv, args.end_effector)?);
    let rollout = args.frames == 25;
    // A model that sees the window from the end effector needs --end-effector: checked here, where
    // the error can name its file.
    predictor.check_end_effector(ee).map_err(|e| end_effector_error(&args.predictor, e))?;
    if let (IntentionSource::Classifier(classifier), Some(path)) = (&source, &args.classifier) {
        classifier.check_end_effector(ee).map_err(|e| end_effector_error(path, e))?;
    }
    let rows: Vec<Frame> = match (source, rollout) {
        (IntentionSource::Given(intention), true) => {
            predictor.rollout(window, intention, ee, &mut Box::new(RolloutScratch::new()))?.to_vec()
        }
        (IntentionSource::Given(intention), false) => {
            predictor.forward(window, intention, ee, &mut Box::new(Scratch::new()))?.to_vec()
        }
        (IntentionSource::Classifier(classifier), true) => {
            let scratch = &mut Box::new(RolloutScratch::new());
            let labelled = classifier.rollout_with(&predictor, window, ee, scratch)?;
            let steps: Vec<String> = labelled.steps.iter().map(|s| s.intention.label().to_string()).collect();
            let mode = labelled.intention.label();
            eprintln!("intention chosen by the classifier at the 3 steps: {}; mode of 3: {mode}", steps.join(","));
            labelled.frames.to_vec()
        }
        (IntentionSource::Classifier(classifier), false) => {
            let mut scratch = Box::new(Scratch::new());
            let intention = classifier.classify(window, ee, &mut scratch)?.intention;
            eprintln!("intention chosen by the classifier: {}", intention.label());
            predictor.forward(window, intention, ee, &mut scratch)?.to_vec()
        }
    };
    let mut out = std::io::stdout().lock();
    for row in rows {
        writeln!(out, "{}", join(&row))?;
    }
    Ok(())
}

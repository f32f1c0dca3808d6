//! `intentmotion predict`: the next 10 or 25 frames of a window, as CSV.

use std::io::Write as _;
use std::path::PathBuf;

use intentmotion_core::{Frame, Intention, RolloutScratch, Scratch};
use intentmotion_trainer::model_file::{load_predictor, load_window};

use super::CliResult;
use super::output::join;

/// The arguments of `predict`.
#[derive(clap::Args)]
pub struct Args {
    /// Predictor weight file.
    #[arg(long)]
    weights: PathBuf,
    /// Window CSV: 50 rows × 27 values, oldest first.
    #[arg(long)]
    window: PathBuf,
    /// 0 collaborative, 1 non-collaborative.
    #[arg(long, value_parser = parse_intention)]
    intention: Intention,
    /// 10 (one forward) or 25 (autoregressive rollout).
    #[arg(long, default_value_t = 10, value_parser = parse_frames)]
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
fn parse_frames(s: &str) -> Result<usize, String> {
    match s {
        "10" => Ok(10),
        "25" => Ok(25),
        _ => Err(format!("frames must be 10 (one forward) or 25 (rollout), not {s:?}")),
    }
}

/// Prints the predicted frames, one CSV row of 27 values each.
pub fn run(args: &Args) -> CliResult {
    let predictor = load_predictor(&args.weights)?;
    let window = load_window(&args.window)?;
    let rows: Vec<Frame> = if args.frames == 25 {
        predictor.rollout(&window, args.intention, &mut Box::new(RolloutScratch::new())).to_vec()
    } else {
        predictor.forward(&window, args.intention, &mut Box::new(Scratch::new())).to_vec()
    };
    let mut out = std::io::stdout().lock();
    for row in rows {
        writeln!(out, "{}", join(&row))?;
    }
    Ok(())
}

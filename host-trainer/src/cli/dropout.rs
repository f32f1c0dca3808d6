//! `intentmotion dropout`: error growth of the predictor's rollouts under tracker losses.

use std::path::PathBuf;

use intentmotion_trainer::dropout::{self, Dropout, evaluate_dropout};
use intentmotion_trainer::model_file::load_predictor;

use super::CliResult;
use super::args::{DataArgs, parse_joint};
use super::data::evaluation_trials;
use super::output::write_file;

/// The arguments of `dropout`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    data: DataArgs,
    /// Predictor weight file.
    #[arg(long)]
    predictor: PathBuf,
    /// Joint drop-out probabilities to evaluate (each joint in each frame, independently).
    #[arg(long, value_delimiter = ',', default_values_t = [0.0, 0.05, 0.1, 0.2])]
    joint_rates: Vec<f64>,
    /// Whole-frame gap lengths to evaluate (frames never sent), without joint drop-out.
    #[arg(long, value_delimiter = ',', default_values_t = [2, 5, 10])]
    gaps: Vec<usize>,
    /// Mean frames between the starts of two gaps.
    #[arg(long, default_value_t = 60.0)]
    gap_every: f64,
    /// Seed of the random losses.
    #[arg(long, default_value_t = 7)]
    loss_seed: u64,
    /// Hand joint of the right-hand metric.
    #[arg(long, default_value_t = intentmotion_core::RIGHT_WRIST, value_parser = parse_joint)]
    hand: usize,
    /// Write the reports as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Evaluates each joint rate, then each gap length; prints the table and writes the JSON asked for.
pub fn run(args: &Args) -> CliResult {
    let Args { data, predictor, joint_rates, gaps, gap_every, loss_seed: seed, hand, json } = args;
    let (trials, line) = evaluation_trials(data)?;
    eprintln!("{line}");
    let weights = load_predictor(predictor)?;
    let joint = joint_rates.iter().map(|&joint_rate| Dropout { joint_rate, ..Dropout::NONE });
    let frame = gaps.iter().map(|&gap_frames| Dropout { gap_frames, gap_rate: 1.0 / gap_every, ..Dropout::NONE });
    let reports = joint
        .chain(frame)
        .map(|d| evaluate_dropout(&trials, &weights, d, *seed, *hand))
        .collect::<Result<Vec<_>, _>>()?;
    println!("{}", dropout::markdown(&reports));
    if let Some(path) = json {
        write_file(path, serde_json::to_string_pretty(&reports)?.as_bytes())?;
    }
    Ok(())
}

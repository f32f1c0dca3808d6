//! `intentmotion init`: a freshly initialised model.

use std::path::PathBuf;

use clap::ValueEnum;
use intentmotion_core::BLOCKS;
use intentmotion_trainer::init;

use super::CliResult;
use super::output::{note, write_file};

/// The arguments of `init`.
#[derive(clap::Args)]
pub struct Args {
    /// Which model.
    #[arg(long, value_enum, default_value_t = InitKind::Predictor)]
    model: InitKind,
    /// RNG seed.
    #[arg(long, default_value_t = 888)]
    seed: u64,
    /// The weight file to write.
    #[arg(short, long)]
    output: PathBuf,
}

/// `--model`.
#[derive(Clone, Copy, ValueEnum)]
enum InitKind {
    /// IntentMotion predictor with intention embedding.
    Predictor,
    /// siMLPe predictor without intention.
    PredictorNoIntention,
    /// Intention classifier.
    Classifier,
}

/// Writes the seeded model of `--model`.
pub fn run(args: &Args) -> CliResult {
    let kind = args.model.to_possible_value().map(|v| v.get_name().to_string()).unwrap_or_default();
    let note = note(&format!("init --model {kind} --seed {} (untrained)", args.seed));
    let bytes = match args.model {
        InitKind::Predictor => init::predictor(args.seed, true, BLOCKS).to_weight_file_with_note(&note),
        InitKind::PredictorNoIntention => init::predictor(args.seed, false, BLOCKS).to_weight_file_with_note(&note),
        InitKind::Classifier => init::classifier(args.seed, BLOCKS).to_weight_file_with_note(&note),
    };
    write_file(&args.output, &bytes)
}

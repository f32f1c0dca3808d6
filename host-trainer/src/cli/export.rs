//! `intentmotion export`: a weight file checked and written out again.

use std::path::PathBuf;

use intentmotion_core::format;
use intentmotion_trainer::model_file::{load_classifier, load_predictor};

use super::CliResult;
use super::output::write_file;

/// The arguments of `export`.
#[derive(clap::Args)]
pub struct Args {
    /// The weight file to read (predictor or classifier).
    input: PathBuf,
    /// The weight file to write.
    #[arg(short, long)]
    output: PathBuf,
    /// Write int8 weights (per-output-channel scales), as `INTENTMOTION_WEIGHT_STORAGE=int8` builds them.
    #[arg(long)]
    int8: bool,
    /// The written file's note (what produced the model, printed by `eval`); default: the read
    /// file's note.
    #[arg(long)]
    note: Option<String>,
}

/// Reads the weight file (either kind) and writes it with f32 or int8 storage, in the current
/// format version, with its note (or `--note`).
pub fn run(args: &Args) -> CliResult {
    let (weights, output, int8) = (&args.input, &args.output, args.int8);
    let bytes = std::fs::read(weights).map_err(|e| format!("{}: {e}", weights.display()))?;
    let header = format::read_header(&bytes).map_err(|e| format!("{}: {e}", weights.display()))?;
    let note = match &args.note {
        Some(note) => note.clone(),
        None => format::read_note(&bytes).map_err(|e| format!("{}: {e}", weights.display()))?.to_string(),
    };
    let out = match (header.kind.is_classifier(), int8) {
        (true, false) => load_classifier(weights)?.to_weight_file_with_note(&note),
        (true, true) => load_classifier(weights)?.quantize().to_weight_file_with_note(&note),
        (false, false) => load_predictor(weights)?.to_weight_file_with_note(&note),
        (false, true) => load_predictor(weights)?.quantize().to_weight_file_with_note(&note),
    };
    write_file(output, &out)?;
    let storage = if int8 { "int8" } else { "f32" };
    eprintln!("{}: {:?} → {} ({storage}, {} bytes)", weights.display(), header.kind, output.display(), out.len());
    Ok(())
}

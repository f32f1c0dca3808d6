//! `intentmotion import-pth`: an authors' PyTorch checkpoint → a weight file.

use std::path::PathBuf;

use intentmotion_trainer::import::{ImportedModel, import};
use intentmotion_trainer::pth;

use super::CliResult;
use super::output::{note, write_file};

/// The arguments of `import-pth`.
#[derive(clap::Args)]
pub struct Args {
    /// The checkpoint.
    checkpoint: PathBuf,
    /// The weight file to write.
    #[arg(short, long)]
    output: PathBuf,
}

/// Converts the checkpoint and writes the weight file.
pub fn run(args: &Args) -> CliResult {
    let Args { checkpoint, output } = args;
    let state_dict = pth::read_state_dict(checkpoint)?;
    let name = checkpoint.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let note = note(&format!("import-pth: the PyTorch checkpoint {name}"));
    let (bytes, what, params) = match import(state_dict).map_err(|e| format!("{}: {e}", checkpoint.display()))? {
        ImportedModel::Predictor(w) => (w.to_weight_file_with_note(&note), format!("{:?}", w.kind()), w.parameters()),
        ImportedModel::Classifier(w) => (w.to_weight_file_with_note(&note), "Classifier".to_string(), w.parameters()),
    };
    write_file(output, &bytes)?;
    eprintln!("{}: {what}, {params} parameters → {} ({} bytes)", checkpoint.display(), output.display(), bytes.len());
    Ok(())
}

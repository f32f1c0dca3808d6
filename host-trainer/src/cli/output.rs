//! What the subcommands write: files, CSV rows of numbers, and the model entries of reports.

use std::path::Path;

use intentmotion_core::{Element, PredictorWeights};

use super::CliResult;

/// Writes `bytes` to `path`; the error names the file.
pub fn write_file(path: &Path, bytes: &[u8]) -> CliResult {
    std::fs::write(path, bytes).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(())
}

/// Values joined by commas, each in the shortest form that parses back to the same f32.
pub fn join(values: &[f32]) -> String {
    values.iter().map(|v| format!("{v:?}")).collect::<Vec<_>>().join(",")
}

/// A weight file's note: `intentmotion <version> <what>`, `what` naming the command and its settings.
pub fn note(what: &str) -> String {
    format!("intentmotion {} {what}", env!("CARGO_PKG_VERSION"))
}

/// `{"file", "note", "kind", "parameters", "blocks", "storage", "frames_per_forward"}` of a loaded
/// model (`note`: what produced the file, its weight-file note; `frames_per_forward`: 10, or 25 for a
/// one-shot predictor, whose 25-frame prediction is one forward pass).
pub fn model_info(
    path: &Path,
    note: &str,
    kind: &str,
    (parameters, blocks): (usize, usize),
    storage: &str,
    frames_per_forward: usize,
) -> serde_json::Value {
    serde_json::json!({
        "file": path.display().to_string(),
        "note": note,
        "kind": kind,
        "parameters": parameters,
        "blocks": blocks,
        "storage": storage,
        "frames_per_forward": frames_per_forward,
    })
}

/// The kind of a predictor as reports and messages name it.
pub fn predictor_kind<E: Element>(p: &PredictorWeights<E>) -> &'static str {
    if p.conditioned { "IntentMotion predictor" } else { "siMLPe predictor" }
}

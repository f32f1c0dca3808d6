//! The tables `build.rs` generated are exactly the weight file they were generated from
//! (quantized by `intentmotion_core::quantize` when built with `INTENTMOTION_WEIGHT_STORAGE=int8`).

use intentmotion::format::{Storage, read_header, read_note};
use intentmotion::{
    CLASSIFIER, CLASSIFIER_SOURCE, ClassifierWeights, Element, PREDICTOR, PREDICTOR_SOURCE, PredictorWeights,
};
use intentmotion_trainer::model_file::{load_classifier, load_predictor};

fn file_storage(path: &str) -> Storage {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    read_header(&bytes).unwrap_or_else(|e| panic!("{path}: {e}")).storage
}

/// What the tables must serialise to (with the file's note, which tables do not hold): the file
/// itself, or the quantized f32 file.
fn expected(path: &str, file: Vec<u8>, quantized: impl FnOnce() -> Vec<u8>) -> Vec<u8> {
    if file_storage(path) == intentmotion::Storage::STORAGE { file } else { quantized() }
}

#[test]
fn predictor_tables_are_the_weight_file() {
    let file = std::fs::read(PREDICTOR_SOURCE).unwrap_or_else(|e| panic!("{PREDICTOR_SOURCE}: {e}"));
    let note = read_note(&file).unwrap_or_else(|e| panic!("{PREDICTOR_SOURCE}: {e}")).to_string();
    let want = expected(PREDICTOR_SOURCE, file, || {
        load_predictor(PREDICTOR_SOURCE.as_ref())
            .unwrap_or_else(|e| panic!("{e}"))
            .quantize()
            .to_weight_file_with_note(&note)
    });
    assert!(PREDICTOR.to_weight_file_with_note(&note) == want, "PREDICTOR differs from {PREDICTOR_SOURCE}");
}

#[test]
fn classifier_tables_are_the_weight_file() {
    let file = std::fs::read(CLASSIFIER_SOURCE).unwrap_or_else(|e| panic!("{CLASSIFIER_SOURCE}: {e}"));
    let note = read_note(&file).unwrap_or_else(|e| panic!("{CLASSIFIER_SOURCE}: {e}")).to_string();
    let want = expected(CLASSIFIER_SOURCE, file, || {
        load_classifier(CLASSIFIER_SOURCE.as_ref())
            .unwrap_or_else(|e| panic!("{e}"))
            .quantize()
            .to_weight_file_with_note(&note)
    });
    assert!(CLASSIFIER.to_weight_file_with_note(&note) == want, "CLASSIFIER differs from {CLASSIFIER_SOURCE}");
}

/// The parameter counts of the reference models, and of the generated tables' models at their
/// depth: each block fewer than 48 is 2,604 parameters fewer (a 50 × 50 temporal layer, its 50
/// biases, LayerNorm's 2 × 27).
#[test]
fn parameter_counts() {
    assert_eq!(PredictorWeights::<f32>::PARAMETERS_CONDITIONED, 126_558);
    assert_eq!(ClassifierWeights::<f32>::PARAMETERS, 138_474);
    let fewer = |depth: usize| (intentmotion::BLOCKS - depth) * 2_604;
    let full = if PREDICTOR.conditioned { 126_558 } else { 126_504 };
    assert_eq!(PREDICTOR.parameters(), full - fewer(PREDICTOR.backbone.depth));
    assert_eq!(CLASSIFIER.parameters(), 138_474 - fewer(CLASSIFIER.backbone.depth));
}

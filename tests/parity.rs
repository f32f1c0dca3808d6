//! Parity with the authors' trained models: `core`'s f32 forward pass against golden outputs of
//! `../shared/checkpoints/*.pth` from an independent float64 implementation.
//!
//! Tolerances: 2e-5 m on positions, 5e-5 on logits (the golden files' own f32-vs-f64 hints are
//! 4e-6 m, 6e-6 m and 8e-6). Every test prints the worst error it saw.
//!
//! These tests read `$INTENTMOTION_SHARED` (default `../shared`); without the `shared-data`
//! feature they are reported as ignored, never silently skipped. `.ci/run` turns the feature on.

use std::path::PathBuf;

use intentmotion::{
    ClassifierWeights, EndEffector, FEATURES, FRAMES_IN, Frame, Intention, PredictorWeights, RolloutScratch, Scratch,
    Window,
};
use intentmotion_trainer::import::{ImportedModel, import};
use intentmotion_trainer::metrics::{max_abs_difference, worst};
use intentmotion_trainer::pth::read_state_dict;
use serde_json::Value;

const POSITION_TOLERANCE_M: f64 = 2e-5;
const LOGIT_TOLERANCE: f64 = 5e-5;

fn shared() -> PathBuf {
    std::env::var_os("INTENTMOTION_SHARED")
        .map_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared")), PathBuf::from)
}

fn golden(name: &str) -> Value {
    let path = shared().join("golden").join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn checkpoint(name: &str) -> ImportedModel {
    let path = shared().join("checkpoints").join(name);
    import(read_state_dict(&path).unwrap_or_else(|e| panic!("{e}")))
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn predictor() -> Box<PredictorWeights<f32>> {
    match checkpoint("best_model.pth") {
        ImportedModel::Predictor(w) => w,
        ImportedModel::Classifier(_) => panic!("best_model.pth imported as a classifier"),
    }
}

fn classifier() -> Box<ClassifierWeights<f32>> {
    match checkpoint("classifier_best.pth") {
        ImportedModel::Classifier(w) => w,
        ImportedModel::Predictor(_) => panic!("classifier_best.pth imported as a predictor"),
    }
}

fn numbers(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(items) => items.iter().flat_map(numbers).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap_or(f64::NAN)],
        other => panic!("expected numbers, found {other}"),
    }
}

fn window(case: &Value) -> Window {
    let values: Vec<f32> = numbers(&case["input"]).iter().map(|&v| v as f32).collect();
    assert_eq!(values.len(), FRAMES_IN * FEATURES);
    Window::from_flat(&values).unwrap_or_else(|e| panic!("golden input: {e}"))
}

fn intention(v: &Value) -> Intention {
    Intention::from_label(v.as_u64().unwrap_or(u64::MAX) as usize).unwrap_or_else(|| panic!("bad label {v}"))
}

/// Max |ours − golden|, a NaN on either side counting as infinite; panics on a length mismatch.
fn max_error(ours: &[f32], golden: &Value) -> f64 {
    let want = numbers(golden);
    assert_eq!(ours.len(), want.len(), "length mismatch");
    max_abs_difference(ours.iter().zip(&want).map(|(&a, &b)| (f64::from(a), b)))
}

fn flat(frames: &[Frame]) -> Vec<f32> {
    frames.iter().flatten().copied().collect()
}

#[derive(Default)]
struct Worst(Vec<(&'static str, f64, f64)>);

impl Worst {
    fn record(&mut self, what: &'static str, error: f64, tolerance: f64) {
        match self.0.iter_mut().find(|(w, _, _)| *w == what) {
            Some(entry) => entry.1 = worst(entry.1, error),
            None => self.0.push((what, error, tolerance)),
        }
    }

    fn check(self) {
        for (what, error, tolerance) in &self.0 {
            println!("parity {what}: max error {error:.3e} (tolerance {tolerance:.1e})");
        }
        for (what, error, tolerance) in self.0 {
            assert!(error <= tolerance, "{what}: max error {error:e} exceeds {tolerance:e}");
        }
    }
}

#[test]
#[cfg_attr(not(feature = "shared-data"), ignore = "needs ../shared: cargo test --features shared-data")]
fn predictor_matches_golden_forward_and_rollout() {
    let golden = golden("predictor_best_model.json");
    let weights = predictor();
    assert_eq!(weights.parameters(), 126_558);
    let mut scratch = Box::new(RolloutScratch::new());
    let mut forward = Box::new(Scratch::new());
    let mut worst = Worst::default();
    let cases = golden["cases"].as_array().expect("cases");
    assert_eq!(cases.len(), 8);
    for case in cases {
        let window = window(case);
        for run in case["runs"].as_array().expect("runs") {
            let intention = intention(&run["intention"]);
            let out = weights.forward(&window, intention, EndEffector::UNKNOWN, &mut forward).unwrap();
            worst.record("predictor forward (m)", max_error(&flat(&out), &run["forward"]), POSITION_TOLERANCE_M);
            let out = weights.rollout(&window, intention, EndEffector::UNKNOWN, &mut scratch).unwrap();
            worst.record("predictor rollout25 (m)", max_error(&flat(&out), &run["rollout25"]), POSITION_TOLERANCE_M);
        }
    }
    worst.check();
}

/// The int8 model is not bit-parity; its deviation from the golden f64 outputs is printed and
/// bounded as a regression guard, each bound about 15 % above what it measures. The golden
/// inputs lie outside the training data (standing poses that the model drifts at ~1 m/s), which
/// amplifies the quantization error: measured 3.10 cm per forward, 7.01 cm over a rollout, 0.201
/// on the classifier's logits, every class as the golden one. The int8 cost on real data is
/// measured by the trainer's evaluation.
#[test]
#[cfg_attr(not(feature = "shared-data"), ignore = "needs ../shared: cargo test --features shared-data")]
fn int8_models_stay_close_to_golden() {
    const INT8_FORWARD_BOUND_M: f64 = 0.035;
    const INT8_ROLLOUT_BOUND_M: f64 = 0.08;
    const INT8_LOGIT_BOUND: f64 = 0.23;
    let golden_p = golden("predictor_best_model.json");
    let golden_c = golden("classifier_classifier_best.json");
    let predictor = Box::new(predictor().quantize());
    let classifier = Box::new(classifier().quantize());
    let mut scratch = Box::new(RolloutScratch::new());
    let mut forward = Box::new(Scratch::new());
    let mut worst = Worst::default();
    for case in golden_p["cases"].as_array().expect("cases") {
        let window = window(case);
        for run in case["runs"].as_array().expect("runs") {
            let intention = intention(&run["intention"]);
            let out = predictor.forward(&window, intention, EndEffector::UNKNOWN, &mut forward).unwrap();
            worst.record("int8 predictor forward (m)", max_error(&flat(&out), &run["forward"]), INT8_FORWARD_BOUND_M);
            let out = predictor.rollout(&window, intention, EndEffector::UNKNOWN, &mut scratch).unwrap();
            worst.record(
                "int8 predictor rollout25 (m)",
                max_error(&flat(&out), &run["rollout25"]),
                INT8_ROLLOUT_BOUND_M,
            );
        }
    }
    let mut same_class = 0;
    let cases = golden_c["cases"].as_array().expect("cases");
    for case in cases {
        let class =
            classifier.classify(&window(case), EndEffector::UNKNOWN, &mut forward).expect("a world-frame classifier");
        same_class += usize::from(class.intention == intention(&case["forward"]["predicted_class"]));
        worst.record("int8 classifier logits", max_error(&class.logits, &case["forward"]["logits"]), INT8_LOGIT_BOUND);
    }
    println!("parity int8 classifier: {same_class}/{} classes as golden", cases.len());
    assert_eq!(same_class, cases.len(), "the int8 classifier changed a class");
    worst.check();
}

#[test]
#[cfg_attr(not(feature = "shared-data"), ignore = "needs ../shared: cargo test --features shared-data")]
fn classifier_matches_golden_logits_rollouts_and_mode_of_3() {
    let golden = golden("classifier_classifier_best.json");
    let classifier = classifier();
    let predictor = predictor();
    let mut scratch = Box::new(RolloutScratch::new());
    let mut forward = Box::new(Scratch::new());
    let mut worst = Worst::default();
    let mut cases: Vec<&Value> = golden["cases"].as_array().expect("cases").iter().collect();
    cases.extend(golden["extra_cases"].as_array().expect("extra_cases"));
    assert_eq!(cases.len(), 10);
    for case in cases {
        let window = window(case);
        let (class, motion) =
            classifier.classify_with_motion(&window, EndEffector::UNKNOWN, &mut forward).expect("world frame");
        worst.record("classifier logits", max_error(&class.logits, &case["forward"]["logits"]), LOGIT_TOLERANCE);
        assert_eq!(class.intention, intention(&case["forward"]["predicted_class"]), "{}", case["name"]);
        worst.record(
            "classifier motion (m)",
            max_error(&flat(&motion), &case["forward"]["motion"]),
            POSITION_TOLERANCE_M,
        );
        for (name, labelled) in [
            ("self_rollout", classifier.self_rollout(&window, EndEffector::UNKNOWN, &mut scratch)),
            ("pipeline", classifier.rollout_with(&predictor, &window, EndEffector::UNKNOWN, &mut scratch)),
        ] {
            let labelled = labelled.expect("a world-frame classifier");
            let want = &case[name];
            let steps: Vec<Intention> = labelled.steps.iter().map(|s| s.intention).collect();
            let want_steps: Vec<Intention> =
                want["step_classes"].as_array().expect("steps").iter().map(intention).collect();
            assert_eq!(steps, want_steps, "{} {name} step classes", case["name"]);
            assert_eq!(labelled.intention, intention(&want["mode_of_3"]), "{} {name} mode of 3", case["name"]);
            let logits: Vec<f32> = labelled.steps.iter().flat_map(|s| s.logits).collect();
            worst.record("classifier step logits", max_error(&logits, &want["step_logits"]), LOGIT_TOLERANCE);
            worst.record(
                "classifier rollout25 (m)",
                max_error(&flat(&labelled.frames), &want["rollout25"]),
                POSITION_TOLERANCE_M,
            );
        }
    }
    worst.check();
}

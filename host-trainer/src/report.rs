//! Reports: the evaluation JSON, the markdown table, the loss history, and PNG plots.
//!
//! The evaluation JSON (`intentmotion eval --json`) is documented in the README; in short:
//! `models`, `data`, `settings`, `folds[]` (per fold: `true_intention`, `classifier_intention`,
//! `intention`, `rollout_intention`, `baselines`), `mean` (the mean over folds of the true-intention
//! metrics, plus `f1_macro` and `accuracy` of the observed window's label, `rollout_f1_macro` and
//! `rollout_accuracy` of the mode of 3 rollout steps, and `classifier_intention`), and `baselines`
//! (mean over folds). Each model entry of `models` carries `frames_per_forward` (10, or 25 for a
//! one-shot predictor, whose 25 frames are one forward pass instead of a 3-step rollout).

use intentmotion_core::Horizon;
use serde_json::{Value, json};

use crate::eval::FoldReport;
use crate::metrics::{IntentionMetrics, MotionMetrics, THRESHOLDS_M};
use crate::train::History;

/// The loss history as JSON: `{"terms": [...], "seconds": s, "total": [...], "lr": [...],
/// "values": [[...], ...]}` (one row per iteration, columns in `terms` order).
pub fn history_json(h: &History) -> Value {
    json!({ "terms": h.terms, "seconds": h.seconds, "total": h.total, "lr": h.lr, "values": h.values })
}

/// Describes the evaluated models and data in the report.
#[derive(Clone, Debug, Default)]
pub struct ReportContext {
    /// `{"predictor": {...}, "classifier": {...}}`: file, kind, parameters, storage,
    /// frames_per_forward.
    pub models: Value,
    /// The data source line.
    pub data: String,
    /// The held-out fold, if any.
    pub test_fold: Option<usize>,
    /// The hand joint.
    pub hand: usize,
}

/// The mean over folds of every metric, as `{mean, baselines}` parts.
#[derive(Clone, Debug, PartialEq)]
pub struct Means {
    /// True-intention rollout.
    pub true_intention: Option<MotionMetrics>,
    /// Classifier-label rollout.
    pub classifier_intention: Option<MotionMetrics>,
    /// Intention metrics of the observed window's label.
    pub intention: Option<IntentionMetrics>,
    /// Intention metrics of the mode of 3 rollout steps.
    pub rollout_intention: Option<IntentionMetrics>,
    /// Zero velocity.
    pub zero_velocity: MotionMetrics,
    /// Constant velocity.
    pub constant_velocity: MotionMetrics,
}

/// `mean` of the folds' `part`, where present (`None` if no fold has it).
fn mean_of<T>(folds: &[FoldReport], part: impl Fn(&FoldReport) -> Option<&T>, mean: impl Fn(&[&T]) -> T) -> Option<T> {
    let present: Vec<&T> = folds.iter().filter_map(part).collect();
    (!present.is_empty()).then(|| mean(&present))
}

/// Means over folds.
pub fn means(folds: &[FoldReport]) -> Means {
    Means {
        true_intention: mean_of(folds, |f| f.true_intention.as_ref(), MotionMetrics::mean),
        classifier_intention: mean_of(folds, |f| f.classifier_intention.as_ref(), MotionMetrics::mean),
        intention: mean_of(folds, |f| f.intention.as_ref(), IntentionMetrics::mean),
        rollout_intention: mean_of(folds, |f| f.rollout_intention.as_ref(), IntentionMetrics::mean),
        zero_velocity: MotionMetrics::mean(&folds.iter().map(|f| &f.zero_velocity).collect::<Vec<_>>()),
        constant_velocity: MotionMetrics::mean(&folds.iter().map(|f| &f.constant_velocity).collect::<Vec<_>>()),
    }
}

fn to_value<T: serde::Serialize>(v: &T) -> Value {
    serde_json::to_value(v).unwrap_or(Value::Null)
}

/// The evaluation report (schema in the README).
pub fn report_json(ctx: &ReportContext, folds: &[FoldReport]) -> Value {
    let m = means(folds);
    let fold_values: Vec<Value> = folds
        .iter()
        .map(|f| {
            json!({
                "fold": f.fold,
                "windows": f.windows,
                "true_intention": f.true_intention.as_ref().map(to_value),
                "classifier_intention": f.classifier_intention.as_ref().map(to_value),
                "intention": f.intention.as_ref().map(to_value),
                "rollout_intention": f.rollout_intention.as_ref().map(to_value),
                "baselines": {
                    "zero_velocity": to_value(&f.zero_velocity),
                    "constant_velocity": to_value(&f.constant_velocity),
                },
            })
        })
        .collect();
    let mut mean = m.true_intention.as_ref().map(to_value).unwrap_or_else(|| json!({}));
    if let Value::Object(map) = &mut mean {
        if let Some(i) = &m.intention {
            map.insert("f1_macro".into(), json!(i.f1_macro));
            map.insert("accuracy".into(), json!(i.accuracy));
            map.insert("intention".into(), to_value(i));
        }
        if let Some(i) = &m.rollout_intention {
            map.insert("rollout_f1_macro".into(), json!(i.f1_macro));
            map.insert("rollout_accuracy".into(), json!(i.accuracy));
            map.insert("rollout_intention".into(), to_value(i));
        }
        map.insert("classifier_intention".into(), m.classifier_intention.as_ref().map(to_value).unwrap_or(Value::Null));
    }
    json!({
        "models": ctx.models,
        "data": { "source": ctx.data, "test_fold": ctx.test_fold, "windows": folds.iter().map(|f| f.windows).sum::<usize>() },
        "settings": {
            "input_frames": intentmotion_core::FRAMES_IN,
            "horizon_frames": intentmotion_core::ROLLOUT_FRAMES,
            "hand_joint": ctx.hand,
            "thresholds_m": THRESHOLDS_M,
        },
        "folds": fold_values,
        "mean": mean,
        "baselines": {
            "zero_velocity": to_value(&m.zero_velocity),
            "constant_velocity": to_value(&m.constant_velocity),
        },
    })
}

/// One markdown table row per model: body L2, right hand L2, final-frame L2, % ≤ 0.10…0.40 m.
pub fn motion_rows(rows: &[(String, &MotionMetrics)]) -> String {
    let mut out = String::from(
        "| model | body L2 (m) | right hand L2 (m) | final frame L2 (m) | ≤ 0.10 m | ≤ 0.20 m | ≤ 0.30 m | ≤ 0.35 m | ≤ 0.40 m |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for (name, m) in rows {
        out.push_str(&format!(
            "| {name} | {:.4} | {:.4} | {:.4} | {:.1} % | {:.1} % | {:.1} % | {:.1} % | {:.1} % |\n",
            m.body_l2,
            m.right_hand_l2,
            m.final_frame_body_l2,
            m.pct_under_0_10,
            m.pct_under_0_20,
            m.pct_under_0_30,
            m.pct_under_0_35,
            m.pct_under_0_40
        ));
    }
    out
}

/// How the 25 evaluated frames of a predictor of `horizon` were computed (`None`: no predictor,
/// the classifier's own 3-step rollout and the baselines), for the summary line.
pub fn prediction_kind(horizon: Option<Horizon>) -> &'static str {
    match horizon {
        Some(Horizon::OneShot) => "25-frame one-shot prediction (1 forward pass, 25 frames per forward)",
        Some(Horizon::Rollout) => "25-frame rollout (3 forward passes, 10 frames per forward)",
        None => "25-frame rollout",
    }
}

/// The markdown summary of an evaluation of a predictor of `horizon` (if any): motion table
/// (models and baselines) and intention.
pub fn markdown(folds: &[FoldReport], horizon: Option<Horizon>) -> String {
    let m = means(folds);
    let mut rows = Vec::new();
    if let Some(t) = &m.true_intention {
        rows.push(("predictor, true intention".to_string(), t));
    }
    if let Some(c) = &m.classifier_intention {
        rows.push(("predictor, classifier's intention".to_string(), c));
    }
    rows.push(("zero-velocity".to_string(), &m.zero_velocity));
    rows.push(("constant-velocity".to_string(), &m.constant_velocity));
    let windows: usize = folds.iter().map(|f| f.windows).sum();
    let fold_list: Vec<String> = folds.iter().map(|f| f.fold.to_string()).collect();
    let mut out = format!(
        "{}, {windows} windows (50 + 25, folds {}), mean over folds\n\n{}",
        prediction_kind(horizon),
        fold_list.join(", "),
        motion_rows(&rows)
    );
    for (what, metrics) in [("observed window", &m.intention), ("mode of 3 rollout steps", &m.rollout_intention)] {
        if let Some(i) = metrics {
            out.push_str(&format!(
                "\nintention ({what}): accuracy {:.3}, macro-F1 {:.3} (F1 per class {:.3} / {:.3})",
                i.accuracy, i.f1_macro, i.f1_per_class[0], i.f1_per_class[1]
            ));
        }
    }
    if m.intention.is_some() {
        out.push('\n');
    }
    out
}

/// The per-horizon curves of the mean over folds: `(name, mean joint error per frame)`.
pub fn horizon_curves(folds: &[FoldReport]) -> Vec<(String, Vec<f64>)> {
    let m = means(folds);
    let mut curves = Vec::new();
    if let Some(t) = &m.true_intention {
        curves.push(("predictor, true intention".to_string(), t.per_horizon.clone()));
    }
    if let Some(c) = &m.classifier_intention {
        curves.push(("predictor, classifier's intention".to_string(), c.per_horizon.clone()));
    }
    curves.push(("zero-velocity".to_string(), m.zero_velocity.per_horizon.clone()));
    curves.push(("constant-velocity".to_string(), m.constant_velocity.per_horizon.clone()));
    curves
}

//! The evaluation metrics and baselines on hand-made cases.

use intentmotion_core::{FEATURES, Frame, JOINTS};
use intentmotion_trainer::data::windows::window_label;
use intentmotion_trainer::data::{Dataset, Trial};
use intentmotion_trainer::eval::{EvalConfig, Models, evaluate};
use intentmotion_trainer::metrics::{
    Confusion, MotionAccumulator, MotionMetrics, constant_velocity, joint_error, max_abs_difference, mean_joint_error,
    worst, zero_velocity,
};

/// A NaN on either side is an infinite error: a model that returns NaN fails every tolerance
/// (folded with `f64::max`, the same errors came out as 0.0).
#[test]
fn a_nan_is_the_worst_error() {
    assert_eq!(worst(0.0, f64::NAN), f64::INFINITY);
    assert_eq!(worst(f64::NAN, 1.0), f64::INFINITY);
    assert_eq!(worst(0.5, 0.25), 0.5);
    assert_eq!(max_abs_difference([(1.0, 1.5), (f64::NAN, 0.0), (2.0, 2.0)]), f64::INFINITY);
    assert_eq!(max_abs_difference([(1.0, 1.5), (0.0, f64::NAN)]), f64::INFINITY);
    assert_eq!(max_abs_difference([(1.0, 1.5), (-2.0, 2.0)]), 4.0);
    assert_eq!(max_abs_difference([]), 0.0);
    assert_eq!([(0.0f64, f64::NAN)].iter().map(|(a, b)| (a - b).abs()).fold(0.0, f64::max), 0.0);
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-6
}

/// A frame with every joint at `p`.
fn frame_at(p: [f32; 3]) -> Frame {
    std::array::from_fn(|f| p[f % 3])
}

#[test]
fn joint_and_mean_joint_errors() {
    let a = frame_at([0.0, 0.0, 0.0]);
    let mut b = a;
    b[3 * 6] = 3.0; // right wrist 3-4-5 triangle
    b[3 * 6 + 1] = 4.0;
    assert!(close(joint_error(&a, &b, 6), 5.0));
    assert!(close(joint_error(&a, &b, 0), 0.0));
    assert!(close(mean_joint_error(&a, &b), 5.0 / JOINTS as f64));
}

#[test]
fn accumulator_means_thresholds_and_horizon() {
    // Two windows of 2 frames; every joint off by the same distance d, so e_t = hand error = d.
    let zero = frame_at([0.0; 3]);
    let off = |d: f32| frame_at([d, 0.0, 0.0]);
    let mut acc = MotionAccumulator::default();
    acc.add(&[off(0.05), off(0.25)], &[zero, zero], 6);
    let mut other = MotionAccumulator::default();
    other.add(&[off(0.29), off(0.45)], &[zero, zero], 6);
    acc.merge(&other);
    let m = acc.finish();
    assert_eq!(m.windows, 2);
    assert!(close(m.body_l2, (0.05 + 0.25 + 0.29 + 0.45) / 4.0));
    assert!(close(m.right_hand_l2, m.body_l2));
    assert_eq!(m.per_horizon.len(), 2);
    assert!(close(m.per_horizon[0], (0.05 + 0.29) / 2.0) && close(m.per_horizon[1], (0.25 + 0.45) / 2.0));
    assert!(close(m.final_frame_body_l2, m.per_horizon[1]));
    // ≤ 0.10: 1 of 4 frames; ≤ 0.20: 1; ≤ 0.30: 3; ≤ 0.35: 3; ≤ 0.40: 3.
    for (pct, want) in [m.pct_under_0_10, m.pct_under_0_20, m.pct_under_0_30, m.pct_under_0_35, m.pct_under_0_40]
        .iter()
        .zip([25.0, 25.0, 75.0, 75.0, 75.0])
    {
        assert!((pct - want).abs() < 1e-4, "{pct} vs {want}");
    }
    // The mean over folds is unweighted.
    let one = MotionMetrics { body_l2: 1.0, windows: 10, ..MotionMetrics::default() };
    let three = MotionMetrics { body_l2: 3.0, windows: 30, ..MotionMetrics::default() };
    let mean = MotionMetrics::mean(&[&one, &three]);
    assert!(close(mean.body_l2, 2.0));
    assert_eq!(mean.windows, 40);
}

#[test]
fn macro_f1_and_accuracy() {
    // truth 0,0,0,1,1; predicted 0,0,1,1,0.
    let mut c = Confusion::default();
    for (t, p) in [(0, 0), (0, 0), (0, 1), (1, 1), (1, 0)] {
        c.add(t, p);
    }
    let m = c.finish();
    assert!(close(m.accuracy, 0.6));
    // class 0: TP 2, FP 1, FN 1 → 4/6; class 1: TP 1, FP 1, FN 1 → 2/4.
    assert!(close(m.f1_per_class[0], 2.0 / 3.0) && close(m.f1_per_class[1], 0.5));
    assert!(close(m.f1_macro, (2.0 / 3.0 + 0.5) / 2.0));
    assert_eq!(m.confusion, [[2, 1], [1, 1]]);
}

#[test]
fn macro_f1_with_a_missing_class() {
    // The majority baseline: class 1 is true but never predicted → its F1 is 0 and counts.
    let mut majority = Confusion::default();
    for t in [0, 0, 0, 1] {
        majority.add(t, 0);
    }
    let m = majority.finish();
    assert!(close(m.f1_per_class[0], 6.0 / 7.0) && close(m.f1_per_class[1], 0.0));
    assert!(close(m.f1_macro, 3.0 / 7.0));
    // A class absent from truth and predictions is left out of the average.
    let mut only_zero = Confusion::default();
    only_zero.add(0, 0);
    only_zero.add(0, 0);
    let m = only_zero.finish();
    assert!(close(m.f1_macro, 1.0) && close(m.accuracy, 1.0));
    // No windows at all.
    assert!(close(Confusion::default().finish().f1_macro, 0.0));
}

#[test]
fn window_label_is_the_mode_of_the_first_ten_with_ties_to_zero() {
    assert_eq!(window_label(&[1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0]), 1);
    assert_eq!(window_label(&[1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 1, 1, 1]), 0, "5/5 tie → 0; later frames ignored");
    assert_eq!(window_label(&[0, 1, 1]), 1);
    assert_eq!(window_label(&[]), 0);
}

#[test]
fn baselines_on_hand_made_trajectories() {
    // The nose moves +0.1 m per frame along x; everything else still.
    let input: Vec<Frame> = (0..50)
        .map(|t| {
            let mut f = [0.0; FEATURES];
            f[0] = 0.1 * t as f32;
            f
        })
        .collect();
    let zv = zero_velocity(&input, 3);
    assert!(zv.iter().all(|f| f == &input[49]));
    let cv = constant_velocity(&input, 3);
    for (k, f) in cv.iter().enumerate() {
        assert!((f[0] - 0.1 * (50 + k) as f32).abs() < 1e-5, "frame {k}: {}", f[0]);
        assert!(f[1..].iter().all(|&v| v == 0.0));
    }
    // Through the evaluation: on this constant-velocity trial constant velocity is exact and
    // zero velocity is off by 0.1·k m on one of 9 joints at step k.
    let frames: Vec<Frame> = (0..75)
        .map(|t| {
            let mut f = [0.0; FEATURES];
            f[0] = 0.1 * t as f32;
            f
        })
        .collect();
    let trial =
        Trial { name: "line".into(), fold: 0, end_effector: vec![[0.0; 3]; 75], intention: vec![0; 75], frames };
    let folds = evaluate(
        &Dataset { trials: vec![trial] }.trials,
        Models::<f32> { predictor: None, classifier: None },
        &EvalConfig::default(),
    )
    .unwrap();
    assert_eq!(folds.len(), 1);
    assert!(folds[0].constant_velocity.body_l2 < 1e-5);
    let want: f64 = (1..=25).map(|k| 0.1 * k as f64 / 9.0).sum::<f64>() / 25.0;
    assert!((folds[0].zero_velocity.body_l2 - want).abs() < 1e-5, "{} vs {want}", folds[0].zero_velocity.body_l2);
    assert!(folds[0].true_intention.is_none() && folds[0].intention.is_none());
}

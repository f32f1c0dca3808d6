//! The drop-out evaluation: without losses it is `eval`; losses change the inputs, long gaps
//! make windows not ready.

use intentmotion_core::RIGHT_WRIST;
use intentmotion_trainer::data::{SyntheticConfig, generate};
use intentmotion_trainer::dropout::{Dropout, evaluate_dropout};
use intentmotion_trainer::eval::{EvalConfig, Models, evaluate};
use intentmotion_trainer::init;

#[test]
fn without_losses_the_stream_reproduces_eval() {
    let data = generate(SyntheticConfig { trials: 2, folds: 1, ..SyntheticConfig::default() });
    let predictor = init::predictor(5, true, intentmotion_core::BLOCKS);
    let cfg = EvalConfig { threads: 1, keep_trajectories: 0, ..EvalConfig::default() };
    let eval = evaluate(&data.trials, Models { predictor: Some(&predictor), classifier: None }, &cfg).unwrap();
    let clean = evaluate_dropout(&data.trials, &predictor, Dropout::NONE, 1, RIGHT_WRIST).unwrap();
    assert_eq!((clean.windows, clean.ready), (eval[0].windows, eval[0].windows));
    // Same windows, same rollouts, same order of the sums: equal to the last bit.
    assert_eq!(Some(&clean.motion), eval[0].true_intention.as_ref());
}

#[test]
fn losses_reach_the_model_and_long_gaps_cost_readiness() {
    let data = generate(SyntheticConfig { trials: 2, folds: 1, ..SyntheticConfig::default() });
    let predictor = init::predictor(5, true, intentmotion_core::BLOCKS);
    let run = |d: Dropout| evaluate_dropout(&data.trials, &predictor, d, 1, RIGHT_WRIST).unwrap();
    let clean = run(Dropout::NONE);
    let lossy = run(Dropout { joint_rate: 0.2, ..Dropout::NONE });
    // Held joints change the inputs, so the errors (of this untrained model: either way) change.
    assert_ne!(lossy.motion.body_l2, clean.motion.body_l2);
    assert!(lossy.ready > 0);
    assert_eq!(run(Dropout { joint_rate: 0.2, ..Dropout::NONE }), lossy, "seeded: the same losses every run");
    // A gap of 2 frames is bridged (only windows ending in a lost frame are missing); one of 10 is not.
    let short = run(Dropout { gap_frames: 2, gap_rate: 1.0 / 60.0, ..Dropout::NONE });
    let long = run(Dropout { gap_frames: 10, gap_rate: 1.0 / 60.0, ..Dropout::NONE });
    assert!(short.ready < clean.ready && short.ready_pct() > 90.0, "{}", short.ready_pct());
    assert!(long.ready < short.ready && long.ready > 0, "{} vs {}", long.ready, short.ready);
}

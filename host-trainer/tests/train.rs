//! The trainer: the candle model against core's forward pass (10-frame and one-shot predictors),
//! the fused block's gradients, Adam against a hand-computed PyTorch step, a short training run
//! that must reduce the loss, and one-shot (25-frame) training.

use candle_core::{Device, Tensor, Var};
use intentmotion_core::{
    ClassifierWeights, EndEffector, FEATURES, FRAMES_IN, Horizon, InputFrame, Intention, PredictorWeights,
    RolloutScratch, Scratch, Window,
};
use intentmotion_trainer::augment::{Augment, FloorMove};
use intentmotion_trainer::data::{SyntheticConfig, Trial, WindowSpec, generate, windows};
use intentmotion_trainer::loss::LossConfig;
use intentmotion_trainer::model::{Classifier, Predictor, block};
use intentmotion_trainer::train::{
    Adam, BatchOrder, BatchPlan, BatchPlanError, Net, TrainConfig, TrainError, learning_rate, predictor_model, train,
    train_classifier, train_predictor,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Random weights of a realistic size (not the near-zero init, which would make parity trivial).
fn randomise(values: &mut [f32], rng: &mut ChaCha8Rng, centre: f32, spread: f32) {
    for v in values {
        *v = centre + rng.random_range(-spread..spread);
    }
}

fn random_backbone(b: &mut intentmotion_core::Backbone<f32>, rng: &mut ChaCha8Rng) {
    randomise(b.fc_in.matrix.weight.as_flattened_mut(), rng, 0.0, 0.3);
    randomise(&mut b.fc_in.bias, rng, 0.0, 0.1);
    for block in b.used_blocks_mut() {
        randomise(block.temporal.weight.as_flattened_mut(), rng, 0.0, 0.15);
        randomise(&mut block.alpha, rng, 0.0, 0.02);
        randomise(&mut block.beta, rng, 0.0, 0.02);
    }
    randomise(b.fc_out.matrix.weight.as_flattened_mut(), rng, 0.0, 0.3);
    randomise(&mut b.fc_out.bias, rng, 0.0, 0.01);
}

fn test_windows(n: usize) -> Vec<Window> {
    let data = generate(SyntheticConfig { trials: 4, ..SyntheticConfig::default() });
    let w = windows(&data.trials, WindowSpec { stride: 17, ..WindowSpec::TRAIN });
    (0..n.min(w.len()))
        .map(|i| Window::from_flat(w.input(i).as_flattened()).unwrap_or_else(|e| panic!("window {i}: {e}")))
        .collect()
}

fn batch_tensor(windows: &[Window]) -> Tensor {
    let flat: Vec<f32> = windows.iter().flat_map(|w| w.frames().as_flattened().to_vec()).collect();
    Tensor::from_vec(flat, (windows.len(), FRAMES_IN, FEATURES), &Device::Cpu).unwrap()
}

/// Max |a − b|, a NaN counting as infinite.
fn max_abs(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    intentmotion_trainer::metrics::max_abs_difference(a.iter().zip(b).map(|(&x, &y)| (f64::from(x), f64::from(y))))
        as f32
}

/// A random predictor of `horizon`: candle's forward (`H` frames) against core's prediction of
/// the same frames — its 10-frame `forward` for a 10-frame model, its `rollout` (one forward
/// pass of 25 frames) for a one-shot model — within 1e-5 m.
fn check_predictor_forward(horizon: Horizon, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut weights = Box::new(PredictorWeights::<f32>::zeroed(true));
    weights.horizon = horizon;
    random_backbone(&mut weights.backbone, &mut rng);
    randomise(weights.embedding.as_flattened_mut(), &mut rng, 0.0, 1.0);
    let model = Predictor::from_weights(&weights, &Device::Cpu).unwrap();
    assert_eq!(model.horizon(), horizon);
    let inputs = test_windows(6);
    let labels: Vec<u32> = (0..inputs.len() as u32).map(|i| i % 2).collect();
    let ours = model
        .forward(&batch_tensor(&inputs), &Tensor::from_slice(&labels, labels.len(), &Device::Cpu).unwrap())
        .unwrap();
    assert_eq!(ours.dims(), [inputs.len(), horizon.frames(), FEATURES]);
    let ours = ours.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let mut scratch = Box::new(RolloutScratch::new());
    let core: Vec<f32> = inputs
        .iter()
        .zip(&labels)
        .flat_map(|(w, &l)| {
            let intention = Intention::from_label(l as usize).unwrap();
            match horizon {
                Horizon::Rollout => weights
                    .forward(w, intention, EndEffector::UNKNOWN, &mut Box::new(Scratch::new()))
                    .unwrap()
                    .as_flattened()
                    .to_vec(),
                Horizon::OneShot => {
                    weights.rollout(w, intention, EndEffector::UNKNOWN, &mut scratch).unwrap().as_flattened().to_vec()
                }
            }
        })
        .collect();
    let worst = max_abs(&ours, &core);
    println!("predictor ({} frames per forward): max |candle − core| = {worst:e} m", horizon.frames());
    assert!(worst < 1e-5, "max difference {worst} m");
    // The conversion back is exact, horizon included.
    assert_eq!(*model.to_weights().unwrap(), *weights);
}

#[test]
fn predictor_forward_matches_core() {
    check_predictor_forward(Horizon::Rollout, 1);
}

/// A one-shot model's candle forward is core's 25-frame `rollout`, which for it is one forward
/// pass with IDCT rows 0..25.
#[test]
fn one_shot_predictor_forward_matches_core_rollout() {
    check_predictor_forward(Horizon::OneShot, 4);
}

#[test]
fn classifier_forward_matches_core() {
    check_classifier_forward(intentmotion_core::BLOCKS);
}

/// A shallow classifier (12 of the 48 blocks) trains as a 12-block network and converts back
/// with its depth.
#[test]
fn shallow_classifier_forward_matches_core() {
    check_classifier_forward(12);
}

fn check_classifier_forward(depth: usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut weights = Box::new(ClassifierWeights::<f32>::zeroed());
    weights.backbone.depth = depth;
    random_backbone(&mut weights.backbone, &mut rng);
    let head = &mut weights.head;
    randomise(head.hidden1.matrix.weight.as_flattened_mut(), &mut rng, 0.0, 0.3);
    randomise(&mut head.hidden1.bias, &mut rng, 0.0, 0.1);
    randomise(head.hidden2.matrix.weight.as_flattened_mut(), &mut rng, 0.0, 0.2);
    randomise(&mut head.hidden2.bias, &mut rng, 0.0, 0.1);
    randomise(head.logits.matrix.weight.as_flattened_mut(), &mut rng, 0.0, 0.2);
    randomise(&mut head.logits.bias, &mut rng, 0.0, 0.1);
    let model = Classifier::from_weights(&weights, &Device::Cpu).unwrap();
    assert_eq!(model.backbone.blocks.len(), depth);
    let inputs = test_windows(6);
    let (logits, motion) = model.forward(&batch_tensor(&inputs)).unwrap();
    let logits = logits.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let motion = motion.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let mut scratch = Box::new(Scratch::new());
    let (mut core_logits, mut core_motion) = (Vec::new(), Vec::new());
    for w in &inputs {
        let (class, frames) = weights.classify_with_motion(w, EndEffector::UNKNOWN, &mut scratch).unwrap();
        core_logits.extend(class.logits);
        core_motion.extend(frames.as_flattened());
    }
    let (worst_logit, worst_motion) = (max_abs(&logits, &core_logits), max_abs(&motion, &core_motion));
    println!("classifier, {depth} blocks: max |candle − core| logits {worst_logit:e}, motion {worst_motion:e} m");
    assert!(worst_logit < 1e-5 && worst_motion < 1e-5);
    assert_eq!(*model.to_weights().unwrap(), *weights);
}

/// The fused block's gradients against the same block composed of candle ops.
#[test]
fn fused_block_gradients_match_composed_ops() {
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut random = |n: usize, centre: f32, spread: f32| {
        let mut v = vec![0.0f32; n];
        randomise(&mut v, &mut rng, centre, spread);
        v
    };
    let b = 3;
    let z = Var::from_vec(random(b * FEATURES * FRAMES_IN, 0.0, 1.0), (b, FEATURES, FRAMES_IN), &dev).unwrap();
    let t = Var::from_vec(random(FRAMES_IN * FRAMES_IN, 0.0, 0.3), (FRAMES_IN, FRAMES_IN), &dev).unwrap();
    let mut ab = random(FEATURES, 1.0, 0.3);
    ab.extend(random(FEATURES, 0.0, 0.3));
    let norm = Var::from_vec(ab, (2, FEATURES), &dev).unwrap();
    // A loss that weighs every output differently.
    let weights = Tensor::from_vec(random(b * FEATURES * FRAMES_IN, 0.0, 1.0), (b, FEATURES, FRAMES_IN), &dev).unwrap();
    let fused = block(z.as_tensor(), t.as_tensor(), norm.as_tensor()).unwrap();
    let composed = {
        let u = z.as_tensor().reshape((b * FEATURES, FRAMES_IN)).unwrap().matmul(t.as_tensor()).unwrap();
        let u = u.reshape((b, FEATURES, FRAMES_IN)).unwrap();
        let mean = u.mean_keepdim(1).unwrap();
        let centred = u.broadcast_sub(&mean).unwrap();
        let var = centred.sqr().unwrap().mean_keepdim(1).unwrap();
        let x_hat = centred.broadcast_div(&(var + 1e-5).unwrap().sqrt().unwrap()).unwrap();
        let alpha = norm.as_tensor().narrow(0, 0, 1).unwrap().reshape((FEATURES, 1)).unwrap();
        let beta = norm.as_tensor().narrow(0, 1, 1).unwrap().reshape((FEATURES, 1)).unwrap();
        (z.as_tensor() + x_hat.broadcast_mul(&alpha).unwrap().broadcast_add(&beta).unwrap()).unwrap()
    };
    let forward =
        max_abs(&fused.flatten_all().unwrap().to_vec1().unwrap(), &composed.flatten_all().unwrap().to_vec1().unwrap());
    assert!(forward < 1e-5, "forward differs by {forward}");
    let grads = |out: &Tensor| {
        let g = (out * &weights).unwrap().sum_all().unwrap().backward().unwrap();
        [z.as_tensor(), t.as_tensor(), norm.as_tensor()]
            .map(|v| g.get(v).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap())
    };
    let (ours, reference) = (grads(&fused), grads(&composed));
    for (name, (a, b)) in ["z", "temporal", "norm"].iter().zip(ours.iter().zip(&reference)) {
        let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let worst = max_abs(a, b);
        println!("d{name}: max difference {worst:e} (max |grad| {scale:e})");
        assert!(worst <= 1e-4 * scale.max(1.0), "d{name} differs by {worst}");
    }
}

/// Two Adam steps on a 2-element tensor, against PyTorch's formula worked out by hand
/// (`torch.optim.Adam([p], lr=0.1, weight_decay=0.5)`, gradients [1, −2] then [0.5, 0.5]).
#[test]
fn adam_matches_a_hand_computed_pytorch_step() {
    let p = Var::from_slice(&[1.0f32, -1.0], 2, &Device::Cpu).unwrap();
    let mut adam = Adam::new(&[&p], 0.5).unwrap();
    // Step 1: g = [1 + 0.5, −2 − 0.5] = [1.5, −2.5]; m = 0.1 g; v = 0.001 g²;
    // m̂ = g, v̂ = g² → p −= 0.1 · g / (|g| + 1e-8) ≈ p ∓ 0.1.
    adam.step(&[&p], &[Some(vec![1.0, -2.0])], 0.1).unwrap();
    let step1 = p.as_tensor().to_vec1::<f32>().unwrap();
    let expect1 = [1.0 - 0.1 * 1.5 / (1.5 + 1e-8), -1.0 + 0.1 * 2.5 / (2.5 + 1e-8)];
    assert!(max_abs(&step1, &expect1.map(|v| v as f32)) < 1e-6, "{step1:?} vs {expect1:?}");
    // Step 2 from p1 = [0.9, −0.9]: g = [0.5 + 0.45, 0.5 − 0.45] = [0.95, 0.05].
    adam.step(&[&p], &[Some(vec![0.5, 0.5])], 0.1).unwrap();
    let step2 = p.as_tensor().to_vec1::<f32>().unwrap();
    let mut expect2 = [0.0f64; 2];
    for i in 0..2 {
        let (p1, g1, g2) = (expect1[i], [1.5, -2.5][i], [0.5, 0.5][i] + 0.5 * expect1[i]);
        let m = 0.9 * (0.1 * g1) + 0.1 * g2;
        let v = 0.999 * (0.001 * g1 * g1) + 0.001 * g2 * g2;
        let (bc1, bc2) = (1.0 - 0.9f64.powi(2), 1.0 - 0.999f64.powi(2));
        expect2[i] = p1 - 0.1 / bc1 * m / (v.sqrt() / bc2.sqrt() + 1e-8);
    }
    assert!(max_abs(&step2, &expect2.map(|v| v as f32)) < 1e-6, "{step2:?} vs {expect2:?}");
}

#[test]
fn cosine_schedule_runs_from_max_to_min() {
    let cfg = TrainConfig { iters: 101, ..TrainConfig::default() };
    assert!((learning_rate(&cfg, 0) - 1e-2).abs() < 1e-12);
    assert!((learning_rate(&cfg, 50) - (1e-5 + 0.5 * (1e-2 - 1e-5))).abs() < 1e-12);
    assert!((learning_rate(&cfg, 100) - 1e-5).abs() < 1e-12);
}

#[test]
fn warmup_ramps_linearly_into_the_cosine_schedule() {
    let plain = TrainConfig { iters: 101, ..TrainConfig::default() };
    let warm = TrainConfig { warmup: 10, ..plain };
    assert!((learning_rate(&warm, 0) - 0.1 * learning_rate(&plain, 0)).abs() < 1e-12);
    assert!((learning_rate(&warm, 4) - 0.5 * learning_rate(&plain, 4)).abs() < 1e-12);
    for iteration in [9, 10, 50, 100] {
        assert_eq!(learning_rate(&warm, iteration), learning_rate(&plain, iteration), "iteration {iteration}");
    }
}

/// A short run on synthetic data lowers the loss, and the same seed gives the same weights.
#[test]
fn a_short_run_reduces_the_loss_and_is_deterministic() {
    let data = generate(SyntheticConfig { trials: 12, ..SyntheticConfig::default() });
    let cfg = TrainConfig { iters: 25, batch: 8, lr_max: 1e-3, losses: LossConfig::FULL, ..TrainConfig::default() };
    let trained = train_predictor(&data.trials, 3, true, None, &cfg, BatchOrder::Seeded, true).unwrap();
    let history = &trained.history;
    let (first, last) = (history.head_mean(5), history.tail_mean(5));
    println!("loss {first} → {last}");
    assert!(last < 0.8 * first, "loss went from {first} to {last}");
    assert_eq!(history.terms, ["re", "v", "vr", "rer", "c"]);
    let short = TrainConfig { iters: 3, ..cfg };
    let (a, b) = (
        train_predictor(&data.trials, 3, true, None, &short, BatchOrder::Seeded, true).unwrap(),
        train_predictor(&data.trials, 3, true, None, &short, BatchOrder::Seeded, true).unwrap(),
    );
    assert_eq!(a.weights, b.weights, "same seed, different weights");
}

/// A model of the end effector's frame trains on the person relative to the end effector: the
/// same trials moved on the floor, end effector with them, give the same losses (the same
/// relative windows, to f32 rounding of the shift), where a model of the world frame sees the
/// move once its first updates have reached fc_in; the trained weights say their frame. Models
/// turned to the person's heading (the body's frame, and the end effector's turned so) give the
/// same losses on trials turned about the vertical axis too, where the end effector's unturned
/// frame sees the turn.
#[test]
fn a_relative_frame_model_does_not_see_where_the_scene_is() {
    let data = generate(SyntheticConfig { trials: 6, ..SyntheticConfig::default() });
    let moved_by = |scene: FloorMove| {
        let mut moved = data.trials.clone();
        for trial in &mut moved {
            scene.apply_about([0.3, -0.2], &mut trial.frames, trial.end_effector.as_flattened_mut());
        }
        moved
    };
    let (shifted, turned) = (moved_by(FloorMove::new(0.0, [1.5, -2.0])), moved_by(FloorMove::new(40.0, [1.5, -2.0])));
    let first_loss = |trials: &[Trial], input: InputFrame, classifier: bool| {
        let cfg = TrainConfig { iters: 4, batch: 8, lr_max: 1e-4, input, ..TrainConfig::default() };
        if classifier {
            let trained = train_classifier(trials, 3, None, &cfg, BatchOrder::Seeded, true).unwrap();
            assert_eq!(trained.weights.backbone.input, input);
            trained.history.total[3]
        } else {
            let trained = train_predictor(trials, 3, true, None, &cfg, BatchOrder::Seeded, true).unwrap();
            assert_eq!(trained.weights.backbone.input, input);
            trained.history.total[3]
        }
    };
    let same = |a: f32, b: f32| (a - b).abs() <= 1e-4 * a.abs();
    for classifier in [false, true] {
        for (input, moved, invariant) in [
            (InputFrame::EndEffector, &shifted, true),
            (InputFrame::EndEffector, &turned, false),
            (InputFrame::World, &shifted, false),
            (InputFrame::Body, &turned, true),
            (InputFrame::EndEffectorBody, &turned, true),
        ] {
            let (here, there) = (first_loss(&data.trials, input, classifier), first_loss(moved, input, classifier));
            println!("classifier {classifier}, {input:?}: {here} vs {there}");
            assert_eq!(same(here, there), invariant, "classifier {classifier}, {input:?}: {here} vs {there}");
        }
    }
}

/// Floor-plane augmentation changes what a run trains on, deterministically per seed and thread
/// count, and a run with shifts but not rotations differs from both.
#[test]
fn augmented_runs_differ_from_plain_ones_and_repeat_exactly() {
    let data = generate(SyntheticConfig { trials: 12, ..SyntheticConfig::default() });
    let plain = TrainConfig { iters: 3, batch: 8, lr_max: 1e-3, threads: 2, ..TrainConfig::default() };
    let moved = TrainConfig { augment: Augment { yaw_deg: 30.0, shift_m: 0.5 }, ..plain };
    let shifted = TrainConfig { augment: Augment { yaw_deg: 0.0, shift_m: 0.5 }, ..plain };
    let run = |cfg: &TrainConfig| train_predictor(&data.trials, 3, true, None, cfg, BatchOrder::Seeded, true).unwrap();
    let (p, m, m2, s) = (run(&plain), run(&moved), run(&moved), run(&shifted));
    assert_eq!(m.weights, m2.weights, "same seed, different augmented weights");
    assert_ne!(p.weights, m.weights, "augmentation changed nothing");
    assert_ne!(s.weights, m.weights);
    assert_ne!(s.weights, p.weights);
    assert!(m.history.total.iter().all(|l| l.is_finite()));
}

/// The bytes of a batch plan: per iteration, the window indices (u32 LE) and the flags.
fn plan_bytes(iterations: &[(&[u32], &[u8])]) -> Vec<u8> {
    let mut bytes = Vec::new();
    for (indices, flags) in iterations {
        indices.iter().for_each(|i| bytes.extend_from_slice(&i.to_le_bytes()));
        bytes.extend_from_slice(flags);
    }
    bytes
}

/// A planned batch order is what the run trains on: the same plan gives the same weights,
/// another window or another reversal flag gives other weights, and a plan that does not fit
/// the run (too short, an index beyond the windows, bad bytes) is refused.
#[test]
fn a_batch_plan_decides_the_batches_and_is_checked() {
    let data = generate(SyntheticConfig { trials: 4, ..SyntheticConfig::default() });
    let cfg = TrainConfig { iters: 2, batch: 2, lr_max: 1e-3, losses: LossConfig::SIMLPE, ..TrainConfig::default() };
    let run = |bytes: &[u8]| {
        let plan = BatchPlan::from_bytes(bytes, cfg.batch).unwrap();
        train_predictor(&data.trials, 20, false, None, &cfg, BatchOrder::Planned(&plan), true)
    };
    let base = plan_bytes(&[(&[0, 1], &[0, 1]), (&[2, 3], &[1, 0])]);
    let (a, b) = (run(&base).unwrap(), run(&base).unwrap());
    assert_eq!(a.weights, b.weights, "same plan, different weights");
    // Changes in the last iteration only: each iteration must read its own record.
    let other_window = run(&plan_bytes(&[(&[0, 1], &[0, 1]), (&[2, 4], &[1, 0])])).unwrap();
    let other_flag = run(&plan_bytes(&[(&[0, 1], &[0, 1]), (&[2, 3], &[1, 1])])).unwrap();
    assert_ne!(a.weights, other_window.weights, "the plan's windows were not used");
    assert_ne!(a.weights, other_flag.weights, "the plan's reversal flags were not used");

    let too_short = run(&plan_bytes(&[(&[0, 1], &[0, 1])])).err();
    let short = Some(TrainError::PlanDoesNotFit { plan_iterations: 1, plan_batch: 2, iterations: 2, batch: 2 });
    assert_eq!(format!("{too_short:?}"), format!("{short:?}"));
    let too_short = too_short.map(|e| e.to_string()).unwrap_or_default();
    assert!(
        too_short.contains("the plan has 1 iteration(s) of 2 windows; the run needs 2 iteration(s) of 2"),
        "{too_short}"
    );
    let beyond = run(&plan_bytes(&[(&[0, 1], &[0, 1]), (&[2, 1_000_000], &[1, 0])]));
    let beyond = beyond.err();
    assert!(matches!(beyond, Some(TrainError::PlanIndexOutOfRange { index: 1_000_000, .. })), "{beyond:?}");
    let beyond = beyond.map(|e| e.to_string()).unwrap_or_default();
    assert!(beyond.contains("window index 1000000, but there are"), "{beyond}");
    assert_eq!(BatchPlan::from_bytes(&base[1..], 2), Err(BatchPlanError::Length { len: 19, batch: 2 }));
    assert_eq!(BatchPlan::from_bytes(&[], 2), Err(BatchPlanError::Length { len: 0, batch: 2 }));
    let mut bad_flag = base.clone();
    bad_flag[9] = 2;
    assert_eq!(BatchPlan::from_bytes(&bad_flag, 2), Err(BatchPlanError::Flag { offset: 9, value: 2 }));
    assert_eq!(BatchPlan::from_bytes(&base, 2).map(|p| p.iterations()), Ok(2));
}

/// Training that cannot work stops with an error instead of writing a model: a classifier
/// whose data has one intention only, and a loss that blows up (a learning rate of 1e9).
#[test]
fn hopeless_training_stops_with_a_clear_error() {
    let mut data = generate(SyntheticConfig { trials: 4, ..SyntheticConfig::default() });
    for trial in &mut data.trials {
        trial.intention.fill(0);
    }
    let cfg = TrainConfig { iters: 2, batch: 4, ..TrainConfig::default() };
    let err = train_classifier(&data.trials, 20, None, &cfg, BatchOrder::Seeded, true)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(err.contains("has intention 1: cannot train a classifier"), "{err}");

    let data = generate(SyntheticConfig { trials: 4, ..SyntheticConfig::default() });
    let wild = TrainConfig { iters: 20, batch: 4, lr_max: 1e9, lr_min: 1e9, ..TrainConfig::default() };
    match train_predictor(&data.trials, 20, true, None, &wild, BatchOrder::Seeded, true) {
        Err(TrainError::NonFinite { iteration, terms }) => println!("stopped at iteration {iteration}: {terms}"),
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("a learning rate of 1e9 trained to a finite loss"),
    }
}

/// Cross-entropy on hand-made logits, unweighted and class-weighted (PyTorch's
/// `CrossEntropyLoss(weight)`: `Σ w_y·nll / Σ w_y`), against one-hot and soft targets.
#[test]
fn cross_entropy_matches_hand_computed_values() {
    use intentmotion_trainer::loss::{Normalisers, Targets, cross_entropy};
    let dev = Device::Cpu;
    let logits = Tensor::from_slice(&[2.0f32, 0.0, 0.0, 1.0], (2, 2), &dev).unwrap();
    let targets = |w: [f32; 2], q: [f32; 2]| Targets {
        frames: Tensor::zeros((2, 10, FEATURES), candle_core::DType::F32, &dev).unwrap(),
        end_effector: Tensor::zeros((2, 3), candle_core::DType::F32, &dev).unwrap(),
        collaborative: Tensor::from_slice(&[1.0f32, 0.0], 2, &dev).unwrap(),
        labels: Tensor::from_slice(&[0u32, 1], 2, &dev).unwrap(),
        non_collaborative: Tensor::from_slice(&q, 2, &dev).unwrap(),
        ce_weights: Tensor::from_slice(&w, 2, &dev).unwrap(),
        norm: Normalisers { samples: 2, collaborative: 1, ce_weight: f64::from(w[0] + w[1]) },
    };
    // −log p of each sample's label (sample 0 is label 0 with logits (2, 0), sample 1 label 1
    // with (0, 1)) and of the other class.
    let (nll0, nll1) = ((1.0 + (-2.0f64).exp()).ln(), (1.0 + (-1.0f64).exp()).ln());
    let (other0, other1) = ((1.0 + 2.0f64.exp()).ln(), (1.0 + 1.0f64.exp()).ln());
    // Soft targets q = p(non-collaborative): sample 0 at 0.3, sample 1 at 0.6.
    let soft = |a: f64, b: f64| (a * (0.7 * nll0 + 0.3 * other0) + b * (0.4 * other1 + 0.6 * nll1)) / (a + b);
    for (w, q, want) in [
        ([1.0, 1.0], [0.0, 1.0], (nll0 + nll1) / 2.0),
        ([1.0, 3.0], [0.0, 1.0], (nll0 + 3.0 * nll1) / 4.0),
        ([1.0, 1.0], [0.3, 0.6], soft(1.0, 1.0)),
        ([1.0, 3.0], [0.3, 0.6], soft(1.0, 3.0)),
    ] {
        let got = cross_entropy(&logits, &targets(w, q)).unwrap().to_scalar::<f32>().unwrap();
        assert!((f64::from(got) - want).abs() < 1e-6, "weights {w:?}, targets {q:?}: {got} vs {want}");
    }
}

/// `L_c` with a reach gate: the reach term counts only for the samples whose true last hand is
/// within the gate of the end effector. Sample 0's true hand ends at the end effector, sample 1's
/// 2 m from it, so a 0.5 m gate removes exactly sample 1's `0.05 · L_r / 2`, and a 10 m gate
/// nothing.
#[test]
fn a_reach_gate_drops_the_pull_of_hands_far_from_the_end_effector() {
    use intentmotion_core::RIGHT_WRIST;
    use intentmotion_trainer::loss::{Normalisers, Targets, motion_terms};
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut pred, mut truth) = (vec![0.0f32; 2 * 10 * FEATURES], vec![0.0f32; 2 * 10 * FEATURES]);
    randomise(&mut pred, &mut rng, 0.0, 1.0);
    randomise(&mut truth, &mut rng, 0.0, 1.0);
    let hand = |sample: usize| (sample * 10 + 9) * FEATURES + 3 * RIGHT_WRIST; // last frame's hand
    let ee = [0.2f32, -0.1, 1.0, 0.5, 0.5, 0.5];
    truth[hand(0)..hand(0) + 3].copy_from_slice(&ee[..3]);
    let far = [ee[3] + 2.0, ee[4], ee[5]];
    truth[hand(1)..hand(1) + 3].copy_from_slice(&far);
    let targets = Targets {
        frames: Tensor::from_slice(&truth, (2, 10, FEATURES), &dev).unwrap(),
        end_effector: Tensor::from_slice(&ee, (2, 3), &dev).unwrap(),
        collaborative: Tensor::from_slice(&[1.0f32, 1.0], 2, &dev).unwrap(),
        labels: Tensor::from_slice(&[0u32, 0], 2, &dev).unwrap(),
        non_collaborative: Tensor::from_slice(&[0.0f32, 0.0], 2, &dev).unwrap(),
        ce_weights: Tensor::from_slice(&[1.0f32, 1.0], 2, &dev).unwrap(),
        norm: Normalisers { samples: 2, collaborative: 2, ce_weight: 2.0 },
    };
    let pred_t = Tensor::from_slice(&pred, (2, 10, FEATURES), &dev).unwrap();
    let c = |gate: Option<f32>| {
        let cfg =
            LossConfig { re: false, v: false, rer: false, vr: false, c: true, hand: RIGHT_WRIST, reach_gate: gate };
        let terms = motion_terms(&cfg, &pred_t, &targets).unwrap();
        f64::from(terms[0].1.to_scalar::<f32>().unwrap())
    };
    let reach1 = (0..3).map(|k| f64::from(pred[hand(1) + k] - ee[3 + k]).powi(2)).sum::<f64>().sqrt();
    assert!((c(Some(10.0)) - c(None)).abs() < 1e-6, "{} vs {}", c(Some(10.0)), c(None));
    let want = c(None) - 0.05 * reach1 / 2.0;
    assert!((c(Some(0.5)) - want).abs() < 1e-5, "gated {} vs {want}", c(Some(0.5)));
}

/// One-shot training: 50 + 25 windows and `[B, 25, 27]` targets through every loss term, a
/// weight struct that records the horizon, fine-tuning that keeps it, and the refusals: a
/// one-shot classifier, an initial model of another horizon, windows of another length.
#[test]
fn one_shot_training_predicts_25_frames_and_keeps_its_horizon() {
    let data = generate(SyntheticConfig { trials: 4, ..SyntheticConfig::default() });
    let cfg = TrainConfig {
        iters: 2,
        batch: 4,
        lr_max: 1e-3,
        losses: LossConfig::FULL,
        horizon: Horizon::OneShot,
        ..TrainConfig::default()
    };
    let trained = train_predictor(&data.trials, 20, true, None, &cfg, BatchOrder::Seeded, true).unwrap();
    assert_eq!(trained.weights.horizon, Horizon::OneShot);
    assert_eq!(trained.history.terms, ["re", "v", "vr", "rer", "c"]);
    assert!(trained.history.total.iter().all(|t| t.is_finite()));
    let w75 = windows(&data.trials, WindowSpec { stride: 20, ..WindowSpec::train(Horizon::OneShot) });
    assert_eq!(trained.windows, w75.len());
    assert!(w75.len() < windows(&data.trials, WindowSpec { stride: 20, ..WindowSpec::TRAIN }).len());
    // Fine-tuning keeps the horizon; an initial model of the other horizon is refused.
    let tuned = train_predictor(&data.trials, 20, true, Some(&trained.weights), &cfg, BatchOrder::Seeded, true);
    assert_eq!(tuned.unwrap().weights.horizon, Horizon::OneShot);
    let ten = TrainConfig { horizon: Horizon::Rollout, ..cfg };
    let err = train_predictor(&data.trials, 20, true, Some(&trained.weights), &ten, BatchOrder::Seeded, true).err();
    assert!(
        matches!(err, Some(TrainError::InitHorizon { init: Horizon::OneShot, requested: Horizon::Rollout })),
        "{err:?}"
    );
    let message = err.map(|e| e.to_string()).unwrap_or_default();
    assert!(message.contains("predict 25 frames per forward pass, the run 10"), "{message}");
    // A classifier is 10 frames per forward only.
    let err = train_classifier(&data.trials, 20, None, &cfg, BatchOrder::Seeded, true).err();
    assert!(matches!(err, Some(TrainError::OneShotClassifier)), "{err:?}");
    // 60-frame windows do not fit a one-shot network.
    let model = predictor_model(1, true, Horizon::OneShot, intentmotion_core::BLOCKS, None).unwrap();
    let w60 = windows(&data.trials, WindowSpec { stride: 20, ..WindowSpec::TRAIN });
    let err = train(&Net::Predictor(model), &w60, &cfg, BatchOrder::Seeded, true).err();
    assert!(matches!(err, Some(TrainError::WindowsDoNotFit { target: 10, horizon: Horizon::OneShot })), "{err:?}");
}

/// A reversed training window is the whole 50 + 25 frames reversed: training on a 75-frame trial
/// with its window reversed by the batch plan gives the same weights as training on the trial
/// reversed in time (constant end effector and intention, so nothing else differs).
#[test]
fn one_shot_reversal_reverses_all_75_frames() {
    let data = generate(SyntheticConfig { trials: 1, ..SyntheticConfig::default() });
    let mut trial = data.trials[0].clone();
    let span = WindowSpec::train(Horizon::OneShot).span();
    trial.frames.truncate(span);
    trial.end_effector = vec![[0.3, -0.2, 1.1]; span];
    trial.intention = vec![0; span];
    let mut reversed = trial.clone();
    reversed.frames.reverse();
    let cfg = TrainConfig {
        iters: 1,
        batch: 1,
        lr_max: 1e-3,
        losses: LossConfig::FULL,
        horizon: Horizon::OneShot,
        threads: 1,
        ..TrainConfig::default()
    };
    let run = |trial: &Trial, flag: u8| {
        let plan = BatchPlan::from_bytes(&[0, 0, 0, 0, flag], 1).unwrap();
        train_predictor(std::slice::from_ref(trial), 1, true, None, &cfg, BatchOrder::Planned(&plan), true).unwrap()
    };
    let (flipped, plain) = (run(&trial, 1), run(&reversed, 0));
    assert_eq!(flipped.windows, 1);
    assert_eq!(flipped.history.total, plain.history.total);
    assert_eq!(flipped.weights, plain.weights, "the plan's reversal is not the whole 75-frame window");
    assert_ne!(run(&trial, 0).weights, plain.weights, "reversal changed nothing");
}

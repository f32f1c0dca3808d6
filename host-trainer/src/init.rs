//! siMLPe's initialisation, seeded: a fresh model predicts "the last frame, repeated".
//!
//! | tensor | init |
//! |---|---|
//! | temporal layers, fc_out | Xavier-uniform with gain 1e-8, zero bias (siMLPe `reset_parameters`) |
//! | fc_in, classifier head | PyTorch `nn.Linear` default: `U(±1/sqrt(fan_in))` for weight and bias |
//! | LayerNorm | alpha 1, beta 0 |
//! | intention embedding | `N(0, 1)` (`nn.Embedding` default) |

use intentmotion_core::{ClassifierWeights, Linear, Matrix, PredictorWeights};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Gain of siMLPe's Xavier init of the temporal layers and fc_out.
const XAVIER_GAIN: f64 = 1e-8;

/// A freshly initialised predictor (with or without intention embedding) of `depth` blocks (the
/// paper's: [`intentmotion_core::BLOCKS`]).
pub fn predictor(seed: u64, conditioned: bool, depth: usize) -> Box<PredictorWeights<f32>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut weights = Box::new(PredictorWeights::zeroed(conditioned));
    weights.backbone.depth = depth;
    init_backbone(&mut rng, &mut weights.backbone);
    if conditioned {
        for v in weights.embedding.as_flattened_mut() {
            *v = rng.sample::<f32, _>(StandardNormal);
        }
    }
    weights
}

/// A freshly initialised classifier of `depth` blocks (see [`predictor`]).
pub fn classifier(seed: u64, depth: usize) -> Box<ClassifierWeights<f32>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut weights = Box::new(ClassifierWeights::zeroed());
    weights.backbone.depth = depth;
    init_backbone(&mut rng, &mut weights.backbone);
    pytorch_default(&mut rng, &mut weights.head.hidden1);
    pytorch_default(&mut rng, &mut weights.head.hidden2);
    pytorch_default(&mut rng, &mut weights.head.logits);
    weights
}

fn init_backbone(rng: &mut ChaCha8Rng, backbone: &mut intentmotion_core::Backbone<f32>) {
    pytorch_default(rng, &mut backbone.fc_in);
    for block in backbone.used_blocks_mut() {
        xavier(rng, &mut block.temporal);
    }
    xavier(rng, &mut backbone.fc_out.matrix);
    backbone.fc_out.bias = [0.0; intentmotion_core::FEATURES];
}

fn uniform(rng: &mut ChaCha8Rng, values: &mut [f32], bound: f64) {
    for v in values {
        *v = rng.random_range(-bound..bound) as f32;
    }
}

fn xavier<const IN: usize, const OUT: usize>(rng: &mut ChaCha8Rng, m: &mut Matrix<f32, IN, OUT>) {
    let bound = XAVIER_GAIN * (6.0 / (IN + OUT) as f64).sqrt();
    uniform(rng, m.weight.as_flattened_mut(), bound);
}

fn pytorch_default<const IN: usize, const OUT: usize>(rng: &mut ChaCha8Rng, l: &mut Linear<f32, IN, OUT>) {
    let bound = 1.0 / (IN as f64).sqrt();
    uniform(rng, l.matrix.weight.as_flattened_mut(), bound);
    uniform(rng, &mut l.bias, bound);
}

//! The training losses, each switchable for the ablation.
//!
//! All motion terms compare the `H` predicted frames `[B, H, 27]` with the `H` target frames,
//! viewed as `[B, H, 9 joints, 3]`; "L2" is the Euclidean distance of one joint in one frame. `H`
//! is the model's horizon: 10 (the paper's predictor, and the classifier's motion output) or 25
//! (a one-shot predictor); it is read off the predictions' shape.
//!
//! | term | definition |
//! |---|---|
//! | `re`  | mean L2 over batch, frames, joints (siMLPe's position loss) |
//! | `v`   | mean L2 of the frame-to-frame velocity error over batch, `H − 1` velocities, joints (siMLPe) |
//! | `rer` | `re` of the hand joint only |
//! | `vr`  | `v` of the hand joint only |
//! | `c`   | `0.05·L_r + 0.95·L_b` over collaborative samples only: `L_r` = L2 from the last predicted hand to the end effector (with a reach gate, only where the true last hand is that near it); `L_b` = mean over frames of `|mean_j ‖hand − j‖ (predicted) − mean_j ‖hand − j‖ (true)|`, j over the 8 other joints |
//! | `ce`  | cross-entropy of the classifier's logits against the window's label (or its share of label-1 frames), optionally class-weighted (PyTorch `CrossEntropyLoss(weight)`: `Σ w_y·nll / Σ w_y`) |
//!
//! The total is the plain sum of the enabled terms (every weight 1, as in the paper).
//!
//! A batch may be split into shards computed on different threads: every term is a sum over
//! the shard's samples divided by the *whole batch's* normaliser ([`Normalisers`]), so the
//! shards' terms and gradients add up exactly to the whole batch's.

use candle_core::{D, Result, Tensor};
use intentmotion_core::{JOINTS, RIGHT_WRIST};

/// Weight of `L_r` in `L_c`.
pub const C_REACH_WEIGHT: f64 = 0.05;
/// Weight of `L_b` in `L_c`.
pub const C_BODY_WEIGHT: f64 = 0.95;
/// Added under every square root so that a zero distance has a finite gradient.
const SQRT_EPS: f64 = 1e-12;

/// Which terms are on, and the hand joint they use.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LossConfig {
    /// `L_re`.
    pub re: bool,
    /// `L_v`.
    pub v: bool,
    /// `L_rer`.
    pub rer: bool,
    /// `L_vr`.
    pub vr: bool,
    /// `L_c`.
    pub c: bool,
    /// The hand joint (9-joint order; 6 = right wrist, the authors' code uses 5).
    pub hand: usize,
    /// `L_r` only for the samples whose *true* last hand is within this distance (metres) of the
    /// end effector: the pull to the end effector where the person reaches it, not while they are
    /// still metres away. `None`: every collaborative sample (the paper's).
    pub reach_gate: Option<f32>,
}

impl LossConfig {
    /// siMLPe's recipe: `L_re + L_v`.
    pub const SIMLPE: Self =
        Self { re: true, v: true, rer: false, vr: false, c: false, hand: RIGHT_WRIST, reach_gate: None };
    /// IntentMotion's recipe: every term.
    pub const FULL: Self =
        Self { re: true, v: true, rer: true, vr: true, c: true, hand: RIGHT_WRIST, reach_gate: None };
}

/// `re+v+rer+vr+c, hand 6[, reach gate 0.3 m]`: the terms on, as the weight file's note and reports name them.
impl std::fmt::Display for LossConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let terms = [(self.re, "re"), (self.v, "v"), (self.rer, "rer"), (self.vr, "vr"), (self.c, "c")];
        let on: Vec<&str> = terms.iter().filter(|(on, _)| *on).map(|&(_, name)| name).collect();
        write!(f, "{}, hand {}", if on.is_empty() { "none".to_string() } else { on.join("+") }, self.hand)?;
        match self.reach_gate {
            Some(gate) if self.c => write!(f, ", reach gate {gate} m"),
            _ => Ok(()),
        }
    }
}

/// The whole batch's counts that turn sums over a shard into the batch's means.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Normalisers {
    /// Samples in the whole batch.
    pub samples: usize,
    /// Collaborative samples in the whole batch.
    pub collaborative: usize,
    /// Sum of the cross-entropy weights `w_y` over the whole batch.
    pub ce_weight: f64,
}

/// One shard's targets, as tensors.
#[derive(Clone, Debug)]
pub struct Targets {
    /// `[B, H, 27]` true future frames.
    pub frames: Tensor,
    /// `[B, 3]` end effector (the hand's target for `L_c`).
    pub end_effector: Tensor,
    /// `[B]` f32: 1 for a collaborative sample, else 0.
    pub collaborative: Tensor,
    /// `[B]` u32 intention labels.
    pub labels: Tensor,
    /// `[B]` f32 cross-entropy target `p(non-collaborative)`: the label itself (0 or 1), or a
    /// soft target in between.
    pub non_collaborative: Tensor,
    /// `[B]` f32 per-sample cross-entropy weights (`w_y`).
    pub ce_weights: Tensor,
    /// The whole batch's normalisers.
    pub norm: Normalisers,
}

/// `Σ x / (samples · elements of x per sample)`: the batch mean of `x` `[B, ..]`.
fn batch_mean(x: &Tensor, norm: &Normalisers) -> Result<Tensor> {
    let per_sample = x.elem_count() / x.dim(0)?.max(1);
    x.sum_all()?.affine(1.0 / (norm.samples * per_sample).max(1) as f64, 0.0)
}

/// The enabled terms of one batch: `(name, scalar tensor)`.
pub type Terms = Vec<(&'static str, Tensor)>;

/// The motion terms of `cfg` for predicted frames `pred` `[B, H, 27]` and true frames
/// `t.frames` of the same shape.
///
/// # Errors
/// Shape errors (`pred` and `t.frames` of different shapes).
pub fn motion_terms(cfg: &LossConfig, pred: &Tensor, t: &Targets) -> Result<Terms> {
    if pred.dims() != t.frames.dims() {
        return Err(candle_core::Error::Msg(format!(
            "predicted frames {:?} and target frames {:?} differ in shape",
            pred.dims(),
            t.frames.dims()
        )));
    }
    let (b, h) = (pred.dim(0)?, pred.dim(1)?);
    let pred = pred.reshape((b, h, JOINTS, 3))?;
    let truth = t.frames.reshape((b, h, JOINTS, 3))?;
    let velocity =
        |x: &Tensor| -> Result<Tensor> { x.narrow(1, 1, h.saturating_sub(1))? - x.narrow(1, 0, h.saturating_sub(1))? };
    let hand = |x: &Tensor| x.narrow(2, cfg.hand, 1);
    let mut terms = Terms::new();
    if cfg.re {
        terms.push(("re", batch_mean(&distance(&pred, &truth)?, &t.norm)?));
    }
    if cfg.v || cfg.vr {
        let (vp, vt) = (velocity(&pred)?, velocity(&truth)?); // [B, H − 1, 9, 3]
        if cfg.v {
            terms.push(("v", batch_mean(&distance(&vp, &vt)?, &t.norm)?));
        }
        if cfg.vr {
            terms.push(("vr", batch_mean(&distance(&hand(&vp)?, &hand(&vt)?)?, &t.norm)?));
        }
    }
    if cfg.rer {
        terms.push(("rer", batch_mean(&distance(&hand(&pred)?, &hand(&truth)?)?, &t.norm)?));
    }
    if cfg.c {
        terms.push(("c", collaboration(cfg.hand, cfg.reach_gate, &pred, &truth, t)?));
    }
    Ok(terms)
}

/// `L_c` for `pred`, `truth` `[B, H, 9, 3]`.
fn collaboration(hand: usize, gate_m: Option<f32>, pred: &Tensor, truth: &Tensor, t: &Targets) -> Result<Tensor> {
    let (b, frames) = (pred.dim(0)?, pred.dim(1)?);
    // L_r: last predicted hand (frame H − 1) [B, 3] to the end effector [B, 3] → [B]
    let last_hand = |x: &Tensor| x.narrow(1, frames.saturating_sub(1), 1)?.narrow(2, hand, 1)?.reshape((b, 3));
    let mut reach = distance(&last_hand(pred)?, &t.end_effector)?;
    if let Some(gate) = gate_m {
        // 1 where the true last hand is within the gate of the end effector, else 0 [B]
        let near = distance(&last_hand(truth)?, &t.end_effector)?.le(f64::from(gate))?.to_dtype(pred.dtype())?;
        reach = (reach * near)?;
    }
    // L_b: mean distance hand → other joints per frame [B, H], predicted vs true
    let spread = |x: &Tensor| -> Result<Tensor> {
        let h = x.narrow(2, hand, 1)?; // [B, H, 1, 3]
        // The hand's distance to itself is sqrt(eps) on both sides and cancels in the difference.
        distance(&x.broadcast_sub(&h)?, &Tensor::zeros_like(x)?)?.sum(D::Minus1)?.affine(1.0 / (JOINTS - 1) as f64, 0.0)
    };
    let body = (spread(pred)? - spread(truth)?)?.abs()?.mean(1)?; // [B]
    let per_sample = ((reach * C_REACH_WEIGHT)? + (body * C_BODY_WEIGHT)?)?;
    let masked = (per_sample * &t.collaborative)?.sum_all()?;
    masked.affine(1.0 / t.norm.collaborative.max(1) as f64, 0.0)
}

/// The classifier's cross-entropy: `logits` `[B, 2]` against the target distribution
/// `[1 − q, q]` with `q = t.non_collaborative`, weighted by `t.ce_weights`. For a 0/1 target this
/// is exactly PyTorch's `CrossEntropyLoss(weight)` (the other class's term is `0 · log p = 0`).
///
/// # Errors
/// Shape errors.
pub fn cross_entropy(logits: &Tensor, t: &Targets) -> Result<Tensor> {
    let log_p = logits.broadcast_sub(&logits.log_sum_exp(D::Minus1)?.unsqueeze(1)?)?; // [B, 2]
    let q = t.non_collaborative.unsqueeze(1)?; // [B, 1]
    let target = Tensor::cat(&[&q.affine(-1.0, 1.0)?, &q], 1)?; // [B, 2]
    let nll = (log_p * target)?.sum(1)?.neg()?; // [B]
    let weighted = (nll * &t.ce_weights)?.sum_all()?;
    weighted.affine(if t.norm.ce_weight > 0.0 { 1.0 / t.norm.ce_weight } else { 0.0 }, 0.0)
}

/// Euclidean distance over the last axis of two equally shaped tensors: `[.., 3] → [..]`.
fn distance(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    (a - b)?.sqr()?.sum(D::Minus1)?.affine(1.0, SQRT_EPS)?.sqrt()
}

//! The intention classifier: backbone (no embedding) → mean of DCT rows 0..10 → MLP head.
//!
//! ```text
//! backbone(window, 0)                  → z [27][50]              (DCT domain)
//! mean of fc_out(z)'s rows 0..10       → head input  [27]        (Backbone::pooled)
//! 27 → 128 → ReLU → 64 → ReLU → 2      → logits      [2]
//! argmax (tie → label 0)               → Intention
//! ```
//! Over a rollout (3 steps of 10 frames) the reported intention is the mode of the 3 step labels.

use crate::backbone::Scratch;
use crate::dct::{IDCT_COLS, IDCT_ROW_SUMS};
use crate::dims::{FEATURES, FRAMES_IN, FRAMES_OUT, Frame, INTENTIONS, ONE_SHOT_FRAMES, ROLLOUT_FRAMES, ROLLOUT_STEPS};
use crate::element::Element;
use crate::predictor::{RolloutScratch, rollout};
use crate::weights::{ClassifierWeights, Head, Horizon, PredictorWeights};
use crate::window::{Intention, Window};

/// One classification.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Classification {
    /// The head's logits, `[collaborative, non-collaborative]`.
    pub logits: [f32; INTENTIONS],
    /// The argmax of `logits` (tie → collaborative).
    pub intention: Intention,
}

/// A rollout whose every step was labelled by the classifier.
#[derive(Clone, Debug, PartialEq)]
pub struct LabelledRollout {
    /// The 25 predicted frames.
    pub frames: [Frame; ROLLOUT_FRAMES],
    /// The classification of the window at each of the 3 steps.
    pub steps: [Classification; ROLLOUT_STEPS],
    /// The mode of the 3 step labels (the paper's rule).
    pub intention: Intention,
}

impl<E: Element> ClassifierWeights<E> {
    /// Classifies the intention of the person in `window`.
    pub fn classify(&self, window: &Window, scratch: &mut Scratch) -> Classification {
        self.classify_frames(window.frames(), scratch)
    }

    /// Classifies `window` and returns the classifier network's own 10-frame motion output too.
    pub fn classify_with_motion(
        &self,
        window: &Window,
        scratch: &mut Scratch,
    ) -> (Classification, [Frame; FRAMES_OUT]) {
        let class = self.classify_frames(window.frames(), scratch);
        (class, self.backbone.motion(window.frames(), scratch, &IDCT_COLS, &IDCT_ROW_SUMS))
    }

    /// The paper's pipeline: at each of the 3 steps the classifier labels the current window and
    /// `predictor` predicts the next 10 frames with that label. A one-shot predictor predicts all
    /// 25 frames at the first step, with the observed window's label; steps 2 and 3 label the
    /// windows that end 10 and 20 frames into that prediction.
    pub fn rollout_with<P: Element>(
        &self,
        predictor: &PredictorWeights<P>,
        window: &Window,
        scratch: &mut RolloutScratch,
    ) -> LabelledRollout {
        let mut one_shot: Option<[Frame; ONE_SHOT_FRAMES]> = None;
        let mut step = 0usize;
        self.labelled_rollout(window, scratch, |frames, intention, forward| {
            let first = step.saturating_mul(FRAMES_OUT);
            step = step.saturating_add(1);
            if predictor.horizon != Horizon::OneShot {
                return predictor.forward_frames(frames, intention, forward);
            }
            let all = one_shot.get_or_insert_with(|| predictor.one_shot(frames, intention, forward));
            core::array::from_fn(|t| all.get(first.saturating_add(t)).copied().unwrap_or([0.0; FEATURES]))
        })
    }

    /// The classifier network rolled out on its own motion output, labelling each step.
    pub fn self_rollout(&self, window: &Window, scratch: &mut RolloutScratch) -> LabelledRollout {
        self.labelled_rollout(window, scratch, |frames, _, forward| {
            self.backbone.motion(frames, forward, &IDCT_COLS, &IDCT_ROW_SUMS)
        })
    }

    fn labelled_rollout(
        &self,
        window: &Window,
        scratch: &mut RolloutScratch,
        mut predict: impl FnMut(&[Frame; FRAMES_IN], Intention, &mut Scratch) -> [Frame; FRAMES_OUT],
    ) -> LabelledRollout {
        let mut steps =
            [Classification { logits: [0.0; INTENTIONS], intention: Intention::Collaborative }; ROLLOUT_STEPS];
        let mut step = steps.iter_mut();
        let frames = rollout(window, scratch, |frames, forward| {
            let class = self.classify_frames(frames, forward);
            if let Some(slot) = step.next() {
                *slot = class;
            }
            predict(frames, class.intention, forward)
        });
        let intention = Intention::mode_of_3(steps.map(|s| s.intention));
        LabelledRollout { frames, steps, intention }
    }

    fn classify_frames(&self, frames: &[Frame; FRAMES_IN], scratch: &mut Scratch) -> Classification {
        self.backbone.forward(frames, &[0.0; FEATURES], scratch);
        let logits = self.head.forward(&self.backbone.pooled(scratch));
        let intention = if logits[1] > logits[0] { Intention::NonCollaborative } else { Intention::Collaborative };
        Classification { logits, intention }
    }
}

impl<E: Element> Head<E> {
    /// `[27] → [2]` logits.
    pub fn forward(&self, pooled: &[f32; FEATURES]) -> [f32; INTENTIONS] {
        let mut h1 = [[0.0; crate::dims::HEAD_HIDDEN1]; 1];
        self.hidden1.apply(&[*pooled], &mut h1);
        relu(&mut h1);
        let mut h2 = [[0.0; crate::dims::HEAD_HIDDEN2]; 1];
        self.hidden2.apply(&h1, &mut h2);
        relu(&mut h2);
        let mut logits = [[0.0; INTENTIONS]; 1];
        self.logits.apply(&h2, &mut logits);
        let [logits] = logits;
        logits
    }
}

fn relu<const N: usize>(x: &mut [[f32; N]; 1]) {
    for v in x.iter_mut().flatten() {
        *v = v.max(0.0);
    }
}

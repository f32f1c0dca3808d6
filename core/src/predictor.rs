//! The motion predictor: one forward (10 frames) and the 25-frame autoregressive rollout.
//!
//! ```text
//! backbone(window, embedding[intention])  → z [27][50]          (DCT domain)
//! IDCT rows 0..10 of fc_out(z)            → [10][27]            (Backbone::motion)
//! + window[49] (the last observed frame)  → 10 predicted frames
//! ```
//! The rollout runs this 3 times, each time sliding the 50-frame window by the 10 frames just
//! predicted, with the same intention, and reports the first 25 of the 30 frames.

use crate::backbone::Scratch;
use crate::dims::{FEATURES, FRAMES_IN, FRAMES_OUT, Frame, ROLLOUT_FRAMES, ROLLOUT_STEPS};
use crate::element::Element;
use crate::weights::PredictorWeights;
use crate::window::{Intention, Window};

/// Working memory of a rollout: the sliding window and one forward's scratch (29 KB).
#[derive(Clone, Debug)]
pub struct RolloutScratch {
    /// The sliding window, `[50][27]`.
    window: [Frame; FRAMES_IN],
    /// The forward pass's scratch.
    pub(crate) forward: Scratch,
}

impl RolloutScratch {
    /// Zeroed rollout scratch.
    pub const fn new() -> Self {
        Self { window: [[0.0; FEATURES]; FRAMES_IN], forward: Scratch::new() }
    }
}

impl Default for RolloutScratch {
    fn default() -> Self {
        Self::new()
    }
}

impl<E: Element> PredictorWeights<E> {
    /// Predicts the 10 frames after `window` for a person with intention `intention`.
    /// A predictor without a trained embedding (`conditioned == false`) ignores `intention`.
    pub fn forward(&self, window: &Window, intention: Intention, scratch: &mut Scratch) -> [Frame; FRAMES_OUT] {
        self.forward_frames(window.frames(), intention, scratch)
    }

    /// Predicts the 25 frames after `window`, autoregressively (3 × 10 frames).
    pub fn rollout(
        &self,
        window: &Window,
        intention: Intention,
        scratch: &mut RolloutScratch,
    ) -> [Frame; ROLLOUT_FRAMES] {
        rollout(window, scratch, |frames, forward| self.forward_frames(frames, intention, forward))
    }

    pub(crate) fn forward_frames(
        &self,
        frames: &[Frame; FRAMES_IN],
        intention: Intention,
        scratch: &mut Scratch,
    ) -> [Frame; FRAMES_OUT] {
        let offset = self.embedding.get(intention.label()).unwrap_or(&[0.0; FEATURES]);
        self.backbone.forward(frames, offset, scratch);
        self.backbone.motion(frames, scratch)
    }
}

/// The autoregressive rollout shared by the predictor and the classifier pipelines: `step`
/// predicts 10 frames from the current 50; the window then slides by those 10.
pub(crate) fn rollout(
    window: &Window,
    scratch: &mut RolloutScratch,
    mut step: impl FnMut(&[Frame; FRAMES_IN], &mut Scratch) -> [Frame; FRAMES_OUT],
) -> [Frame; ROLLOUT_FRAMES] {
    let RolloutScratch { window: sliding, forward } = scratch;
    *sliding = *window.frames();
    let mut out = [[0.0; FEATURES]; ROLLOUT_FRAMES];
    for chunk in out.chunks_mut(FRAMES_OUT).take(ROLLOUT_STEPS) {
        let predicted = step(sliding, forward);
        for (dst, src) in chunk.iter_mut().zip(&predicted) {
            *dst = *src;
        }
        sliding.copy_within(FRAMES_OUT.., 0);
        for (dst, src) in sliding.iter_mut().skip(FRAMES_IN - FRAMES_OUT).zip(&predicted) {
            *dst = *src;
        }
    }
    out
}

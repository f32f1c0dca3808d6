//! The intention classifier: backbone (no embedding) → mean of DCT rows 0..10 → MLP head.
//!
//! ```text
//! backbone(window, 0)                  → z [27][50]              (DCT domain)
//! mean of fc_out(z)'s rows 0..10       → head input  [27]        (Backbone::pooled)
//! 27 → 128 → ReLU → 64 → ReLU → 2      → logits      [2]
//! argmax (tie → label 0)               → Intention
//! ```
//! Over a rollout (3 steps of 10 frames) the reported intention is the mode of the 3 step labels.
//!
//! A classifier of [`InputFrame::EndEffector`](crate::InputFrame) sees the window from the
//! robot's end effector at its last frame: the backbone subtracts that point from every joint
//! (on the DCT's DC row, see [`crate::backbone`]); the steps of a rollout are seen from the same
//! point.

use crate::backbone::Scratch;
use crate::dct::{IDCT_COLS, IDCT_ROW_SUMS};
use crate::dims::{FEATURES, FRAMES_IN, FRAMES_OUT, Frame, INTENTIONS, ONE_SHOT_FRAMES, ROLLOUT_FRAMES, ROLLOUT_STEPS};
use crate::element::Element;
use crate::error::EndEffectorError;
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
    /// Classifies the intention of the person in `window`. `end_effector` is the robot's end
    /// effector at the window's last frame (metres, the window's frame): a classifier of the
    /// world frame ignores it, one of [`InputFrame::EndEffector`](crate::InputFrame) needs it.
    ///
    /// # Errors
    /// See [`Backbone::origin`](crate::Backbone::origin).
    pub fn classify(
        &self,
        window: &Window,
        end_effector: Option<[f32; 3]>,
        scratch: &mut Scratch,
    ) -> Result<Classification, EndEffectorError> {
        Ok(self.classify_frames(window.frames(), self.backbone.origin(end_effector)?, scratch))
    }

    /// Classifies `window` and returns the classifier network's own 10-frame motion output too
    /// (in the window's frame).
    ///
    /// # Errors
    /// See [`Backbone::origin`](crate::Backbone::origin).
    pub fn classify_with_motion(
        &self,
        window: &Window,
        end_effector: Option<[f32; 3]>,
        scratch: &mut Scratch,
    ) -> Result<(Classification, [Frame; FRAMES_OUT]), EndEffectorError> {
        let class = self.classify_frames(window.frames(), self.backbone.origin(end_effector)?, scratch);
        Ok((class, self.backbone.motion(window.frames(), scratch, &IDCT_COLS, &IDCT_ROW_SUMS)))
    }

    /// The paper's pipeline: at each of the 3 steps the classifier labels the current window and
    /// `predictor` predicts the next 10 frames with that label. A one-shot predictor predicts all
    /// 25 frames at the first step, with the observed window's label; steps 2 and 3 label the
    /// windows that end 10 and 20 frames into that prediction. Every step is seen from
    /// `end_effector` (the robot's end effector at the observed window's last frame), by the
    /// classifier and by the predictor, each as its own [`InputFrame`](crate::InputFrame) says.
    ///
    /// # Errors
    /// See [`Backbone::origin`](crate::Backbone::origin).
    pub fn rollout_with<P: Element>(
        &self,
        predictor: &PredictorWeights<P>,
        window: &Window,
        end_effector: Option<[f32; 3]>,
        scratch: &mut RolloutScratch,
    ) -> Result<LabelledRollout, EndEffectorError> {
        let mut one_shot: Option<[Frame; ONE_SHOT_FRAMES]> = None;
        let mut step = 0usize;
        let origin = self.backbone.origin(end_effector)?;
        let predictor_origin = predictor.backbone.origin(end_effector)?;
        Ok(self.labelled_rollout(window, origin, scratch, |frames, intention, forward| {
            let first = step.saturating_mul(FRAMES_OUT);
            step = step.saturating_add(1);
            if predictor.horizon != Horizon::OneShot {
                return predictor.forward_frames(frames, predictor_origin, intention, forward);
            }
            let all = one_shot.get_or_insert_with(|| predictor.one_shot(frames, predictor_origin, intention, forward));
            core::array::from_fn(|t| all.get(first.saturating_add(t)).copied().unwrap_or([0.0; FEATURES]))
        }))
    }

    /// The classifier network rolled out on its own motion output, labelling each step.
    ///
    /// # Errors
    /// See [`Backbone::origin`](crate::Backbone::origin).
    pub fn self_rollout(
        &self,
        window: &Window,
        end_effector: Option<[f32; 3]>,
        scratch: &mut RolloutScratch,
    ) -> Result<LabelledRollout, EndEffectorError> {
        let origin = self.backbone.origin(end_effector)?;
        Ok(self.labelled_rollout(window, origin, scratch, |frames, _, forward| {
            self.backbone.motion(frames, forward, &IDCT_COLS, &IDCT_ROW_SUMS)
        }))
    }

    fn labelled_rollout(
        &self,
        window: &Window,
        origin: [f32; 3],
        scratch: &mut RolloutScratch,
        mut predict: impl FnMut(&[Frame; FRAMES_IN], Intention, &mut Scratch) -> [Frame; FRAMES_OUT],
    ) -> LabelledRollout {
        let mut steps =
            [Classification { logits: [0.0; INTENTIONS], intention: Intention::Collaborative }; ROLLOUT_STEPS];
        let mut step = steps.iter_mut();
        let frames = rollout(window, scratch, |frames, forward| {
            let class = self.classify_frames(frames, origin, forward);
            if let Some(slot) = step.next() {
                *slot = class;
            }
            predict(frames, class.intention, forward)
        });
        let intention = Intention::mode_of_3(steps.map(|s| s.intention));
        LabelledRollout { frames, steps, intention }
    }

    fn classify_frames(&self, frames: &[Frame; FRAMES_IN], origin: [f32; 3], scratch: &mut Scratch) -> Classification {
        self.backbone.forward(frames, &origin, &[0.0; FEATURES], scratch);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{EndEffectorError, InputFrame};

    /// A classifier whose logits depend on where the window is (every weight non-zero).
    fn classifier(input: InputFrame) -> Box<ClassifierWeights<f32>> {
        let mut c = Box::new(ClassifierWeights::<f32>::zeroed());
        for (i, row) in c.backbone.fc_in.matrix.weight.iter_mut().enumerate() {
            for (o, w) in row.iter_mut().enumerate() {
                *w = ((i * 5 + o * 3) % 7) as f32 * 0.05 - 0.15;
            }
        }
        c.backbone.fc_out.matrix.weight = c.backbone.fc_in.matrix.weight;
        c.backbone.depth = 1;
        c.backbone.blocks[0].temporal.weight =
            core::array::from_fn(|i| core::array::from_fn(|o| ((i + 2 * o) % 5) as f32 * 0.01));
        c.head.hidden1.matrix.weight =
            core::array::from_fn(|i| core::array::from_fn(|o| ((i * 3 + o) % 11) as f32 * 0.02 - 0.1));
        c.head.hidden2.matrix.weight =
            core::array::from_fn(|i| core::array::from_fn(|o| ((i + o * 7) % 13) as f32 * 0.01 - 0.06));
        c.head.logits.matrix.weight =
            core::array::from_fn(|i| [(i % 3) as f32 * 0.1 - 0.1, (i % 4) as f32 * 0.1 - 0.15]);
        c.backbone.input = input;
        c
    }

    fn window(shift: [f32; 3]) -> Window {
        Window::new(core::array::from_fn(|t| core::array::from_fn(|f| 0.03 * t as f32 + 0.1 * f as f32 - shift[f % 3])))
            .unwrap()
    }

    /// Seen from the end effector `c`, a window classifies as the world-frame classifier (the
    /// same weights) classifies the window minus `c`, to within the rounding of the DC shift.
    #[test]
    fn the_end_effector_frame_is_the_window_minus_the_end_effector() {
        let (relative, world) = (classifier(InputFrame::EndEffector), classifier(InputFrame::World));
        let mut scratch = Box::new(Scratch::new());
        let c = [1.5, -2.0, 0.75];
        let seen = relative.classify(&window([0.0; 3]), Some(c), &mut scratch).unwrap();
        let moved = world.classify(&window(c), None, &mut scratch).unwrap();
        let unmoved = world.classify(&window([0.0; 3]), None, &mut scratch).unwrap();
        for k in 0..INTENTIONS {
            assert!((seen.logits[k] - moved.logits[k]).abs() < 1e-4, "{:?} vs {:?}", seen.logits, moved.logits);
            assert!((seen.logits[k] - unmoved.logits[k]).abs() > 1e-3, "the test must see the shift");
        }
        let zero = relative.classify(&window([0.0; 3]), Some([0.0; 3]), &mut scratch).unwrap();
        assert_eq!(zero, unmoved, "a zero origin changes no bit");
    }

    #[test]
    fn the_end_effector_is_needed_only_by_its_frame() {
        let (relative, world) = (classifier(InputFrame::EndEffector), classifier(InputFrame::World));
        let mut scratch = Box::new(RolloutScratch::new());
        let w = window([0.0; 3]);
        assert_eq!(relative.classify(&w, None, &mut scratch.forward), Err(EndEffectorError::NoEndEffector));
        let nan = relative.classify(&w, Some([0.0, f32::NAN, 0.0]), &mut scratch.forward);
        assert!(matches!(nan, Err(EndEffectorError::BadEndEffector { axis: 1, value }) if value.is_nan()), "{nan:?}");
        assert_eq!(
            relative.classify(&w, Some([0.0, 0.0, 25.0]), &mut scratch.forward),
            Err(EndEffectorError::BadEndEffector { axis: 2, value: 25.0 })
        );
        assert_eq!(relative.self_rollout(&w, None, &mut scratch), Err(EndEffectorError::NoEndEffector));
        let ignored = world.classify(&w, Some([9.0, 9.0, 9.0]), &mut scratch.forward);
        assert_eq!(ignored, world.classify(&w, None, &mut scratch.forward));
    }
}

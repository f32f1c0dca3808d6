//! The motion predictor: one forward (10 frames) and a 25-frame prediction.
//!
//! ```text
//! backbone(window − origin, embedding[intention])  → z [27][50]   (DCT domain)
//! IDCT rows 0..H of fc_out(z)                      → [H][27]      (Backbone::motion)
//! + window[49] (the last observed frame)           → H predicted frames
//! ```
//! `origin` is `[0; 3]` for a predictor of the world frame (the paper's) and the robot's end
//! effector at the window's last frame for one of [`InputFrame::EndEffector`](crate::InputFrame):
//! the network sees the person relative to the gripper, and adding the last observed frame puts
//! its prediction back in the window's frame.
//! A 25-frame prediction ([`PredictorWeights::rollout`]) depends on the model's [`Horizon`]:
//! a one-shot model (trained on 25-frame targets) takes IDCT rows 0..25 of one forward pass; a
//! 10-frame model (the paper's) runs 3 forwards, each time sliding the 50-frame window by the
//! 10 frames just predicted, with the same intention, and reports the first 25 of the 30 frames.

use crate::backbone::{Scratch, Seen, View, transform};
use crate::dct::{IDCT_COLS, IDCT_COLS_ONE_SHOT, IDCT_ROW_SUMS, IDCT_ROW_SUMS_ONE_SHOT};
use crate::dims::{FEATURES, FRAMES_IN, FRAMES_OUT, Frame, ONE_SHOT_FRAMES, ROLLOUT_FRAMES, ROLLOUT_STEPS};
use crate::element::Element;
use crate::error::EndEffectorError;
use crate::weights::{Horizon, PredictorWeights};
use crate::window::{EndEffector, Intention, Window};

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
    /// `end_effector` is what is known of the robot's end effector (metres, the window's frame,
    /// the same argument as [`ClassifierWeights::classify`](crate::ClassifierWeights::classify)'s):
    /// a predictor of the world or the body frame ignores it, one of the end effector's frame
    /// needs its position at the window's last frame (`end_effector.last`) and never reads a path.
    ///
    /// # Errors
    /// See [`Backbone::view`](crate::Backbone::view).
    pub fn forward(
        &self,
        window: &Window,
        intention: Intention,
        end_effector: EndEffector<'_>,
        scratch: &mut Scratch,
    ) -> Result<[Frame; FRAMES_OUT], EndEffectorError> {
        let view = self.backbone.view(window.frames(), end_effector)?;
        Ok(self.forward_frames(window.frames(), view, intention, scratch))
    }

    /// Predicts the 25 frames after `window`: one forward pass for a one-shot model, three
    /// (autoregressively, 3 × 10 frames) for a 10-frame model, every one seen from the same
    /// `end_effector` (as in [`PredictorWeights::forward`]).
    ///
    /// # Errors
    /// See [`Backbone::view`](crate::Backbone::view).
    pub fn rollout(
        &self,
        window: &Window,
        intention: Intention,
        end_effector: EndEffector<'_>,
        scratch: &mut RolloutScratch,
    ) -> Result<[Frame; ROLLOUT_FRAMES], EndEffectorError> {
        let view = self.backbone.view(window.frames(), end_effector)?;
        Ok(match self.horizon {
            Horizon::OneShot => self.one_shot(window.frames(), view, intention, &mut scratch.forward),
            Horizon::Rollout => {
                rollout(window, scratch, |frames, forward| self.forward_frames(frames, view, intention, forward))
            }
        })
    }

    /// Whether this predictor can run with `end_effector` (what [`PredictorWeights::forward`] and
    /// [`PredictorWeights::rollout`] check first), without running it.
    ///
    /// # Errors
    /// As [`PredictorWeights::forward`].
    pub fn check_end_effector(&self, end_effector: EndEffector<'_>) -> Result<(), EndEffectorError> {
        self.backbone.check_end_effector(end_effector)
    }

    /// The first 10 frames of one forward pass seen as `view` says (for a one-shot model: the
    /// first 10 of its 25, computed alone, which gives the same values).
    pub(crate) fn forward_frames(
        &self,
        frames: &[Frame; FRAMES_IN],
        view: View,
        intention: Intention,
        scratch: &mut Scratch,
    ) -> [Frame; FRAMES_OUT] {
        self.backbone.forward(frames, Seen::at(view), self.offset(intention), scratch);
        self.backbone.motion(frames, view.heading, scratch, &IDCT_COLS, &IDCT_ROW_SUMS)
    }

    /// All 25 frames of one forward pass (IDCT rows 0..25) seen as `view` says.
    pub(crate) fn one_shot(
        &self,
        frames: &[Frame; FRAMES_IN],
        view: View,
        intention: Intention,
        scratch: &mut Scratch,
    ) -> [Frame; ONE_SHOT_FRAMES] {
        transform(frames, None, scratch);
        self.one_shot_on_transform(frames, view, intention, scratch)
    }

    /// [`PredictorWeights::one_shot`] from the DCT of `frames` that [`transform`] left in
    /// `scratch` (the classifier's, in a pipeline command: the DCT is computed once for both).
    pub(crate) fn one_shot_on_transform(
        &self,
        frames: &[Frame; FRAMES_IN],
        view: View,
        intention: Intention,
        scratch: &mut Scratch,
    ) -> [Frame; ONE_SHOT_FRAMES] {
        self.backbone.run_on_transform(view, self.offset(intention), scratch);
        self.backbone.motion(frames, view.heading, scratch, &IDCT_COLS_ONE_SHOT, &IDCT_ROW_SUMS_ONE_SHOT)
    }

    /// The intention embedding row added after fc_in.
    fn offset(&self, intention: Intention) -> &[f32; FEATURES] {
        self.embedding.get(intention.label()).unwrap_or(&[0.0; FEATURES])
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dims::BLOCKS;
    use crate::weights::Block;

    /// A predictor whose every layer does something: deterministic small weights.
    fn busy(horizon: Horizon) -> Box<PredictorWeights<f32>> {
        let mut p = Box::new(PredictorWeights::<f32>::zeroed(true));
        let mut s = 7u32;
        let mut next = move || {
            s = s.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            ((s >> 8) % 2001) as f32 / 1000.0 - 1.0
        };
        let b = &mut p.backbone;
        b.fc_in.matrix.weight = core::array::from_fn(|_| core::array::from_fn(|_| 0.2 * next()));
        b.fc_out.matrix.weight = core::array::from_fn(|_| core::array::from_fn(|_| 0.2 * next()));
        b.fc_out.bias = core::array::from_fn(|_| 0.01 * next());
        for block in b.blocks.iter_mut().take(3) {
            block.temporal.weight = core::array::from_fn(|_| core::array::from_fn(|_| 0.1 * next()));
        }
        p.embedding = core::array::from_fn(|_| core::array::from_fn(|_| 0.1 * next()));
        p.horizon = horizon;
        p
    }

    fn window() -> Window {
        let frames = core::array::from_fn(|t| core::array::from_fn(|f| (f as f32 * 0.1) + (t as f32 * 0.01)));
        Window::new(frames).unwrap()
    }

    /// The intention's embedding row is added to fc_in's output, as a bias would be: a predictor
    /// with embedding `e` predicts what one with `e` folded into fc_in's bias predicts (to within
    /// the rounding of `(W x + b) + e` against `W x + (b + e)`), and the embedding counts.
    #[test]
    fn the_embedding_is_added_after_fc_in() {
        let (w, mut scratch) = (window(), Box::new(Scratch::new()));
        let p = busy(Horizon::Rollout);
        let intention = Intention::NonCollaborative;
        let mut folded = p.clone();
        folded.embedding = [[0.0; FEATURES]; crate::dims::INTENTIONS];
        for (b, e) in folded.backbone.fc_in.bias.iter_mut().zip(p.offset(intention)) {
            *b += *e;
        }
        let got = p.forward(&w, intention, EndEffector::UNKNOWN, &mut scratch).unwrap();
        let want = folded.forward(&w, intention, EndEffector::UNKNOWN, &mut scratch).unwrap();
        let plain = p.forward(&w, Intention::Collaborative, EndEffector::UNKNOWN, &mut scratch).unwrap();
        let worst = |a: &[Frame; FRAMES_OUT], b: &[Frame; FRAMES_OUT]| {
            crate::test_support::max_difference(a.iter().flatten(), b.iter().flatten())
        };
        assert!(worst(&got, &want) < 1e-4, "{}", worst(&got, &want));
        assert!(worst(&got, &plain) > 1e-3, "the embedding must count ({})", worst(&got, &plain));
    }

    /// A backbone runs its first `depth` blocks only: whatever the blocks beyond hold, its output
    /// is the output of the same weights with those blocks zeroed (a zero block is the identity).
    #[test]
    fn a_shallow_backbone_runs_only_its_blocks() {
        let (w, mut scratch) = (window(), Box::new(Scratch::new()));
        let deep = busy(Horizon::Rollout);
        let deep_out = deep.forward(&w, Intention::Collaborative, EndEffector::UNKNOWN, &mut scratch).unwrap();
        let mut shallow = deep.clone();
        shallow.backbone.depth = 2;
        let shallow_out = shallow.forward(&w, Intention::Collaborative, EndEffector::UNKNOWN, &mut scratch).unwrap();
        assert_ne!(shallow_out, deep_out, "block 2 of the busy predictor does something");
        assert_eq!(shallow.parameters(), deep.parameters() - 46 * (FRAMES_IN * FRAMES_IN + FRAMES_IN + 2 * FEATURES));
        shallow.backbone.blocks[2] = Block::zeroed();
        shallow.backbone.depth = BLOCKS;
        assert_eq!(
            shallow.forward(&w, Intention::Collaborative, EndEffector::UNKNOWN, &mut scratch).unwrap(),
            shallow_out
        );
    }

    /// A predictor of the end effector's frame is translation-equivariant: the same motion and
    /// end effector shifted by `d` are predicted shifted by `d` (to within the rounding of the
    /// DC shift), at every step of a rollout; a zero origin is the world frame's bit for bit.
    #[test]
    fn the_end_effector_frame_moves_the_prediction_with_the_scene() {
        let mut scratch = Box::new(RolloutScratch::new());
        for horizon in [Horizon::Rollout, Horizon::OneShot] {
            let mut relative = busy(horizon);
            let world = relative.clone();
            relative.backbone.input = crate::InputFrame::EndEffector;
            let (d, ee) = ([1.5f32, -2.0, 0.25], [0.3f32, 0.1, 1.0]);
            let w = window();
            let moved = Window::new(w.frames().map(|f| core::array::from_fn(|k| f[k] + d[k % 3]))).unwrap();
            let here = relative.rollout(&w, Intention::Collaborative, EndEffector::at(Some(ee)), &mut scratch).unwrap();
            let there_ee = core::array::from_fn(|k| ee[k] + d[k]);
            let there = relative
                .rollout(&moved, Intention::Collaborative, EndEffector::at(Some(there_ee)), &mut scratch)
                .unwrap();
            let in_world = world.rollout(&moved, Intention::Collaborative, EndEffector::UNKNOWN, &mut scratch).unwrap();
            let mut seen = 0.0f32;
            for (a, b) in here.iter().zip(&there) {
                for k in 0..FEATURES {
                    assert!((a[k] + d[k % 3] - b[k]).abs() < 2e-5, "{horizon:?}: {} vs {}", a[k] + d[k % 3], b[k]);
                }
            }
            for (a, b) in there.iter().zip(&in_world) {
                seen = a.iter().zip(b).fold(seen, |m, (x, y)| m.max((x - y).abs()));
            }
            assert!(seen > 1e-3, "the world-frame model must see the shift ({seen})");
            let zero =
                relative.rollout(&w, Intention::Collaborative, EndEffector::at(Some([0.0; 3])), &mut scratch).unwrap();
            assert_eq!(zero, world.rollout(&w, Intention::Collaborative, EndEffector::UNKNOWN, &mut scratch).unwrap());
            assert_eq!(
                relative.forward(&w, Intention::Collaborative, EndEffector::UNKNOWN, &mut scratch.forward),
                Err(EndEffectorError::NoEndEffector)
            );
            assert_eq!(relative.check_end_effector(EndEffector::UNKNOWN), Err(EndEffectorError::NoEndEffector));
            assert_eq!(
                relative.check_end_effector(EndEffector::at(Some([f32::INFINITY, 0.0, 0.0]))),
                Err(EndEffectorError::BadEndEffector { axis: 0, value: f32::INFINITY })
            );
            assert_eq!(relative.check_end_effector(EndEffector::at(Some(ee))), Ok(()));
            assert_eq!(world.check_end_effector(EndEffector::UNKNOWN), Ok(()));
        }
    }

    /// `frame` turned by `yaw` radians about the vertical axis through the origin, then moved by `d`.
    fn turned(frame: &Frame, yaw: f32, d: [f32; 3]) -> Frame {
        let (s, c) = yaw.sin_cos();
        let mut out = *frame;
        for (joint, moved) in frame.chunks_exact(3).zip(out.chunks_exact_mut(3)) {
            moved[0] = c * joint[0] - s * joint[1] + d[0];
            moved[1] = s * joint[0] + c * joint[1] + d[1];
            moved[2] = joint[2] + d[2];
        }
        out
    }

    /// A predictor of the person's frame is equivariant to the floor's moves: the same motion
    /// turned about the vertical axis and moved is predicted turned and moved (to within f32
    /// rounding), at every step of a rollout and for every yaw; a world-frame model is not.
    #[test]
    fn the_body_frame_turns_and_moves_the_prediction_with_the_scene() {
        let mut scratch = Box::new(RolloutScratch::new());
        for horizon in [Horizon::Rollout, Horizon::OneShot] {
            let world = busy(horizon);
            let mut body = world.clone();
            body.backbone.input = crate::InputFrame::Body;
            let w = window();
            let here = body.rollout(&w, Intention::NonCollaborative, EndEffector::UNKNOWN, &mut scratch).unwrap();
            assert_eq!(
                body.forward(&w, Intention::NonCollaborative, EndEffector::UNKNOWN, &mut scratch.forward).unwrap()[..],
                here[..10]
            );
            for (yaw, d) in [(0.5f32, [1.0f32, -1.0, 0.0]), (core::f32::consts::PI, [0.0; 3]), (-1.3, [-3.0, 2.0, 0.4])]
            {
                let moved = Window::new(w.frames().map(|f| turned(&f, yaw, [0.0; 3]))).unwrap();
                let moved = Window::new(moved.frames().map(|f| turned(&f, 0.0, d))).unwrap();
                let there =
                    body.rollout(&moved, Intention::NonCollaborative, EndEffector::UNKNOWN, &mut scratch).unwrap();
                let mut worst = 0.0f32;
                for (a, b) in here.iter().zip(&there) {
                    let a = turned(a, yaw, d);
                    worst = a.iter().zip(b).fold(worst, |m, (x, y)| m.max((x - y).abs()));
                }
                assert!(worst < 5e-5, "{horizon:?}, yaw {yaw}: {worst} m");
                let in_world =
                    world.rollout(&moved, Intention::NonCollaborative, EndEffector::UNKNOWN, &mut scratch).unwrap();
                let expected = here.map(|f| turned(&f, yaw, d));
                let off = in_world
                    .iter()
                    .zip(&expected)
                    .flat_map(|(a, b)| a.iter().zip(b))
                    .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
                assert!(off > 1e-3, "the world-frame model must see the move ({off})");
            }
        }
    }

    /// A one-shot model's 25 frames are one forward pass, and its first 10 equal its 10-frame
    /// forward bit for bit; a 10-frame model's rollout is 3 forwards.
    #[test]
    fn one_shot_and_rollout_horizons() {
        let (w, mut scratch) = (window(), Box::new(RolloutScratch::new()));
        let one_shot = busy(Horizon::OneShot);
        let all = one_shot.rollout(&w, Intention::NonCollaborative, EndEffector::UNKNOWN, &mut scratch).unwrap();
        let first =
            one_shot.forward(&w, Intention::NonCollaborative, EndEffector::UNKNOWN, &mut scratch.forward).unwrap();
        assert_eq!(all[..FRAMES_OUT], first[..]);
        let ten = busy(Horizon::Rollout);
        let rolled = ten.rollout(&w, Intention::NonCollaborative, EndEffector::UNKNOWN, &mut scratch).unwrap();
        assert_eq!(rolled[..FRAMES_OUT], first[..], "same weights, same first forward");
        assert_ne!(rolled[FRAMES_OUT..], all[FRAMES_OUT..], "steps 2 and 3 slide the window");
    }

    /// A one-shot model whose only weights are fc_out's bias `b` adds `b` to every DCT row of a
    /// zero motion, so frame `t` of its 25 is the last frame + `b · Σ_k IDCT[t][k]`: checked
    /// against the orthonormal 50-point inverse DCT computed here in f64, which none of the
    /// model's tables are made from.
    #[test]
    fn a_one_shot_model_predicts_25_frames_of_the_inverse_dct() {
        let mut p = Box::new(PredictorWeights::<f32>::zeroed(false));
        p.horizon = Horizon::OneShot;
        p.backbone.fc_out.bias = core::array::from_fn(|f| 0.01 * (f as f32 - 13.0));
        let w = window();
        let got = p.rollout(&w, Intention::Collaborative, EndEffector::UNKNOWN, &mut RolloutScratch::new()).unwrap();
        assert_eq!(got.len(), ROLLOUT_FRAMES);
        let n = FRAMES_IN as f64;
        for (t, frame) in got.iter().enumerate() {
            let row_sum: f64 = (0..FRAMES_IN)
                .map(|k| {
                    let c = if k == 0 { (1.0 / n).sqrt() } else { (2.0 / n).sqrt() };
                    c * (core::f64::consts::PI * (2 * t + 1) as f64 * k as f64 / (2.0 * n)).cos()
                })
                .sum();
            for f in 0..FEATURES {
                let want = f64::from(w.frames()[FRAMES_IN - 1][f]) + f64::from(p.backbone.fc_out.bias[f]) * row_sum;
                let error = (f64::from(frame[f]) - want).abs();
                assert!(error < 1e-5, "frame {t} feature {f}: {} vs {want}", frame[f]);
            }
        }
    }
}

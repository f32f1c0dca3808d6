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
//! point. One of [`InputFrame::GripperPath`](crate::InputFrame) also reads the end effector's path
//! over the window in the left wrist's slot; at rollout steps 2 and 3 the path moves on with the
//! window, the end effector held where it was last seen (its future is not known).

use crate::backbone::{Scratch, Seen};
use crate::dct::{IDCT_COLS, IDCT_ROW_SUMS};
use crate::dims::{FEATURES, FRAMES_IN, FRAMES_OUT, Frame, INTENTIONS, ONE_SHOT_FRAMES, ROLLOUT_FRAMES, ROLLOUT_STEPS};
use crate::element::Element;
use crate::error::EndEffectorError;
use crate::predictor::{RolloutScratch, rollout};
use crate::weights::{ClassifierWeights, Head, Horizon, PredictorWeights};
use crate::window::{EndEffector, Intention, Window};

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
    /// Classifies the intention of the person in `window`. `end_effector` is what is known of the
    /// robot's end effector (metres, the window's frame): a classifier of the world frame ignores
    /// it, one of [`InputFrame::EndEffector`](crate::InputFrame) needs its position at the last
    /// frame, one of [`InputFrame::GripperPath`](crate::InputFrame) its path.
    ///
    /// # Errors
    /// See [`Backbone::view`](crate::Backbone::view); [`EndEffectorError::NoEndEffectorPath`]
    /// for a classifier of the gripper's path given none.
    pub fn classify(
        &self,
        window: &Window,
        end_effector: EndEffector<'_>,
        scratch: &mut Scratch,
    ) -> Result<Classification, EndEffectorError> {
        Ok(self.classify_frames(window.frames(), self.backbone.seen(window.frames(), end_effector)?, scratch))
    }

    /// Whether this classifier can run with `end_effector` (what [`ClassifierWeights::classify`]
    /// checks first), without running it.
    ///
    /// # Errors
    /// As [`ClassifierWeights::classify`].
    pub fn check_end_effector(&self, end_effector: EndEffector<'_>) -> Result<(), EndEffectorError> {
        self.backbone.check_seen(end_effector)
    }

    /// Classifies `window` and returns the classifier network's own 10-frame motion output too
    /// (in the window's frame; for a classifier of the gripper's path, its left wrist's slot is a
    /// motion of the end effector's path added to the window's left wrist, not a left wrist).
    ///
    /// # Errors
    /// As [`ClassifierWeights::classify`].
    pub fn classify_with_motion(
        &self,
        window: &Window,
        end_effector: EndEffector<'_>,
        scratch: &mut Scratch,
    ) -> Result<(Classification, [Frame; FRAMES_OUT]), EndEffectorError> {
        let seen = self.backbone.seen(window.frames(), end_effector)?;
        let class = self.classify_frames(window.frames(), seen, scratch);
        Ok((class, self.backbone.motion(window.frames(), seen.view.heading, scratch, &IDCT_COLS, &IDCT_ROW_SUMS)))
    }

    /// The paper's pipeline: at each of the 3 steps the classifier labels the current window and
    /// `predictor` predicts the next 10 frames with that label. A one-shot predictor predicts all
    /// 25 frames at the first step, with the observed window's label; steps 2 and 3 label the
    /// windows that end 10 and 20 frames into that prediction. Every step is seen from
    /// `end_effector` (the robot's end effector at the observed window's last frame), by the
    /// classifier and by the predictor, each as its own [`InputFrame`](crate::InputFrame) says.
    ///
    /// # Errors
    /// As [`ClassifierWeights::classify`], and the predictor's [`Backbone::view`](crate::Backbone::view).
    pub fn rollout_with<P: Element>(
        &self,
        predictor: &PredictorWeights<P>,
        window: &Window,
        end_effector: EndEffector<'_>,
        scratch: &mut RolloutScratch,
    ) -> Result<LabelledRollout, EndEffectorError> {
        let mut one_shot: Option<[Frame; ONE_SHOT_FRAMES]> = None;
        let mut step = 0usize;
        let seen = self.backbone.seen(window.frames(), end_effector)?;
        let predictor_view = predictor.backbone.view(window.frames(), end_effector)?;
        Ok(self.labelled_rollout(window, seen, scratch, |frames, intention, forward| {
            let first = step.saturating_mul(FRAMES_OUT);
            step = step.saturating_add(1);
            if predictor.horizon != Horizon::OneShot {
                return predictor.forward_frames(frames, predictor_view, intention, forward);
            }
            let all = one_shot.get_or_insert_with(|| predictor.one_shot(frames, predictor_view, intention, forward));
            core::array::from_fn(|t| all.get(first.saturating_add(t)).copied().unwrap_or([0.0; FEATURES]))
        }))
    }

    /// The classifier network rolled out on its own motion output, labelling each step.
    ///
    /// # Errors
    /// As [`ClassifierWeights::classify`].
    pub fn self_rollout(
        &self,
        window: &Window,
        end_effector: EndEffector<'_>,
        scratch: &mut RolloutScratch,
    ) -> Result<LabelledRollout, EndEffectorError> {
        let seen = self.backbone.seen(window.frames(), end_effector)?;
        Ok(self.labelled_rollout(window, seen, scratch, |frames, _, forward| {
            self.backbone.motion(frames, seen.view.heading, forward, &IDCT_COLS, &IDCT_ROW_SUMS)
        }))
    }

    fn labelled_rollout(
        &self,
        window: &Window,
        seen: Seen<'_>,
        scratch: &mut RolloutScratch,
        mut predict: impl FnMut(&[Frame; FRAMES_IN], Intention, &mut Scratch) -> [Frame; FRAMES_OUT],
    ) -> LabelledRollout {
        let mut steps =
            [Classification { logits: [0.0; INTENTIONS], intention: Intention::Collaborative }; ROLLOUT_STEPS];
        let mut step = steps.iter_mut();
        // `[50][3]`: the path of the current step's window (600 B, only for the gripper's path).
        let mut path = seen.path.copied();
        let frames = rollout(window, scratch, |frames, forward| {
            let class = self.classify_frames(frames, Seen { path: path.as_ref(), ..seen }, forward);
            if let Some(path) = path.as_mut() {
                hold_forward(path, FRAMES_OUT);
            }
            if let Some(slot) = step.next() {
                *slot = class;
            }
            predict(frames, class.intention, forward)
        });
        let intention = Intention::mode_of_3(steps.map(|s| s.intention));
        LabelledRollout { frames, steps, intention }
    }

    fn classify_frames(&self, frames: &[Frame; FRAMES_IN], seen: Seen<'_>, scratch: &mut Scratch) -> Classification {
        self.backbone.forward(frames, seen, &[0.0; FEATURES], scratch);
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

/// Moves `path` on by `frames` frames, the new ones holding its last point.
fn hold_forward(path: &mut [[f32; 3]; FRAMES_IN], frames: usize) {
    let last = path.last().copied().unwrap_or([0.0; 3]);
    path.copy_within(frames.min(FRAMES_IN).., 0);
    for point in path.iter_mut().skip(FRAMES_IN.saturating_sub(frames)) {
        *point = last;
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
        let seen = relative.classify(&window([0.0; 3]), EndEffector::at(Some(c)), &mut scratch).unwrap();
        let moved = world.classify(&window(c), EndEffector::UNKNOWN, &mut scratch).unwrap();
        let unmoved = world.classify(&window([0.0; 3]), EndEffector::UNKNOWN, &mut scratch).unwrap();
        for k in 0..INTENTIONS {
            assert!((seen.logits[k] - moved.logits[k]).abs() < 1e-4, "{:?} vs {:?}", seen.logits, moved.logits);
            assert!((seen.logits[k] - unmoved.logits[k]).abs() > 1e-3, "the test must see the shift");
        }
        let zero = relative.classify(&window([0.0; 3]), EndEffector::at(Some([0.0; 3])), &mut scratch).unwrap();
        assert_eq!(zero, unmoved, "a zero origin changes no bit");
    }

    /// A classifier of the gripper's path classifies a window as the classifier of the end
    /// effector's frame (the same weights) classifies that window with the path written into the
    /// left wrist's slot, bit for bit; at rollout steps 2 and 3 the path moves on, held.
    #[test]
    fn the_gripper_path_is_read_in_the_left_wrists_slot() {
        let (path_reader, relative) = (classifier(InputFrame::GripperPath), classifier(InputFrame::EndEffector));
        let mut scratch = Box::new(RolloutScratch::new());
        let w = window([0.0; 3]);
        let path: [[f32; 3]; FRAMES_IN] =
            core::array::from_fn(|t| [0.5 - 0.01 * t as f32, 0.2, 1.0 + 0.002 * t as f32]);
        let written = |frames: &[Frame; FRAMES_IN], path: &[[f32; 3]; FRAMES_IN]| {
            let mut frames = *frames;
            for (frame, point) in frames.iter_mut().zip(path) {
                frame[crate::GRIPPER_PATH_COLUMNS].copy_from_slice(point);
            }
            Window::new(frames).unwrap()
        };
        let last = Some(path[FRAMES_IN - 1]);
        let got = path_reader.classify(&w, EndEffector::path(&path), &mut scratch.forward).unwrap();
        let want = relative.classify(&written(w.frames(), &path), EndEffector::at(last), &mut scratch.forward).unwrap();
        assert_eq!(got, want);
        assert_ne!(got, relative.classify(&w, EndEffector::at(last), &mut scratch.forward).unwrap(), "the path counts");
        assert_eq!(
            path_reader.classify(&w, EndEffector::at(last), &mut scratch.forward),
            Err(EndEffectorError::NoEndEffectorPath)
        );
        assert_eq!(path_reader.check_end_effector(EndEffector::at(last)), Err(EndEffectorError::NoEndEffectorPath));
        assert_eq!(path_reader.check_end_effector(EndEffector::path(&path)), Ok(()));
        let mut bad = path;
        bad[7][2] = f32::INFINITY;
        assert_eq!(
            path_reader.classify(&w, EndEffector::path(&bad), &mut scratch.forward),
            Err(EndEffectorError::BadEndEffector { axis: 2, value: f32::INFINITY })
        );
        // Rollout steps: the step-2 window ends 10 predicted frames later; its path too, held.
        let rolled = path_reader.self_rollout(&w, EndEffector::path(&path), &mut scratch).unwrap();
        assert_eq!(rolled.steps[0], want);
        let mut held = path;
        hold_forward(&mut held, FRAMES_OUT);
        assert_eq!(held[FRAMES_IN - FRAMES_OUT - 1], path[FRAMES_IN - 1]);
        assert!(held[FRAMES_IN - FRAMES_OUT..].iter().all(|p| *p == path[FRAMES_IN - 1]));
        let mut step2 = [[0.0; FEATURES]; FRAMES_IN];
        step2[..FRAMES_IN - FRAMES_OUT].copy_from_slice(&w.frames()[FRAMES_OUT..]);
        // The path reader's own motion (its left wrist's slot is not a wrist, and is overwritten).
        let (_, own) = path_reader.classify_with_motion(&w, EndEffector::path(&path), &mut scratch.forward).unwrap();
        step2[FRAMES_IN - FRAMES_OUT..].copy_from_slice(&own);
        let second = relative.classify(&written(&step2, &held), EndEffector::at(last), &mut scratch.forward).unwrap();
        assert_eq!(rolled.steps[1], second);
    }

    #[test]
    fn the_end_effector_is_needed_only_by_its_frame() {
        let (relative, world) = (classifier(InputFrame::EndEffector), classifier(InputFrame::World));
        let mut scratch = Box::new(RolloutScratch::new());
        let w = window([0.0; 3]);
        assert_eq!(
            relative.classify(&w, EndEffector::UNKNOWN, &mut scratch.forward),
            Err(EndEffectorError::NoEndEffector)
        );
        let nan = relative.classify(&w, EndEffector::at(Some([0.0, f32::NAN, 0.0])), &mut scratch.forward);
        assert!(matches!(nan, Err(EndEffectorError::BadEndEffector { axis: 1, value }) if value.is_nan()), "{nan:?}");
        assert_eq!(
            relative.classify(&w, EndEffector::at(Some([0.0, 0.0, 25.0])), &mut scratch.forward),
            Err(EndEffectorError::BadEndEffector { axis: 2, value: 25.0 })
        );
        assert_eq!(relative.self_rollout(&w, EndEffector::UNKNOWN, &mut scratch), Err(EndEffectorError::NoEndEffector));
        assert_eq!(relative.check_end_effector(EndEffector::UNKNOWN), Err(EndEffectorError::NoEndEffector));
        assert_eq!(
            relative.check_end_effector(EndEffector::at(Some([0.0, 0.0, 25.0]))),
            Err(EndEffectorError::BadEndEffector { axis: 2, value: 25.0 })
        );
        assert_eq!(relative.check_end_effector(EndEffector::at(Some([0.5, 0.0, 1.0]))), Ok(()));
        assert_eq!(world.check_end_effector(EndEffector::UNKNOWN), Ok(()));
        let ignored = world.classify(&w, EndEffector::at(Some([9.0, 9.0, 9.0])), &mut scratch.forward);
        assert_eq!(ignored, world.classify(&w, EndEffector::UNKNOWN, &mut scratch.forward));
    }

    /// Equal logits are collaborative (label 0, as argmax takes the first): a zeroed classifier's
    /// logits are both 0.
    #[test]
    fn a_tie_is_collaborative() {
        let zeroed = Box::new(ClassifierWeights::<f32>::zeroed());
        let mut scratch = Box::new(Scratch::new());
        let got = zeroed.classify(&window([0.3, -0.2, 1.0]), EndEffector::UNKNOWN, &mut scratch).unwrap();
        assert_eq!(got, Classification { logits: [0.0; INTENTIONS], intention: Intention::Collaborative });
    }

    /// `x · W + b` in f64 for one row, with a ReLU after it or not.
    fn reference_layer<const I: usize, const O: usize>(
        x: &[f64; I],
        layer: &crate::linear::Linear<f32, I, O>,
        relu: bool,
    ) -> [f64; O] {
        core::array::from_fn(|o| {
            let y = f64::from(layer.bias[o])
                + x.iter().zip(&layer.matrix.weight).map(|(x, w)| x * f64::from(w[o])).sum::<f64>();
            if relu { y.max(0.0) } else { y }
        })
    }

    /// The head is `logits(relu(hidden2(relu(hidden1(x)))))`: checked against the same layers
    /// in f64 (to 1e-5), on an input that makes some hidden units negative, so that each ReLU counts.
    #[test]
    fn the_head_is_two_relu_layers_and_the_logits() {
        let mut c = classifier(InputFrame::World);
        c.head.hidden1.bias = core::array::from_fn(|o| (o % 5) as f32 * 0.02 - 0.04);
        c.head.hidden2.bias = core::array::from_fn(|o| (o % 3) as f32 * 0.01 - 0.01);
        c.head.logits.bias = [0.05, -0.05];
        let pooled: [f32; FEATURES] = core::array::from_fn(|k| (k as f32 * 0.37).sin());
        let x = pooled.map(f64::from);
        let want = reference_layer(
            &reference_layer(&reference_layer(&x, &c.head.hidden1, true), &c.head.hidden2, true),
            &c.head.logits,
            false,
        );
        let got = c.head.forward(&pooled);
        for (g, w) in got.iter().zip(&want) {
            assert!((f64::from(*g) - w).abs() < 1e-5, "{got:?} vs {want:?}");
        }
        for (first, second) in [(false, true), (true, false)] {
            let h = reference_layer(&reference_layer(&x, &c.head.hidden1, first), &c.head.hidden2, second);
            let without = reference_layer(&h, &c.head.logits, false);
            let change = without.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(change > 1e-3, "a ReLU left out must change the logits ({change})");
        }
    }

    /// With a one-shot predictor, the pipeline's 25 frames are that predictor's one forward pass
    /// with the observed window's label; with a 10-frame predictor, its first 10 frames are one
    /// forward pass of the observed window.
    #[test]
    fn the_pipeline_runs_a_one_shot_predictor_once() {
        let c = classifier(InputFrame::World);
        let mut p = Box::new(PredictorWeights::<f32>::zeroed(true));
        p.backbone.fc_in.matrix.weight = c.backbone.fc_in.matrix.weight;
        p.backbone.fc_out.matrix.weight =
            core::array::from_fn(|i| core::array::from_fn(|o| ((i + o) % 3) as f32 * 0.1 - 0.1));
        p.backbone.blocks[0].temporal.weight = c.backbone.blocks[0].temporal.weight;
        p.backbone.depth = 1;
        p.embedding = core::array::from_fn(|l| core::array::from_fn(|k| (k % 4) as f32 * 0.01 + l as f32 * 0.02));
        let w = window([0.0; 3]);
        let mut scratch = Box::new(RolloutScratch::new());
        for horizon in [Horizon::OneShot, Horizon::Rollout] {
            p.horizon = horizon;
            let got = c.rollout_with(&p, &w, EndEffector::UNKNOWN, &mut scratch).unwrap();
            let label = got.steps[0].intention;
            let first = p.forward(&w, label, EndEffector::UNKNOWN, &mut scratch.forward).unwrap();
            assert_eq!(got.frames[..FRAMES_OUT], first[..], "{horizon:?}");
            if horizon == Horizon::OneShot {
                assert_eq!(got.frames, p.rollout(&w, label, EndEffector::UNKNOWN, &mut scratch).unwrap());
            }
        }
    }
}

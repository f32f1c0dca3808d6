//! The fixed sizes of IntentMotion. Everything in the crate is sized by these constants at compile time.

/// Input frames the model observes (30 Hz in the datasets: 1.67 s).
pub const FRAMES_IN: usize = 50;
/// Frames one forward pass predicts (0.33 s at 30 Hz).
pub const FRAMES_OUT: usize = 10;
/// Forward passes of the autoregressive rollout.
pub const ROLLOUT_STEPS: usize = 3;
/// Frames a rollout reports (of the `ROLLOUT_STEPS * FRAMES_OUT` it computes).
pub const ROLLOUT_FRAMES: usize = 25;
/// Frames a one-shot predictor predicts in one forward pass (IDCT rows `0..25`): as many as a rollout reports.
pub const ONE_SHOT_FRAMES: usize = ROLLOUT_FRAMES;
/// Upper-body keypoints: nose, L/R shoulder, L/R elbow, L/R wrist, L/R hip.
pub const JOINTS: usize = 9;
/// Values per frame: `3 * joint + axis`, metres.
pub const FEATURES: usize = JOINTS * 3;
/// Residual temporal blocks a backbone holds: the paper's depth, and the most a weight file may
/// have. A model may use fewer (its `depth`, e.g. a shallow classifier); see [`crate::Backbone`].
pub const BLOCKS: usize = 48;
/// Intention classes: 0 collaborative, 1 non-collaborative.
pub const INTENTIONS: usize = 2;
/// Width of the classifier head's first hidden layer.
pub const HEAD_HIDDEN1: usize = 128;
/// Width of the classifier head's second hidden layer.
pub const HEAD_HIDDEN2: usize = 64;
/// Joint index of the left wrist in the 9-joint order.
pub const LEFT_WRIST: usize = 5;
/// Joint index of the right wrist in the 9-joint order.
pub const RIGHT_WRIST: usize = 6;
/// Joint names in the order of the feature vector.
pub const JOINT_NAMES: [&str; JOINTS] = [
    "nose",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
];

/// One frame of the skeleton: `[3 * joint + axis]`, metres.
pub type Frame = [f32; FEATURES];

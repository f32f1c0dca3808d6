//! Inputs and expected outputs that `build.rs` computed on the host, as `f32` bit patterns.

use intentmotion::{FEATURES, FRAMES_IN, FRAMES_OUT, INTENTIONS, ROLLOUT_FRAMES, ROLLOUT_STEPS};

/// One frame, `[27]` `f32::to_bits`.
pub type Bits = [u32; FEATURES];

/// A synthetic window and everything the host computed from it.
pub struct Case {
    /// What the person does.
    pub name: &'static str,
    /// `[50][27]` input.
    pub window: &'static [Bits; FRAMES_IN],
    /// `[3]`: the robot's end effector at the window's last frame.
    pub end_effector: [u32; 3],
    /// `[intention][10][27]`: predictor forward.
    pub forward: [&'static [Bits; FRAMES_OUT]; INTENTIONS],
    /// `[intention][25][27]`: predictor rollout.
    pub rollout: [&'static [Bits; ROLLOUT_FRAMES]; INTENTIONS],
    /// Classifier logits.
    pub logits: [u32; INTENTIONS],
    /// Classifier label.
    pub class: usize,
    /// `[25][27]`: classifier + predictor pipeline.
    pub pipeline: &'static [Bits; ROLLOUT_FRAMES],
    /// `[3][2]`: the classifier's logits at each pipeline step.
    pub pipeline_logits: [[u32; INTENTIONS]; ROLLOUT_STEPS],
    /// Mode of the 3 step labels.
    pub pipeline_intention: usize,
}

/// The reply a protocol line must get.
pub enum Expect {
    /// Exactly this reply line.
    Reply(&'static str),
    /// An error reply with this code.
    Error(&'static str),
    /// A prediction with these bits and this intention label.
    Prediction {
        /// `[10 or 25][27]`.
        frames: &'static [Bits],
        /// Intention label.
        intention: usize,
    },
    /// A classification with these logits and label.
    Classification {
        /// Logits' bits.
        logits: [u32; INTENTIONS],
        /// Label.
        intention: usize,
    },
}

include!(concat!(env!("OUT_DIR"), "/expected.rs"));

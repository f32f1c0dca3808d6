//! IntentMotion for microcontrollers: predicts where a person's body and right hand will be over
//! the next 0.33–0.83 s, and whether they intend to hand an object over — `no_std`, no heap, no
//! `unsafe`, no panics.
//!
//! # Architecture tour
//! The model is siMLPe with an intention embedding (Gómez-Izquierdo et al., IROS 2025). Data flows
//! one way through one file per model part:
//!
//! | file | part | shapes |
//! |---|---|---|
//! | [`dims`] | the fixed sizes | 50 frames in, 10 (or 25) out, 27 features, up to 48 blocks |
//! | [`window`] | validated input ([`Window`]) and [`Intention`] | `[50][27]` metres |
//! | `dct` | DCT-II over time (folded: even and odd halves) and the 10 used IDCT rows | `[25][25]` × 2, `[50][10]` |
//! | `linear` | the single matrix-product kernel, [`Matrix`], [`Linear`] | `[R][IN]·[IN][OUT]` |
//! | `norm` | LayerNorm over features + residual add, correctly rounded square root | `[27][50]` |
//! | [`element`] | weight storage: `f32`, or `i8` + per-channel scale + per-input shift | |
//! | `qmatmul` | the int8 tables' temporal-layer kernel: int16 activations, exact i32 sums | `[27][50]·[50][50]` |
//! | [`weights`] | [`PredictorWeights`], [`ClassifierWeights`] | 496 KiB (f32) |
//! | [`heading`] | the person's pelvis and [`Heading`]: a window turned about the vertical axis | `[3]`, `(cos, sin)` |
//! | [`backbone`] | DCT → fc_in → `depth` blocks (48 in the paper) → IDCT rows → fc_out, [`Scratch`] | `[27][50]` → `[10][27]` |
//! | [`predictor`] | 10-frame forward, 25-frame rollout | `[10][27]`, `[25][27]` |
//! | [`classifier`] | mean-pooled head, mode of 3 over a rollout | `[2]` logits |
//! | [`verdict`] | hysteresis on the streamed verdict ([`verdict::VerdictFilter`]) | |
//! | [`format`] | the weight file, its only parser | |
//!
//! Either model reads its window in the tracker's frame, relative to the robot's end effector, or
//! either of those turned about the vertical axis to the person's heading ([`InputFrame`], the
//! weight file's model kind; [`View`]); the backbone takes the origin out of the DCT's DC row and
//! turns the window before its DCT, so both run on the same window and the predictor's output is
//! turned back into its frame. A
//! classifier can also read the end effector's own path over the window, in the left wrist's
//! slot ([`InputFrame::GripperPath`]); the [`FrameStream`] keeps the end effector of every frame
//! for it, and a command passes what is known of it as an [`EndEffector`].
//!
//! The kernel modules (`dct`, `linear`, `norm`, `qmatmul`, `quantize`, `crc`, `codegen`) are public
//! for the workspace's own firmware checks, benchmarks, trainer and build script, and hidden from
//! these docs: they are not part of the API and may change in any release.
//!
//! Weights are plain structs: on a microcontroller the root crate `intentmotion` generates them as
//! `static` tables in flash from a weight file; on a host they are read from a file into a `Box`.
//! All working memory is caller-owned ([`Scratch`], [`RolloutScratch`]), so a forward pass uses
//! no heap and a small, fixed stack.
//!
//! Every product accumulates in the same order on every target, so a Cortex-M4F and an x86 host
//! produce bit-identical predictions (checked in CI under QEMU).
//!
//! # Example
//! ```
//! use intentmotion_core::{EndEffector, Intention, PredictorWeights, Scratch, Window, FEATURES, FRAMES_IN};
//!
//! // A zero-initialised predictor predicts "the person stays where they were last seen",
//! // which is also where siMLPe's training starts from.
//! let weights: Box<PredictorWeights<f32>> = Box::new(PredictorWeights::zeroed(true));
//! let mut frames = [[0.0f32; FEATURES]; FRAMES_IN];
//! for (t, frame) in frames.iter_mut().enumerate() {
//!     frame[0] = 0.01 * t as f32; // the nose drifts along x
//! }
//! let window = Window::new(frames)?;
//! let mut scratch = Scratch::new();
//! // A model of the world frame needs no end effector (`EndEffector::UNKNOWN`); one of
//! // `InputFrame::EndEffector` needs the robot's at the window's last frame (`EndEffector::at`).
//! let next = weights.forward(&window, Intention::Collaborative, EndEffector::UNKNOWN, &mut scratch)?;
//! assert_eq!(next[9], frames[FRAMES_IN - 1]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]
#![deny(
    clippy::panic,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects
)]
#![cfg_attr(
    test,
    allow(clippy::indexing_slicing, clippy::unwrap_used, clippy::arithmetic_side_effects, clippy::needless_range_loop)
)]

#[cfg(feature = "std")]
extern crate std;

pub mod backbone;
pub mod classifier;
#[cfg(feature = "codegen")]
#[doc(hidden)]
pub mod codegen;
#[doc(hidden)]
pub mod crc;
#[doc(hidden)]
pub mod dct;
pub mod dims;
pub mod element;
mod error;
pub mod format;
pub mod heading;
#[doc(hidden)]
pub mod linear;
#[doc(hidden)]
pub mod norm;
pub mod predictor;
pub mod protocol;
#[doc(hidden)]
pub mod qmatmul;
#[doc(hidden)]
pub mod quantize;
pub mod stream;
#[cfg(test)]
mod test_support;
pub mod verdict;
pub mod weights;
pub mod window;

pub use backbone::{Scratch, View};
pub use classifier::{Classification, LabelledRollout};
pub use dims::*;
pub use element::Element;
pub use element::Storage;
pub use error::{EndEffectorError, WindowError};
pub use format::{FormatError, ModelKind};
pub use heading::Heading;
pub use linear::{Linear, Matrix};
pub use predictor::RolloutScratch;
pub use protocol::{ProtocolError, Session};
pub use stream::{FrameStream, StreamConfig, StreamError};
pub use weights::{
    Backbone, Block, ClassifierWeights, GRIPPER_PATH_COLUMNS, GRIPPER_PATH_JOINT, Head, Horizon, InputFrame,
    PredictorWeights,
};
pub use window::{EndEffector, Intention, PLAUSIBLE_LIMIT_M, Window};

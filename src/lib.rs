//! IntentMotion with its weights: the `intentmotion_core` forward pass plus `static` weight
//! tables that the crate's `build.rs` generates from a weight file.
//!
//! Select the weight files at build time with `INTENTMOTION_PREDICTOR_WEIGHTS` and
//! `INTENTMOTION_CLASSIFIER_WEIGHTS` (defaults: the committed `weights/*.imw`), and the storage
//! with `INTENTMOTION_WEIGHT_STORAGE=f32|int8` (default f32; [`Storage`] says which was built).
//!
//! ```
//! use intentmotion::{EndEffector, Intention, PREDICTOR, Scratch, Window, FEATURES, FRAMES_IN};
//!
//! let window = Window::new([[0.5; FEATURES]; FRAMES_IN])?;
//! let mut scratch = Scratch::new();
//! // The robot's end effector at the window's last frame (a model of the world frame ignores it).
//! let end_effector = EndEffector::at(Some([0.4, -0.2, 1.0]));
//! let next = PREDICTOR.forward(&window, Intention::Collaborative, end_effector, &mut scratch)?;
//! assert!(next.iter().flatten().all(|x| x.is_finite()));
//! # Ok::<(), Box<dyn core::error::Error>>(())
//! ```
#![no_std]
#![forbid(unsafe_code)]

pub use intentmotion_core::*;

/// The generated tables.
mod tables {
    include!(concat!(env!("OUT_DIR"), "/weights.rs"));
}

pub use tables::{
    CLASSIFIER, CLASSIFIER_CRC32, CLASSIFIER_SOURCE, PREDICTOR, PREDICTOR_CRC32, PREDICTOR_SOURCE, Storage,
};

/// The README's Rust example, compiled and run as a doc test (`cargo test --doc`) so that the
/// front page's firmware snippet keeps compiling against the API.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeExample;

//! Host side of IntentMotion-rs: PyTorch checkpoint import, data readers, training,
//! evaluation and weight files. The `intentmotion` binary is a thin CLI over these modules.
//!
//! ```text
//! data/ (CSV | IRI | synthetic → windows)
//!   → model (candle, = core's forward) + loss → train (Adam, cosine, warm-up, shards, plans) → core weights
//!   → eval (core rollouts, baselines) → metrics → report (JSON, markdown) + plot (PNG)
//!   → dropout (the same rollouts through core's FrameStream with lost joints and frames)
//! ablation: the paper's rows, each trained and evaluated
//! ```

pub mod ablation;
pub mod augment;
pub mod data;
pub mod dropout;
pub mod eval;
pub mod import;
pub mod init;
pub mod loss;
pub mod metrics;
pub mod model;
pub mod model_file;
pub mod plot;
pub mod pth;
pub mod report;
pub mod timing;
pub mod train;

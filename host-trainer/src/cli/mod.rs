//! The subcommands of `intentmotion`, one module each, and what they share: the argument groups
//! ([`args`]), the trials of `--data` ([`data`]) and what they write ([`output`]).

pub mod ablation;
pub mod args;
pub mod bench_train;
pub mod classify;
pub mod data;
pub mod demo;
pub mod dropout;
pub mod eval;
pub mod export;
pub mod import_pth;
pub mod init;
pub mod output;
pub mod predict;
pub mod rerun;
pub mod stream;
pub mod train;

/// What a subcommand returns: an error is printed as `error: …` and exits non-zero.
pub type CliResult = Result<(), Box<dyn std::error::Error>>;

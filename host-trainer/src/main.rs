//! `intentmotion`: the command-line interface of IntentMotion-rs. Subcommands are thin; the
//! work is done by the `intentmotion_trainer` library and `intentmotion_core`. This file parses
//! the command line and dispatches to the subcommand's module in `cli/`.

mod cli;

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use cli::{
    CliResult, ablation, bench_train, classify, demo, dropout, eval, export, import_pth, init, predict, rerun, stream,
    train,
};

/// See the `mimalloc` entry in Cargo.toml.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(
    name = "intentmotion",
    version,
    about = "Intention-aware human motion prediction: import, train, evaluate, predict"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Convert an authors' PyTorch checkpoint (.pth) into a weight file.
    ImportPth(import_pth::Args),
    /// Write a freshly initialised (siMLPe init, seeded) model.
    Init(init::Args),
    /// Predict the next frames of a window: CSV, one row of 27 values per frame.
    Predict(predict::Args),
    /// Train a predictor (default; 10 or 25 frames per forward pass, --horizon) or the intention
    /// classifier and write its weight file.
    Train(train::Args),
    /// Evaluate a predictor (and classifier) with 25-frame rollouts (one forward pass for a one-shot
    /// predictor), and the baselines.
    Eval(eval::Args),
    /// Check a weight file and write it out again (f32 storage).
    Export(export::Args),
    /// The README's main command: on synthetic data, train briefly, evaluate, export, predict.
    Demo(demo::Args),
    /// The paper's ablation rows, each trained on all folds but --test-fold and evaluated on it.
    Ablation(ablation::Args),
    /// Error growth under tracker losses: the predictor's 25-frame rollouts through `core`'s
    /// FrameStream (the firmware's drop-out policy) with random joint drop-outs and whole-frame gaps.
    Dropout(dropout::Args),
    /// Measure training speed: iterations/s at batch 256 and the projected 5000-iteration time.
    BenchTrain(bench_train::Args),
    /// Classify the intention in a window: `logits,l0,l1` and `class,k`.
    Classify(classify::Args),
    /// Stream a trial to a device speaking the line protocol (e.g. the board firmware under QEMU):
    /// frames at --rate, a pipeline prediction every --every frames; replies, latencies, losses.
    Stream(stream::Args),
}

fn main() -> ExitCode {
    if let Some(code) = rerun::rerun_with_serial_kernels() {
        return code;
    }
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> CliResult {
    match cli.command {
        Command::ImportPth(args) => import_pth::run(&args),
        Command::Init(args) => init::run(&args),
        Command::Predict(args) => predict::run(&args),
        Command::Train(args) => train::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::Export(args) => export::run(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Ablation(args) => ablation::run(&args),
        Command::Dropout(args) => dropout::run(&args),
        Command::BenchTrain(args) => bench_train::run(&args),
        Command::Classify(args) => classify::run(&args),
        Command::Stream(args) => stream::run(&args),
    }
}

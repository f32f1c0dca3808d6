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
    if let Err(missing) = cpu_has_the_build_features() {
        eprintln!(
            "error: this intentmotion was built for x86-64 CPUs with {missing} (.cargo/config.toml: \
             target-cpu=x86-64-v3), which this CPU lacks; rebuild it with RUSTFLAGS=\"-C target-cpu=native\""
        );
        return ExitCode::FAILURE;
    }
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

/// The x86-64 features the binary was compiled for that the CPU it runs on does not have: a
/// message instead of `SIGILL` on an older CPU. (The check runs before any model code, but the
/// compiler may use the features anywhere, so it is a courtesy, not a guarantee.)
fn cpu_has_the_build_features() -> Result<(), &'static str> {
    #[cfg(target_arch = "x86_64")]
    {
        macro_rules! need {
            ($($feature:tt),*) => {$(
                if cfg!(target_feature = $feature) && !std::arch::is_x86_feature_detected!($feature) {
                    return Err($feature);
                }
            )*};
        }
        need!("avx", "avx2", "fma", "bmi1", "bmi2", "f16c", "lzcnt", "movbe", "avx512f");
    }
    Ok(())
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

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use clap::CommandFactory;

    use super::Cli;

    /// What a flag is, as a user sees it: a switch or the name of its value.
    fn kind(arg: &clap::Arg) -> String {
        if arg.get_action().takes_values() {
            let names = arg.get_value_names().map(|n| n.join(" ")).unwrap_or_else(|| arg.get_id().to_string());
            format!("takes {names}")
        } else {
            "a switch".to_string()
        }
    }

    fn default(arg: &clap::Arg) -> Vec<String> {
        arg.get_default_values().iter().map(|d| d.to_string_lossy().into_owned()).collect()
    }

    /// Flags whose default differs by subcommand, and why (a new one is a decision, not an accident).
    const OWN_DEFAULTS: [(&str, &str); 4] = [
        ("demo", "iters"),        // a demo trains briefly
        ("demo", "batch"),        // likewise
        ("bench-train", "iters"), // iterations timed, not trained to convergence
        ("out-dir", "*"),         // each command's folder is named after it
    ];

    /// Every long flag means the same in every subcommand that has it: the same kind (switch or
    /// value) and value name, and the same default but for [`OWN_DEFAULTS`].
    #[test]
    fn every_flag_has_one_meaning() {
        let mut cli = Cli::command();
        cli.build();
        let mut seen: BTreeMap<String, (String, String, Vec<String>)> = BTreeMap::new();
        let mut clashes = Vec::new();
        for sub in cli.get_subcommands() {
            let name = sub.get_name();
            for arg in sub.get_arguments() {
                let Some(long) = arg.get_long() else { continue };
                let own = OWN_DEFAULTS.iter().any(|&(a, b)| (a == name && b == long) || (a == long && b == "*"));
                let here = (name.to_string(), kind(arg), if own { Vec::new() } else { default(arg) });
                match seen.get(long) {
                    Some((first, k, d)) if *k != here.1 || (!own && !d.is_empty() && *d != here.2) => {
                        clashes.push(format!("--{long}: {first} {k} {d:?}, {name} {} {:?}", here.1, here.2));
                    }
                    Some(_) => {}
                    None => {
                        seen.insert(long.to_string(), here);
                    }
                }
            }
        }
        assert!(clashes.is_empty(), "flags with two meanings:\n{}", clashes.join("\n"));
        // A weight file is --predictor or --classifier; the model to make is --model.
        for gone in ["weights", "rollout", "kind", "out"] {
            assert!(!seen.contains_key(gone), "--{gone}");
        }
        assert_eq!(seen["frames"].2, ["25"], "predict and stream predict 25 frames unless told");
    }
}

//! `intentmotion bench-train`: training speed, iterations/s and the projected 5000-iteration time.

use intentmotion_core::{BLOCKS, Horizon};
use intentmotion_trainer::data::{SyntheticConfig, WindowSpec, generate, windows};
use intentmotion_trainer::train::{BatchOrder, Net, TrainConfig, classifier_model, predictor_model, train};

use super::CliResult;
use super::args::ModelArg;

/// The arguments of `bench-train`.
#[derive(clap::Args)]
pub struct Args {
    /// Iterations to time (after 2 warm-up iterations).
    #[arg(long, default_value_t = 20)]
    iters: usize,
    /// Windows per batch.
    #[arg(long, default_value_t = 256)]
    batch: usize,
    /// The model to time: `predictor` or `classifier`.
    #[arg(long, value_enum, default_value_t = ModelArg::Predictor)]
    model: ModelArg,
    /// Threads (shards of each batch).
    #[arg(long, default_value_t = 2)]
    threads: usize,
}

/// Times the iterations on the default synthetic data and prints the rate.
pub fn run(args: &Args) -> CliResult {
    let &Args { iters, batch, model, threads } = args;
    let classifier = model == ModelArg::Classifier;
    let data = generate(SyntheticConfig::default());
    let windows = windows(&data.trials, WindowSpec::TRAIN);
    let net = if classifier {
        Net::Classifier(classifier_model(888, BLOCKS, None)?)
    } else {
        Net::Predictor(predictor_model(888, true, Horizon::Rollout, BLOCKS, None)?)
    };
    let warm = TrainConfig { iters: 2, batch, threads, ..TrainConfig::default() };
    train(&net, &windows, &warm, BatchOrder::Seeded, true)?;
    let cfg = TrainConfig { iters, ..warm };
    let history = train(&net, &windows, &cfg, BatchOrder::Seeded, false)?;
    let rate = iters as f64 / history.seconds;
    println!("iterations/s (batch {batch}): {rate:.2}");
    println!("projected 5000 iterations: {:.1} min", 5000.0 / rate / 60.0);
    Ok(())
}

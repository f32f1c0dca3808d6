//! `intentmotion demo`, the README's main command: on synthetic data, train briefly, evaluate,
//! export, predict.

use std::path::{Path, PathBuf};

use intentmotion_core::{EndEffector, FRAMES_IN, FRAMES_OUT, Intention, Scratch, Window};
use intentmotion_trainer::data::{SyntheticConfig, Trial, generate};
use intentmotion_trainer::eval::{EvalConfig, Models, evaluate};
use intentmotion_trainer::loss::LossConfig;
use intentmotion_trainer::model_file::load_predictor;
use intentmotion_trainer::plot;
use intentmotion_trainer::report::{self, ReportContext};
use intentmotion_trainer::train::{BatchOrder, TrainConfig, train_classifier, train_predictor};

use super::CliResult;
use super::output::{model_info, note, predictor_kind, write_file};

/// The arguments of `demo`.
#[derive(clap::Args)]
pub struct Args {
    /// Output folder (weights, report, plots).
    #[arg(long, default_value = "intentmotion-demo")]
    out_dir: PathBuf,
    /// Training iterations of each model.
    #[arg(long, default_value_t = 600)]
    iters: usize,
    /// Batch size.
    #[arg(long, default_value_t = 128)]
    batch: usize,
    /// Synthetic trials (10 folds; fold 9 is the test fold).
    #[arg(long, default_value_t = 200)]
    trials: usize,
    /// Threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// No progress bars.
    #[arg(long)]
    quiet: bool,
}

/// Trains both models on folds 0–8, evaluates them on fold 9, writes everything into `--out-dir`
/// and predicts from the exported predictor file.
pub fn run(args: &Args) -> CliResult {
    const TEST_FOLD: usize = 9;
    let started = std::time::Instant::now();
    std::fs::create_dir_all(&args.out_dir).map_err(|e| format!("cannot create {}: {e}", args.out_dir.display()))?;
    let data = generate(SyntheticConfig { trials: args.trials, ..SyntheticConfig::default() });
    let (train, test) = data.split(TEST_FOLD)?;
    eprintln!(
        "synthetic data: {} training trials, {} test trials (fold {TEST_FOLD})",
        train.trials.len(),
        test.trials.len()
    );
    let cfg = TrainConfig { iters: args.iters, batch: args.batch, threads: args.threads, ..TrainConfig::default() };
    eprintln!("training the IntentMotion predictor ({} iterations, batch {})", args.iters, args.batch);
    let predictor = train_predictor(&train.trials, 1, true, None, &cfg, BatchOrder::Seeded, args.quiet)?;
    eprintln!("training the intention classifier");
    let classifier_cfg = TrainConfig { losses: LossConfig::SIMLPE, ..cfg };
    let classifier = train_classifier(&train.trials, 1, None, &classifier_cfg, BatchOrder::Seeded, args.quiet)?;
    let (p_path, c_path) = (args.out_dir.join("predictor.imw"), args.out_dir.join("classifier.imw"));
    let trials = train.trials.len();
    let data = format!("data {trials} synthetic trials, folds 0-8");
    let p_note = note(&format!("demo predictor: {}; {data}", cfg.summary(false)));
    let c_note = note(&format!("demo classifier: {}; {data}", classifier_cfg.summary(true)));
    write_file(&p_path, &predictor.weights.to_weight_file_with_note(&p_note))?;
    write_file(&c_path, &classifier.weights.to_weight_file_with_note(&c_note))?;
    plot::losses(
        &args.out_dir.join("loss.png"),
        &[("predictor".to_string(), &predictor.history), ("classifier".to_string(), &classifier.history)],
    )?;
    let models = Models { predictor: Some(&predictor.weights), classifier: Some(&classifier.weights) };
    let (p, parameters) = (&predictor.weights, classifier.weights.parameters());
    let ctx = ReportContext {
        models: serde_json::json!({
            "predictor": model_info(&p_path, &p_note, predictor_kind(p), (p.parameters(), p.backbone.depth), "f32", p.horizon.frames()),
            "classifier": model_info(&c_path, &c_note, "classifier", (parameters, classifier.weights.backbone.depth), "f32", FRAMES_OUT),
        }),
        data: format!("synthetic: {} trials, test fold {TEST_FOLD}", args.trials),
        test_fold: Some(TEST_FOLD),
        hand: intentmotion_core::RIGHT_WRIST,
    };
    let table = write_evaluation(&args.out_dir, &test.trials, models, &ctx)?;
    // Predict from the exported file, as a user of the weights would.
    let exported = load_predictor(&p_path)?;
    let first = test.trials.first().ok_or("no test trial")?;
    let window =
        Window::from_flat(first.frames.get(..FRAMES_IN).ok_or("test trial shorter than 50 frames")?.as_flattened())?;
    let ee = EndEffector::at(first.end_effector.get(FRAMES_IN - 1).copied());
    let next = exported.forward(&window, Intention::Collaborative, ee, &mut Box::new(Scratch::new()))?;
    let hand = intentmotion_core::RIGHT_WRIST;
    println!("{table}");
    println!(
        "predict ({}, frames 0..50): right hand at frame 59 ≈ ({:.3}, {:.3}, {:.3}) m",
        first.name,
        next[9][3 * hand],
        next[9][3 * hand + 1],
        next[9][3 * hand + 2]
    );
    println!(
        "training: predictor loss {:.4} → {:.4}, classifier loss {:.4} → {:.4}; wrote {} in {:.0} s",
        predictor.history.head_mean(20),
        predictor.history.tail_mean(20),
        classifier.history.head_mean(20),
        classifier.history.tail_mean(20),
        args.out_dir.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Evaluates `test` and writes `report.json`, `report.md` and the plots into `dir`; returns the
/// markdown table.
fn write_evaluation(
    dir: &Path,
    test: &[Trial],
    models: Models<'_>,
    ctx: &ReportContext,
) -> Result<String, Box<dyn std::error::Error>> {
    let folds = evaluate(test, models, &EvalConfig { hand: ctx.hand, ..EvalConfig::default() })?;
    let table = report::markdown(&folds, models.predictor.map(|p| p.horizon));
    write_file(&dir.join("report.json"), serde_json::to_string_pretty(&report::report_json(ctx, &folds))?.as_bytes())?;
    write_file(&dir.join("report.md"), table.as_bytes())?;
    plot::horizon(&dir.join("error_vs_horizon.png"), &report::horizon_curves(&folds))?;
    plot::trajectories(&dir.join("right_hand_trajectories.png"), &folds)?;
    Ok(table)
}

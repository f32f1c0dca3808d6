//! `intentmotion`: the command-line interface of IntentMotion-rs. Subcommands are thin; the
//! work is done by the `intentmotion_trainer` library and `intentmotion_core`.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, ValueEnum};
use intentmotion_core::{
    ClassifierWeights, FRAMES_IN, Frame, Intention, ModelKind, PredictorWeights, RolloutScratch, Scratch, Window,
};
use intentmotion_trainer::data::{
    Dataset, SyntheticConfig, Trial, csv::default_folds_file, generate, read_csv_dir, read_iri_dir,
};
use intentmotion_trainer::dropout::{self, Dropout, evaluate_dropout};
use intentmotion_trainer::eval::{EvalConfig, Models, evaluate};
use intentmotion_trainer::import::{ImportedModel, import};
use intentmotion_trainer::loss::LossConfig;
use intentmotion_trainer::model_file::{load_classifier, load_predictor, load_window};
use intentmotion_trainer::report::ReportContext;
use intentmotion_trainer::train::History;
use intentmotion_trainer::train::{
    BatchOrder, BatchPlan, ClassWeighting, EndEffectorFrame, TrainConfig, train_classifier, train_predictor,
};
use intentmotion_trainer::{ablation, init, plot, pth, report};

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
    ImportPth {
        /// The checkpoint.
        checkpoint: PathBuf,
        /// The weight file to write.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Write a freshly initialised (siMLPe init, seeded) model.
    Init {
        /// Which model.
        #[arg(long, value_enum)]
        kind: InitKind,
        /// RNG seed.
        #[arg(long, default_value_t = 888)]
        seed: u64,
        /// The weight file to write.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Predict the next frames of a window: CSV, one row of 27 values per frame.
    Predict {
        /// Predictor weight file.
        #[arg(long)]
        weights: PathBuf,
        /// Window CSV: 50 rows × 27 values, oldest first.
        #[arg(long)]
        window: PathBuf,
        /// 0 collaborative, 1 non-collaborative.
        #[arg(long, value_parser = parse_intention)]
        intention: Intention,
        /// 10 (one forward) or 25 (autoregressive rollout).
        #[arg(long, default_value_t = 10, value_parser = parse_frames)]
        frames: usize,
    },
    /// Train a predictor (default) or the intention classifier and write its weight file.
    Train {
        #[command(flatten)]
        data: DataArgs,
        #[command(flatten)]
        recipe: RecipeArgs,
        /// The weight file to write.
        #[arg(short, long)]
        output: PathBuf,
        /// Also write the loss history (JSON) here.
        #[arg(long)]
        history: Option<PathBuf>,
        /// Train on the batches and reversals in this file instead of the seeded ones (layout:
        /// `BatchPlan` in the library docs; made by `host-trainer/tools/pytorch_lockstep.py order`).
        #[arg(long)]
        batch_order: Option<PathBuf>,
    },
    /// Evaluate a predictor (and classifier) with 25-frame rollouts, and the baselines.
    Eval {
        #[command(flatten)]
        data: DataArgs,
        #[command(flatten)]
        eval: EvalArgs,
    },
    /// Check a weight file and write it out again (f32 storage).
    Export {
        /// The weight file to read (predictor or classifier).
        #[arg(long)]
        weights: PathBuf,
        /// The weight file to write.
        #[arg(short, long)]
        output: PathBuf,
        /// Write int8 weights (per-output-channel scales), as `INTENTMOTION_WEIGHT_STORAGE=int8` builds them.
        #[arg(long)]
        int8: bool,
    },
    /// The README's main command: on synthetic data, train briefly, evaluate, export, predict.
    Demo {
        /// Output folder (weights, report, plots).
        #[arg(long, default_value = "intentmotion-demo")]
        out: PathBuf,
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
    },
    /// The paper's ablation rows, each trained on all folds but --test-fold and evaluated on it.
    Ablation {
        #[command(flatten)]
        data: DataArgs,
        #[command(flatten)]
        recipe: RecipeArgs,
        /// A pretrained siMLPe weight file: the "siMLPe" row as is, "+ fine-tune" from it.
        #[arg(long)]
        pretrained: Option<PathBuf>,
        /// Output folder: ablation.json, ablation.md, per-row weight files, loss plot.
        #[arg(long, default_value = "ablation")]
        out: PathBuf,
    },
    /// Error growth under tracker losses: the predictor's 25-frame rollouts through `core`'s
    /// FrameStream (the firmware's drop-out policy) with random joint drop-outs and whole-frame gaps.
    Dropout {
        #[command(flatten)]
        data: DataArgs,
        /// Predictor weight file.
        #[arg(long)]
        weights: PathBuf,
        /// Joint drop-out probabilities to evaluate (each joint in each frame, independently).
        #[arg(long, value_delimiter = ',', default_values_t = [0.0, 0.05, 0.1, 0.2])]
        joint_rates: Vec<f64>,
        /// Whole-frame gap lengths to evaluate (frames never sent), without joint drop-out.
        #[arg(long, value_delimiter = ',', default_values_t = [2, 5, 10])]
        gaps: Vec<usize>,
        /// Mean frames between the starts of two gaps.
        #[arg(long, default_value_t = 60.0)]
        gap_every: f64,
        /// Seed of the random losses.
        #[arg(long, default_value_t = 7)]
        seed: u64,
        /// Hand joint of the right-hand metric.
        #[arg(long, default_value_t = intentmotion_core::RIGHT_WRIST, value_parser = parse_joint)]
        hand: usize,
        /// Write the reports as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Measure training speed: iterations/s at batch 256 and the projected 5000-iteration time.
    BenchTrain {
        /// Iterations to time (after 2 warm-up iterations).
        #[arg(long, default_value_t = 20)]
        iters: usize,
        /// Windows per batch.
        #[arg(long, default_value_t = 256)]
        batch: usize,
        /// Time the classifier instead of the predictor.
        #[arg(long)]
        classifier: bool,
        /// Threads (shards of each batch).
        #[arg(long, default_value_t = 2)]
        threads: usize,
    },
    /// Classify the intention in a window: `logits,l0,l1` and `class,k`.
    Classify {
        /// Classifier weight file.
        #[arg(long)]
        weights: PathBuf,
        /// Window CSV: 50 rows × 27 values, oldest first.
        #[arg(long)]
        window: PathBuf,
        /// Also roll out 3 steps with this predictor, labelling each step; prints the step labels and their mode.
        #[arg(long)]
        rollout: Option<PathBuf>,
    },
}

/// Where the trials come from and which fold is held out.
#[derive(Args, Clone, Debug)]
struct DataArgs {
    /// A folder of trial CSVs (generic layout), or the authors' root with `--format iri`.
    #[arg(long, required_unless_present = "synthetic", conflicts_with = "synthetic")]
    data: Option<PathBuf>,
    /// Use the built-in synthetic handover trials instead of `--data`.
    #[arg(long)]
    synthetic: bool,
    /// Synthetic trials to generate (10 folds).
    #[arg(long, default_value_t = 200)]
    synthetic_trials: usize,
    /// Layout of `--data`.
    #[arg(long, value_enum, default_value_t = Format::Csv)]
    format: Format,
    /// `file,fold` CSV (generic layout; default: DIR/folds.csv or DIR/../folds.csv if present).
    #[arg(long)]
    folds: Option<PathBuf>,
    /// Hold this fold out (train: on the others; eval: on it).
    #[arg(long)]
    test_fold: Option<usize>,
}

/// What to evaluate and where the report goes.
#[derive(Args, Clone, Debug)]
struct EvalArgs {
    /// Predictor weight file (without it, only the baselines and the classifier are evaluated).
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Classifier weight file: intention accuracy / macro-F1, and the rollout with its labels.
    #[arg(long)]
    classifier: Option<PathBuf>,
    /// Write the JSON report here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write the markdown table here (it is printed too).
    #[arg(long)]
    markdown: Option<PathBuf>,
    /// Write PNG plots (error vs horizon, hand trajectories) into this folder.
    #[arg(long)]
    plots: Option<PathBuf>,
    /// Hand joint of the right-hand metrics.
    #[arg(long, default_value_t = intentmotion_core::RIGHT_WRIST, value_parser = parse_joint)]
    hand: usize,
    /// Frames between evaluation windows.
    #[arg(long, default_value_t = 1)]
    stride: usize,
    /// Threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Evaluate the int8 models: the weights quantized exactly as `INTENTMOTION_WEIGHT_STORAGE=int8`
    /// quantizes them for the firmware.
    #[arg(long)]
    int8: bool,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Format {
    /// Generic CSV layout (`t`, 27 joints, `ree_x..z`, `intention`).
    Csv,
    /// The authors' `S<k>/<scenario>/*.txt` layout; subjects are the folds.
    Iri,
}

/// The training recipe; the defaults are the paper's.
#[derive(Args, Clone, Debug)]
struct RecipeArgs {
    /// Train the intention classifier (L_re + L_v + cross-entropy).
    #[arg(long)]
    classifier: bool,
    /// Predictor recipe: `full` (embedding + all losses) or `simlpe` (no embedding, L_re + L_v).
    #[arg(long, value_enum, default_value_t = Recipe::Full)]
    recipe: Recipe,
    /// Override the recipe's loss terms: comma-separated from re, v, rer, vr, c.
    #[arg(long, value_delimiter = ',')]
    losses: Option<Vec<LossTerm>>,
    /// Override the recipe's intention embedding.
    #[arg(long)]
    embedding: Option<bool>,
    /// Hand joint of L_rer / L_vr / L_c (9-joint order; the authors' code uses 5).
    #[arg(long, default_value_t = intentmotion_core::RIGHT_WRIST, value_parser = parse_joint)]
    hand: usize,
    /// End effector frame for L_c: `target` (last target frame, the paper) or `input` (last observed).
    #[arg(long, value_enum, default_value_t = EeFrame::Target)]
    end_effector: EeFrame,
    /// Classifier cross-entropy class weights.
    #[arg(long, value_enum, default_value_t = ClassWeights::None)]
    class_weights: ClassWeights,
    /// Iterations.
    #[arg(long, default_value_t = 5000)]
    iters: usize,
    /// Batch size.
    #[arg(long, default_value_t = 256)]
    batch: usize,
    /// Peak learning rate (at iteration 0, or after --warmup; cosine-annealed to --lr-min).
    #[arg(long, default_value_t = 1e-2)]
    lr: f64,
    /// Final learning rate.
    #[arg(long, default_value_t = 1e-5)]
    lr_min: f64,
    /// Linear learning-rate warm-up over this many iterations (0: none, the paper's recipe).
    #[arg(long, default_value_t = 0)]
    warmup: usize,
    /// Adam L2 weight decay.
    #[arg(long, default_value_t = 1e-4)]
    weight_decay: f32,
    /// Probability of reversing a training window in time (unused with --batch-order).
    #[arg(long, default_value_t = 0.5)]
    reverse: f64,
    /// Seed of the initial weights (unless --init) and of the batch order (unless --batch-order).
    #[arg(long, default_value_t = 888)]
    seed: u64,
    /// Frames between training windows.
    #[arg(long, default_value_t = 1)]
    stride: usize,
    /// Threads (each computes a shard of every batch).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Start from this weight file instead of the siMLPe initialisation (fine-tuning).
    #[arg(long)]
    init: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Recipe {
    /// IntentMotion: intention embedding, L_re + L_v + L_rer + L_vr + L_c.
    Full,
    /// siMLPe: no embedding, L_re + L_v.
    Simlpe,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum LossTerm {
    Re,
    V,
    Rer,
    Vr,
    C,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum EeFrame {
    Target,
    Input,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum ClassWeights {
    None,
    Balanced,
}

#[derive(Clone, Copy, ValueEnum)]
enum InitKind {
    /// IntentMotion predictor with intention embedding.
    Predictor,
    /// siMLPe predictor without intention.
    PredictorNoIntention,
    /// Intention classifier.
    Classifier,
}

fn parse_intention(s: &str) -> Result<Intention, String> {
    match s {
        "0" => Ok(Intention::Collaborative),
        "1" => Ok(Intention::NonCollaborative),
        _ => Err(format!("intention must be 0 (collaborative) or 1 (non-collaborative), not {s:?}")),
    }
}

fn parse_joint(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(j) if j < intentmotion_core::JOINTS => Ok(j),
        _ => Err(format!(
            "joint must be 0..{} (9-joint order, 6 = right wrist), not {s:?}",
            intentmotion_core::JOINTS - 1
        )),
    }
}

fn parse_frames(s: &str) -> Result<usize, String> {
    match s {
        "10" => Ok(10),
        "25" => Ok(25),
        _ => Err(format!("frames must be 10 (one forward) or 25 (rollout), not {s:?}")),
    }
}

fn main() -> ExitCode {
    if let Some(code) = rerun_with_serial_kernels() {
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

/// The trainer parallelises over shards of a batch itself (`--threads`); candle's own CPU
/// parallelism (a spinning thread pool for elementwise ops, rayon for matmuls) is slower for
/// this model's small products and fights the shard threads. candle reads its thread counts
/// from the environment once, so the binary re-runs itself with `CANDLE_NUM_THREADS=1`,
/// `RAYON_NUM_THREADS=1` and mimalloc's purging off (`MIMALLOC_PURGE_DELAY=-1`: the loop frees
/// and re-allocates ~100 MB per iteration) unless `CANDLE_NUM_THREADS` is already set.
/// Returns the child's exit code, or `None` to run in this process.
fn rerun_with_serial_kernels() -> Option<ExitCode> {
    if std::env::var_os("CANDLE_NUM_THREADS").is_some() {
        return None;
    }
    let exe = std::env::current_exe().ok()?;
    let mut child = std::process::Command::new(exe);
    child.args(std::env::args_os().skip(1)).env("CANDLE_NUM_THREADS", "1").env("RAYON_NUM_THREADS", "1");
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
        child.env("MIMALLOC_PURGE_DELAY", "-1");
    }
    let status = child.status().ok()?;
    Some(status.code().and_then(|c| u8::try_from(c).ok()).map_or(ExitCode::FAILURE, ExitCode::from))
}

type CliResult = Result<(), Box<dyn std::error::Error>>;

fn run(cli: Cli) -> CliResult {
    match cli.command {
        Command::ImportPth { checkpoint, output } => import_pth(&checkpoint, &output),
        Command::Init { kind, seed, output } => {
            let bytes = match kind {
                InitKind::Predictor => init::predictor(seed, true).to_weight_file(),
                InitKind::PredictorNoIntention => init::predictor(seed, false).to_weight_file(),
                InitKind::Classifier => init::classifier(seed).to_weight_file(),
            };
            write_file(&output, &bytes)
        }
        Command::Predict { weights, window, intention, frames } => {
            let predictor = load_predictor(&weights)?;
            let window = load_window(&window)?;
            let rows: Vec<Frame> = if frames == 25 {
                predictor.rollout(&window, intention, &mut Box::new(RolloutScratch::new())).to_vec()
            } else {
                predictor.forward(&window, intention, &mut Box::new(Scratch::new())).to_vec()
            };
            let mut out = std::io::stdout().lock();
            for row in rows {
                writeln!(out, "{}", join(&row))?;
            }
            Ok(())
        }
        Command::Train { data, recipe, output, history, batch_order } => {
            train_command(&data, &recipe, &output, history.as_deref(), batch_order.as_deref())
        }
        Command::Eval { data, eval } => eval_command(&data, &eval),
        Command::Export { weights, output, int8 } => export(&weights, &output, int8),
        Command::Demo { out, iters, batch, trials, threads, quiet } => {
            demo(&DemoArgs { out, iters, batch, trials, threads, quiet })
        }
        Command::Ablation { data, recipe, pretrained, out } => {
            ablation_command(&data, &recipe, pretrained.as_deref(), &out)
        }
        Command::Dropout { data, weights, joint_rates, gaps, gap_every, seed, hand, json } => {
            let (trials, line) = evaluation_trials(&data)?;
            eprintln!("{line}");
            let predictor = load_predictor(&weights)?;
            let joint = joint_rates.iter().map(|&joint_rate| Dropout { joint_rate, ..Dropout::NONE });
            let frame =
                gaps.iter().map(|&gap_frames| Dropout { gap_frames, gap_rate: 1.0 / gap_every, ..Dropout::NONE });
            let reports = joint
                .chain(frame)
                .map(|d| evaluate_dropout(&trials, &predictor, d, seed, hand))
                .collect::<Result<Vec<_>, _>>()?;
            println!("{}", dropout::markdown(&reports));
            if let Some(path) = json {
                write_file(&path, serde_json::to_string_pretty(&reports)?.as_bytes())?;
            }
            Ok(())
        }
        Command::BenchTrain { iters, batch, classifier, threads } => bench_train(iters, batch, classifier, threads),
        Command::Classify { weights, window, rollout } => {
            let classifier = load_classifier(&weights)?;
            let window = load_window(&window)?;
            let class = classifier.classify(&window, &mut Box::new(Scratch::new()));
            let mut out = std::io::stdout().lock();
            writeln!(out, "logits,{}", join(&class.logits))?;
            writeln!(out, "class,{}", class.intention.label())?;
            if let Some(path) = rollout {
                let predictor = load_predictor(&path)?;
                let labelled = classifier.rollout_with(&predictor, &window, &mut Box::new(RolloutScratch::new()));
                let steps: Vec<String> = labelled.steps.iter().map(|s| s.intention.label().to_string()).collect();
                writeln!(out, "step_classes,{}", steps.join(","))?;
                writeln!(out, "mode_of_3,{}", labelled.intention.label())?;
            }
            Ok(())
        }
    }
}

fn import_pth(checkpoint: &Path, output: &Path) -> CliResult {
    let state_dict = pth::read_state_dict(checkpoint)?;
    let (bytes, what, params) = match import(state_dict).map_err(|e| format!("{}: {e}", checkpoint.display()))? {
        ImportedModel::Predictor(w) => (w.to_weight_file(), format!("{:?}", w.kind()), w.parameters()),
        ImportedModel::Classifier(w) => {
            (w.to_weight_file(), "Classifier".to_string(), ClassifierWeights::<f32>::PARAMETERS)
        }
    };
    write_file(output, &bytes)?;
    eprintln!("{}: {what}, {params} parameters → {} ({} bytes)", checkpoint.display(), output.display(), bytes.len());
    Ok(())
}

fn write_file(path: &Path, bytes: &[u8]) -> CliResult {
    std::fs::write(path, bytes).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(())
}

/// Values joined by commas, each in the shortest form that parses back to the same f32.
fn join(values: &[f32]) -> String {
    values.iter().map(|v| format!("{v:?}")).collect::<Vec<_>>().join(",")
}

fn bench_train(iters: usize, batch: usize, classifier: bool, threads: usize) -> CliResult {
    use intentmotion_trainer::data::{WindowSpec, windows};
    use intentmotion_trainer::train::{Net, classifier_model, predictor_model, train};
    let data = generate(SyntheticConfig::default());
    let windows = windows(&data.trials, WindowSpec::TRAIN);
    let net = if classifier {
        Net::Classifier(classifier_model(888, None)?)
    } else {
        Net::Predictor(predictor_model(888, true, None)?)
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

/// The dataset of `args`, and a line describing it for stderr.
fn load_data(args: &DataArgs) -> Result<(Dataset, String), Box<dyn std::error::Error>> {
    let Some(dir) = &args.data else {
        let cfg = SyntheticConfig { trials: args.synthetic_trials, ..SyntheticConfig::default() };
        return Ok((generate(cfg), format!("synthetic: {} trials in {} folds", cfg.trials, cfg.folds)));
    };
    match args.format {
        Format::Iri => {
            let (dataset, report) = read_iri_dir(dir)?;
            let line = format!(
                "{}: {} trials of {} subjects (folds 0..{}), {} lines of another length skipped",
                dir.display(),
                report.files,
                report.subjects.len(),
                report.subjects.len(),
                report.skipped_lines
            );
            Ok((dataset, line))
        }
        Format::Csv => {
            let folds = args.folds.clone().or_else(|| default_folds_file(dir));
            let dataset = read_csv_dir(dir, folds.as_deref())?;
            let folds_note =
                folds.map_or_else(|| "no folds file: all fold 0".to_string(), |f| format!("folds {}", f.display()));
            let line = format!("{}: {} trials, {}", dir.display(), dataset.trials.len(), folds_note);
            Ok((dataset, line))
        }
    }
}

/// The training trials: all but `--test-fold` (or all).
fn training_trials(args: &DataArgs) -> Result<(Vec<Trial>, String), Box<dyn std::error::Error>> {
    let (dataset, line) = load_data(args)?;
    match args.test_fold {
        Some(fold) => {
            let (train, _) = dataset.split(fold)?;
            Ok((train.trials, format!("{line}; training on all folds but {fold}")))
        }
        None => Ok((dataset.trials, format!("{line}; training on every trial"))),
    }
}

impl RecipeArgs {
    fn config(&self) -> TrainConfig {
        let mut losses = match (self.classifier, self.recipe) {
            (false, Recipe::Full) => LossConfig::FULL,
            _ => LossConfig::SIMLPE,
        };
        if let Some(terms) = &self.losses {
            losses = LossConfig {
                re: terms.contains(&LossTerm::Re),
                v: terms.contains(&LossTerm::V),
                rer: terms.contains(&LossTerm::Rer),
                vr: terms.contains(&LossTerm::Vr),
                c: terms.contains(&LossTerm::C),
                ..losses
            };
        }
        losses.hand = self.hand;
        TrainConfig {
            iters: self.iters,
            batch: self.batch,
            lr_max: self.lr,
            lr_min: self.lr_min,
            warmup: self.warmup,
            weight_decay: self.weight_decay,
            seed: self.seed,
            reverse_p: self.reverse,
            losses,
            end_effector: match self.end_effector {
                EeFrame::Target => EndEffectorFrame::LastTarget,
                EeFrame::Input => EndEffectorFrame::LastInput,
            },
            class_weighting: match self.class_weights {
                ClassWeights::None => ClassWeighting::None,
                ClassWeights::Balanced => ClassWeighting::Balanced,
            },
            threads: self.threads,
        }
    }

    fn conditioned(&self) -> bool {
        self.embedding.unwrap_or(self.recipe == Recipe::Full)
    }
}

fn train_command(
    data: &DataArgs,
    recipe: &RecipeArgs,
    output: &Path,
    history: Option<&Path>,
    batch_order: Option<&Path>,
) -> CliResult {
    let (trials, line) = training_trials(data)?;
    eprintln!("{line}");
    let cfg = recipe.config();
    let plan = match batch_order {
        Some(path) => {
            let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
            Some(BatchPlan::from_bytes(&bytes, cfg.batch).map_err(|e| format!("{}: {e}", path.display()))?)
        }
        None => None,
    };
    let order = plan.as_ref().map_or(BatchOrder::Seeded, BatchOrder::Planned);
    let (bytes, history_data, what) = if recipe.classifier {
        let init = recipe.init.as_deref().map(load_classifier).transpose()?;
        let t = train_classifier(&trials, recipe.stride, init.as_deref(), &cfg, order, recipe.quiet)?;
        (t.weights.to_weight_file(), t.history, format!("classifier, {} windows", t.windows))
    } else {
        let init = recipe.init.as_deref().map(load_predictor).transpose()?;
        let t =
            train_predictor(&trials, recipe.stride, recipe.conditioned(), init.as_deref(), &cfg, order, recipe.quiet)?;
        (t.weights.to_weight_file(), t.history, format!("{}, {} windows", predictor_kind(&t.weights), t.windows))
    };
    write_file(output, &bytes)?;
    if let Some(path) = history {
        write_file(path, report::history_json(&history_data).to_string().as_bytes())?;
    }
    eprintln!(
        "{what}: {} iterations in {:.1} s ({:.2} it/s), loss {:.4} → {:.4}; wrote {}",
        history_data.total.len(),
        history_data.seconds,
        history_data.total.len() as f64 / history_data.seconds.max(1e-9),
        history_data.head_mean(50),
        history_data.tail_mean(50),
        output.display()
    );
    Ok(())
}

/// The evaluation trials: `--test-fold` only (or all).
fn evaluation_trials(args: &DataArgs) -> Result<(Vec<Trial>, String), Box<dyn std::error::Error>> {
    let (dataset, line) = load_data(args)?;
    match args.test_fold {
        Some(fold) => {
            let (_, test) = dataset.split(fold)?;
            Ok((test.trials, format!("{line}; evaluating fold {fold}")))
        }
        None => Ok((dataset.trials, format!("{line}; evaluating every trial"))),
    }
}

/// `{"file", "kind", "parameters", "storage"}` of a loaded model.
fn model_info(path: &Path, kind: &str, parameters: usize, storage: &str) -> serde_json::Value {
    serde_json::json!({ "file": path.display().to_string(), "kind": kind, "parameters": parameters, "storage": storage })
}

fn eval_command(data: &DataArgs, args: &EvalArgs) -> CliResult {
    let (trials, line) = evaluation_trials(data)?;
    eprintln!("{line}");
    let predictor = args.weights.as_deref().map(load_predictor).transpose()?;
    let classifier = args.classifier.as_deref().map(load_classifier).transpose()?;
    let cfg = EvalConfig { hand: args.hand, stride: args.stride, threads: args.threads, ..EvalConfig::default() };
    let folds = if args.int8 {
        let predictor = predictor.as_deref().map(|p| Box::new(p.quantize()));
        let classifier = classifier.as_deref().map(|c| Box::new(c.quantize()));
        evaluate(&trials, Models { predictor: predictor.as_deref(), classifier: classifier.as_deref() }, &cfg)?
    } else {
        evaluate(&trials, Models { predictor: predictor.as_deref(), classifier: classifier.as_deref() }, &cfg)?
    };
    let storage = if args.int8 { "int8" } else { "f32" };
    let mut info = serde_json::Map::new();
    if let (Some(path), Some(p)) = (&args.weights, &predictor) {
        info.insert("predictor".into(), model_info(path, predictor_kind(p), p.parameters(), storage));
    }
    if let (Some(path), Some(_)) = (&args.classifier, &classifier) {
        info.insert("classifier".into(), model_info(path, "classifier", ClassifierWeights::<f32>::PARAMETERS, storage));
    }
    let ctx = ReportContext { models: info.into(), data: line, test_fold: data.test_fold, hand: args.hand };
    let table = report::markdown(&folds);
    println!("{table}");
    if let Some(path) = &args.json {
        write_file(path, serde_json::to_string_pretty(&report::report_json(&ctx, &folds))?.as_bytes())?;
    }
    if let Some(path) = &args.markdown {
        write_file(path, table.as_bytes())?;
    }
    if let Some(dir) = &args.plots {
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        plot::horizon(&dir.join("error_vs_horizon.png"), &report::horizon_curves(&folds))?;
        plot::trajectories(&dir.join("right_hand_trajectories.png"), &folds)?;
    }
    Ok(())
}

fn predictor_kind(p: &PredictorWeights<f32>) -> &'static str {
    if p.conditioned { "IntentMotion predictor" } else { "siMLPe predictor" }
}

fn export(weights: &Path, output: &Path, int8: bool) -> CliResult {
    let bytes = std::fs::read(weights).map_err(|e| format!("{}: {e}", weights.display()))?;
    let header = intentmotion_core::format::read_header(&bytes).map_err(|e| format!("{}: {e}", weights.display()))?;
    let out = match (header.kind, int8) {
        (ModelKind::Classifier, false) => load_classifier(weights)?.to_weight_file(),
        (ModelKind::Classifier, true) => load_classifier(weights)?.quantize().to_weight_file(),
        (ModelKind::Predictor | ModelKind::PredictorNoIntention, false) => load_predictor(weights)?.to_weight_file(),
        (ModelKind::Predictor | ModelKind::PredictorNoIntention, true) => {
            load_predictor(weights)?.quantize().to_weight_file()
        }
    };
    write_file(output, &out)?;
    let storage = if int8 { "int8" } else { "f32" };
    eprintln!("{}: {:?} → {} ({storage}, {} bytes)", weights.display(), header.kind, output.display(), out.len());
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
    let table = report::markdown(&folds);
    write_file(&dir.join("report.json"), serde_json::to_string_pretty(&report::report_json(ctx, &folds))?.as_bytes())?;
    write_file(&dir.join("report.md"), table.as_bytes())?;
    plot::horizon(&dir.join("error_vs_horizon.png"), &report::horizon_curves(&folds))?;
    plot::trajectories(&dir.join("right_hand_trajectories.png"), &folds)?;
    Ok(table)
}

struct DemoArgs {
    out: PathBuf,
    iters: usize,
    batch: usize,
    trials: usize,
    threads: usize,
    quiet: bool,
}

fn demo(args: &DemoArgs) -> CliResult {
    const TEST_FOLD: usize = 9;
    let started = std::time::Instant::now();
    std::fs::create_dir_all(&args.out).map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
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
    let (p_path, c_path) = (args.out.join("predictor.imw"), args.out.join("classifier.imw"));
    write_file(&p_path, &predictor.weights.to_weight_file())?;
    write_file(&c_path, &classifier.weights.to_weight_file())?;
    plot::losses(
        &args.out.join("loss.png"),
        &[("predictor".to_string(), &predictor.history), ("classifier".to_string(), &classifier.history)],
    )?;
    let models = Models { predictor: Some(&predictor.weights), classifier: Some(&classifier.weights) };
    let ctx = ReportContext {
        models: serde_json::json!({
            "predictor": model_info(&p_path, predictor_kind(&predictor.weights), predictor.weights.parameters(), "f32"),
            "classifier": model_info(&c_path, "classifier", ClassifierWeights::<f32>::PARAMETERS, "f32"),
        }),
        data: format!("synthetic: {} trials, test fold {TEST_FOLD}", args.trials),
        test_fold: Some(TEST_FOLD),
        hand: intentmotion_core::RIGHT_WRIST,
    };
    let table = write_evaluation(&args.out, &test.trials, models, &ctx)?;
    // Predict from the exported file, as a user of the weights would.
    let exported = load_predictor(&p_path)?;
    let first = test.trials.first().ok_or("no test trial")?;
    let window =
        Window::from_flat(first.frames.get(..FRAMES_IN).ok_or("test trial shorter than 50 frames")?.as_flattened())?;
    let next = exported.forward(&window, Intention::Collaborative, &mut Box::new(Scratch::new()));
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
        args.out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn ablation_command(data: &DataArgs, recipe: &RecipeArgs, pretrained: Option<&Path>, out: &Path) -> CliResult {
    let fold = data.test_fold.ok_or("ablation needs --test-fold")?;
    let (dataset, line) = load_data(data)?;
    let (train, test) = dataset.split(fold)?;
    eprintln!("{line}; training on all folds but {fold}, testing on it");
    let pretrained = pretrained.map(load_predictor).transpose()?;
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let cfg = recipe.config();
    let eval = EvalConfig { hand: recipe.hand, ..EvalConfig::default() };
    let setup = ablation::Setup {
        train: &train.trials,
        test: &test.trials,
        pretrained: pretrained.as_deref(),
        cfg: &cfg,
        stride: recipe.stride,
        eval: &eval,
        quiet: recipe.quiet,
    };
    let results = ablation::run(&setup, |row| eprintln!("ablation row {:?}", row.name))?;
    let mut rows = Vec::new();
    let mut json_rows = Vec::new();
    for r in &results {
        let name = r.row.name.replace(['+', ' '], "").to_lowercase();
        write_file(&out.join(format!("{name}.imw")), &r.weights.to_weight_file())?;
        let m = report::means(&r.folds);
        json_rows.push(serde_json::json!({
            "row": r.row.name,
            "conditioned": r.row.conditioned,
            "losses": format!("{:?}", r.row.losses),
            "train_seconds": r.history.seconds,
            "mean": m.true_intention,
        }));
        if let Some(t) = m.true_intention {
            rows.push((r.row.name.to_string(), t));
        }
    }
    let baselines = results.first().map(|r| report::means(&r.folds));
    if let Some(b) = &baselines {
        rows.push(("zero-velocity".into(), b.zero_velocity.clone()));
        rows.push(("constant-velocity".into(), b.constant_velocity.clone()));
    }
    let table = report::motion_rows(&rows.iter().map(|(n, m)| (n.clone(), m)).collect::<Vec<_>>());
    let histories: Vec<(String, &History)> =
        results.iter().filter(|r| !r.history.total.is_empty()).map(|r| (r.row.name.to_string(), &r.history)).collect();
    plot::losses(&out.join("loss.png"), &histories)?;
    write_file(&out.join("ablation.md"), table.as_bytes())?;
    let json = serde_json::json!({ "data": line, "test_fold": fold, "rows": json_rows });
    write_file(&out.join("ablation.json"), serde_json::to_string_pretty(&json)?.as_bytes())?;
    println!("{table}");
    Ok(())
}

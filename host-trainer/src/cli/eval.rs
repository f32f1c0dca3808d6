//! `intentmotion eval`: a predictor (and classifier) evaluated with 25-frame rollouts (one
//! forward pass for a one-shot predictor), and the baselines. The report and the table's first
//! line say which.

use intentmotion_core::{ClassifierWeights, Element, FRAMES_OUT, PredictorWeights, Storage};
use intentmotion_trainer::augment::FloorMove;
use intentmotion_trainer::data::Trial;
use intentmotion_trainer::eval::{EvalConfig, FoldReport, Models, evaluate};
use intentmotion_trainer::metrics::{IntentionMetrics, MotionMetrics};
use intentmotion_trainer::model_file::{
    load_classifier, load_classifier_int8, load_predictor, load_predictor_int8, read_note,
};
use intentmotion_trainer::plot;
use intentmotion_trainer::report::{self, ReportContext};
use intentmotion_trainer::timing::{TimingReport, intention_timing};

use super::CliResult;
use super::args::{DataArgs, EvalArgs};
use super::data::evaluation_trials;
use super::output::{model_info, predictor_kind, write_file};

/// The arguments of `eval`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    data: DataArgs,
    #[command(flatten)]
    eval: EvalArgs,
}

/// Evaluates, prints the markdown table and writes the reports and plots asked for.
pub fn run(args: &Args) -> CliResult {
    let Args { data, eval } = args;
    let (mut trials, mut line) = evaluation_trials(data)?;
    if let Some(values) = &eval.move_scene {
        let &[yaw, dx, dy] = values.as_slice() else {
            return Err(format!("--move-scene takes YAW,DX,DY (3 numbers), not {values:?}").into());
        };
        move_trials(&mut trials, FloorMove::new(yaw, [dx, dy]));
        line.push_str(&format!(
            "; every trial turned {yaw}° about the vertical axis through the origin, shifted ({dx}, {dy}) m"
        ));
    }
    eprintln!("{line}");
    // [predictor, classifier]: each file's note, read once, printed here and put in the report
    let mut notes = [String::new(), String::new()];
    for (path, note) in [&eval.predictor, &eval.classifier].into_iter().zip(&mut notes) {
        let Some(path) = path else { continue };
        *note = read_note(path)?;
        let shown =
            if note.is_empty() { "no note (a file of weight format 3 or older, or written without one)" } else { note };
        eprintln!("{}: {shown}", path.display());
    }
    if eval.int8 {
        // f32 files quantized as `build.rs` does, int8 files (`export --int8`) as they are
        let predictor = eval.predictor.as_deref().map(load_predictor_int8).transpose()?;
        let classifier = eval.classifier.as_deref().map(load_classifier_int8).transpose()?;
        report(args, &trials, line, &notes, predictor.as_deref(), classifier.as_deref())
    } else {
        let predictor = eval.predictor.as_deref().map(load_predictor).transpose()?;
        let classifier = eval.classifier.as_deref().map(load_classifier).transpose()?;
        report(args, &trials, line, &notes, predictor.as_deref(), classifier.as_deref())
    }
}

/// Every trial (joints and end effector) moved by `scene`, turning about the origin.
fn move_trials(trials: &mut [Trial], scene: FloorMove) {
    for t in trials {
        scene.apply_about([0.0, 0.0], &mut t.frames, t.end_effector.as_flattened_mut());
    }
}

/// The floor moves of `--move-grid`: yaw in degrees × shift (x, y) in metres.
const MOVE_GRID: [(f32, [f32; 2]); 8] = [
    (0.0, [0.0, 0.0]),
    (30.0, [0.0, 0.0]),
    (90.0, [0.0, 0.0]),
    (180.0, [0.0, 0.0]),
    (0.0, [1.0, -1.0]),
    (30.0, [1.0, -1.0]),
    (90.0, [1.0, -1.0]),
    (180.0, [1.0, -1.0]),
];

/// One cell of `--move-grid`: the errors on the trials moved by `yaw`, `shift`.
struct GridCell {
    yaw: f32,
    shift: [f32; 2],
    predictor: Option<MotionMetrics>,
    classifier: Option<IntentionMetrics>,
    constant_velocity: MotionMetrics,
}

/// The models evaluated on `trials` moved by each of [`MOVE_GRID`].
fn move_grid<E: Element>(
    trials: &[Trial],
    models: Models<'_, E>,
    cfg: &EvalConfig,
) -> Result<Vec<GridCell>, Box<dyn std::error::Error>> {
    let mean_motion = |folds: &[FoldReport], f: &dyn Fn(&FoldReport) -> Option<&MotionMetrics>| {
        let all: Option<Vec<&MotionMetrics>> = folds.iter().map(f).collect();
        all.map(|all| MotionMetrics::mean(&all))
    };
    let mut cells = Vec::new();
    for (yaw, shift) in MOVE_GRID {
        let mut moved = trials.to_vec();
        move_trials(&mut moved, FloorMove::new(yaw, shift));
        let folds = evaluate(&moved, models, cfg)?;
        let intention: Option<Vec<&IntentionMetrics>> = folds.iter().map(|f| f.intention.as_ref()).collect();
        cells.push(GridCell {
            yaw,
            shift,
            predictor: mean_motion(&folds, &|f| f.true_intention.as_ref()),
            classifier: intention.map(|all| IntentionMetrics::mean(&all)),
            constant_velocity: mean_motion(&folds, &|f| Some(&f.constant_velocity)).unwrap_or_default(),
        });
    }
    Ok(cells)
}

/// The grid's table: each cell's errors and their change from the unmoved cell (the first).
fn grid_markdown(cells: &[GridCell]) -> String {
    let mut out = String::from(
        "\nThe test trials moved on the floor (`--move-grid`; yaw about the vertical axis through the origin, then \
         the shift): body / right-hand L2 in metres, change from unmoved:\n\n| yaw | shift (m) | predictor body / hand | \
         change | classifier macro-F1 | constant velocity body / hand |\n|---|---|---|---|---|---|\n",
    );
    let unmoved = cells.first();
    let change =
        |now: f64, then: f64| if then > 0.0 { format!("{:+.2} %", 100.0 * (now / then - 1.0)) } else { "–".into() };
    for c in cells {
        let (predicted, changed) = match (&c.predictor, unmoved.and_then(|u| u.predictor.as_ref())) {
            (Some(p), Some(u)) => (
                format!("{:.4} / {:.4}", p.body_l2, p.right_hand_l2),
                format!("{} / {}", change(p.body_l2, u.body_l2), change(p.right_hand_l2, u.right_hand_l2)),
            ),
            _ => ("–".into(), "–".into()),
        };
        let f1 = c.classifier.map_or("–".into(), |m| format!("{:.3}", m.f1_macro));
        let cv = &c.constant_velocity;
        out.push_str(&format!(
            "| {}° | ({}, {}) | {predicted} | {changed} | {f1} | {:.4} / {:.4} |\n",
            c.yaw, c.shift[0], c.shift[1], cv.body_l2, cv.right_hand_l2
        ));
    }
    out
}

fn grid_json(cells: &[GridCell]) -> serde_json::Value {
    cells
        .iter()
        .map(|c| {
            serde_json::json!({
                "yaw_deg": c.yaw,
                "shift_m": c.shift,
                "predictor": c.predictor.as_ref().map(|m| serde_json::json!({"body_l2": m.body_l2, "right_hand_l2": m.right_hand_l2})),
                "classifier_f1_macro": c.classifier.map(|m| m.f1_macro),
                "constant_velocity": {"body_l2": c.constant_velocity.body_l2, "right_hand_l2": c.constant_velocity.right_hand_l2},
            })
        })
        .collect()
}

/// Evaluates the loaded models (f32 or int8 tables) and writes what `args` asks for; `notes` are
/// the predictor's and the classifier's weight-file notes.
fn report<E: Element>(
    args: &Args,
    trials: &[Trial],
    line: String,
    [predictor_note, classifier_note]: &[String; 2],
    predictor: Option<&PredictorWeights<E>>,
    classifier: Option<&ClassifierWeights<E>>,
) -> CliResult {
    let Args { data, eval } = args;
    let cfg = EvalConfig {
        hand: eval.hand,
        stride: eval.stride,
        threads: eval.threads,
        classifier_every: eval.classifier_every,
        ..EvalConfig::default()
    };
    let (holds, threads) = (&eval.intention_holds, eval.threads);
    let every = eval.classifier_every;
    let timing = classifier.map(|c| intention_timing(trials, c, holds, threads, every)).transpose()?;
    let folds = evaluate(trials, Models { predictor, classifier }, &cfg)?;
    let storage = match E::STORAGE {
        Storage::F32 => "f32",
        Storage::Int8 => "int8",
    };
    let mut info = serde_json::Map::new();
    if let (Some(path), Some(p)) = (&eval.predictor, predictor) {
        let frames = p.horizon.frames();
        info.insert(
            "predictor".into(),
            model_info(path, predictor_note, predictor_kind(p), (p.parameters(), p.backbone.depth), storage, frames),
        );
    }
    if let (Some(path), Some(c)) = (&eval.classifier, classifier) {
        info.insert(
            "classifier".into(),
            model_info(path, classifier_note, "classifier", (c.parameters(), c.backbone.depth), storage, FRAMES_OUT),
        );
    }
    let ctx = ReportContext { models: info.into(), data: line, test_fold: data.test_fold, hand: eval.hand };
    let mut table = report::markdown(&folds, predictor.map(|p| p.horizon));
    if let Some(timing) = &timing {
        table.push_str(&timing_markdown(timing));
    }
    let grid = if eval.move_grid { Some(move_grid(trials, Models { predictor, classifier }, &cfg)?) } else { None };
    if let Some(grid) = &grid {
        table.push_str(&grid_markdown(grid));
    }
    println!("{table}");
    if let Some(path) = &eval.json {
        let mut json = report::report_json(&ctx, &folds);
        if let (Some(timing), Some(object)) = (&timing, json.as_object_mut()) {
            object.insert("intention_timing".into(), timing.iter().map(timing_json).collect());
        }
        if let (Some(grid), Some(object)) = (&grid, json.as_object_mut()) {
            object.insert("move_grid".into(), grid_json(grid));
        }
        write_file(path, serde_json::to_string_pretty(&json)?.as_bytes())?;
    }
    if let Some(path) = &eval.markdown {
        write_file(path, table.as_bytes())?;
    }
    if let Some(dir) = &eval.plots {
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        plot::horizon(&dir.join("error_vs_horizon.png"), &report::horizon_curves(&folds))?;
        plot::trajectories(&dir.join("right_hand_trajectories.png"), &folds)?;
    }
    Ok(())
}

/// The verdict-timing table, one row per hold.
fn timing_markdown(timing: &[TimingReport]) -> String {
    let frames = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{v:+.1}"));
    let mut out = String::from(
        "\nIntention verdict streamed frame by frame (delays in frames from the labelled release; a window's \
         label turns 1 five frames before it):\n\n| hold | trials (with release) | delay median | delay p90 | \
         missed | flips per trial (mean / max) | trials flickering | early alarms (> 0.5 s) |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in timing {
        out.push_str(&format!(
            "| {} | {} ({}) | {} | {} | {} | {:.2} / {} | {} | {} |\n",
            r.hold,
            r.trials,
            r.with_release,
            frames(r.delay_median),
            frames(r.delay_p90),
            r.missed,
            r.flips_mean,
            r.flips_max,
            r.flickering,
            r.early_alarms
        ));
    }
    out
}

fn timing_json(r: &TimingReport) -> serde_json::Value {
    serde_json::json!({
        "hold": r.hold,
        "trials": r.trials,
        "with_release": r.with_release,
        "missed": r.missed,
        "delay_median_frames": r.delay_median,
        "delay_p90_frames": r.delay_p90,
        "flips_mean": r.flips_mean,
        "flips_max": r.flips_max,
        "flickering": r.flickering,
        "early_alarms": r.early_alarms,
    })
}

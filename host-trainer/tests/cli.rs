//! The `intentmotion` binary end to end: train on tiny synthetic data → eval → JSON report;
//! export; a one-shot (`--horizon 25`) predictor through train, fine-tuning, eval and predict;
//! bad inputs give a non-zero exit and a clear message; import-pth + predict/classify reproduce a
//! golden case (feature `shared-data`).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use intentmotion_trainer::metrics::max_abs_difference;
use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_intentmotion");

/// A fresh temporary folder, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("intentmotion-cli-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }

    fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap_or_else(|e| panic!("cannot run {BIN}: {e}"))
}

fn ok(args: &[&str]) -> String {
    let out = run(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "intentmotion {args:?} failed:\n{stderr}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs a command that must fail; returns its stderr.
fn fails(args: &[&str]) -> String {
    let out = run(args);
    assert!(!out.status.success(), "intentmotion {args:?} succeeded");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The `frames_out` field of a weight file's header (bytes 10..12, u16 LE): the frames one
/// forward pass predicts.
fn frames_out(path: &Path) -> u16 {
    let bytes = std::fs::read(path).unwrap();
    u16::from_le_bytes([bytes[10], bytes[11]])
}

fn number(v: &Value, pointer: &str) -> f64 {
    v.pointer(pointer).and_then(Value::as_f64).unwrap_or_else(|| panic!("report has no number at {pointer}"))
}

#[test]
fn train_eval_export_on_tiny_synthetic_data() {
    let dir = TempDir::new("train");
    let (predictor, classifier, report) = (dir.path("p.imw"), dir.path("c.imw"), dir.path("report.json"));
    let common = ["--synthetic", "--synthetic-trials", "20", "--test-fold", "9", "--iters", "2", "--batch", "4"];
    ok(&[&["train"], &common[..], &["--quiet", "--stride", "20", "-o", s(&predictor)]].concat());
    ok(&[&["train"], &common[..], &["--model", "classifier", "--quiet", "--stride", "20", "-o", s(&classifier)]]
        .concat());
    // A planned batch order (2 iterations × 4 windows: u32 indices, then reversal bytes) with a warm-up; a file of
    // the wrong length is refused, naming it.
    let (order, bad_order) = (dir.path("order.bin"), dir.path("bad-order.bin"));
    let iteration = |first: u32| [first, first + 1, first + 2, first + 3].map(u32::to_le_bytes).concat();
    std::fs::write(&order, [iteration(0), vec![0, 1, 0, 1], iteration(2), vec![1, 1, 0, 0]].concat()).unwrap();
    std::fs::write(&bad_order, [0u8; 19]).unwrap();
    let planned_weights = dir.path("planned.imw");
    let planned = ["--warmup", "2", "--quiet", "--stride", "20", "-o", s(&planned_weights), "--batch-order"];
    ok(&[&["train"], &common[..], &planned[..], &[s(&order)]].concat());
    let err = fails(&[&["train"], &common[..], &planned[..], &[s(&bad_order)]].concat());
    assert!(err.contains("bad-order.bin: 19 bytes is not a whole number of iterations of 4 windows"), "{err}");
    let table = ok(&[
        "eval",
        "--synthetic",
        "--synthetic-trials",
        "20",
        "--test-fold",
        "9",
        "--stride",
        "10",
        "--predictor",
        s(&predictor),
        "--classifier",
        s(&classifier),
        "--json",
        s(&report),
    ]);
    assert!(table.contains("| constant-velocity |"), "{table}");
    let json: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    for pointer in [
        "/mean/body_l2",
        "/mean/right_hand_l2",
        "/mean/pct_under_0_30",
        "/mean/f1_macro",
        "/mean/accuracy",
        "/mean/rollout_f1_macro",
        "/mean/rollout_accuracy",
        "/mean/classifier_intention/body_l2",
        "/baselines/zero_velocity/body_l2",
        "/baselines/constant_velocity/right_hand_l2",
        "/baselines/constant_velocity/pct_under_0_30",
        "/folds/0/true_intention/per_horizon/24",
        "/models/predictor/parameters",
    ] {
        let v = number(&json, pointer);
        assert!(v.is_finite() && v >= 0.0, "{pointer} = {v}");
    }
    assert_eq!(number(&json, "/data/test_fold"), 9.0);
    // The default recipe's one-shot model: 25 frames per forward pass, in the file and in the report.
    assert_eq!(frames_out(&predictor), 25);
    assert_eq!(number(&json, "/models/predictor/frames_per_forward"), 25.0);
    assert!(table.contains("25-frame one-shot prediction (1 forward pass, 25 frames per forward)"), "{table}");
    // The int8 models: same metrics, labelled as int8, close to the f32 figures.
    let int8_report = dir.path("report-int8.json");
    let args = ["--synthetic", "--synthetic-trials", "20", "--test-fold", "9", "--stride", "10", "--int8"];
    let models = ["--predictor", s(&predictor), "--classifier", s(&classifier), "--json", s(&int8_report)];
    ok(&[&["eval"], &args[..], &models[..]].concat());
    let int8: Value = serde_json::from_str(&std::fs::read_to_string(&int8_report).unwrap()).unwrap();
    assert_eq!(int8.pointer("/models/predictor/storage").and_then(Value::as_str), Some("int8"));
    let (f32_body, int8_body) = (number(&json, "/mean/body_l2"), number(&int8, "/mean/body_l2"));
    assert!((int8_body - f32_body).abs() <= 0.05 * f32_body, "int8 body L2 {int8_body} vs f32 {f32_body}");
    // export round-trips the file byte for byte.
    let exported = dir.path("exported.imw");
    ok(&["export", s(&predictor), "-o", s(&exported)]);
    assert_eq!(std::fs::read(&predictor).unwrap(), std::fs::read(&exported).unwrap());
    // export --int8 writes an int8 weight file (build.rs takes it as is): about a quarter of the size.
    let quantized = dir.path("quantized.imw");
    ok(&["export", "--int8", s(&predictor), "-o", s(&quantized)]);
    let (f32_len, int8_len) =
        (std::fs::metadata(&predictor).unwrap().len(), std::fs::metadata(&quantized).unwrap().len());
    assert!(int8_len * 3 < f32_len, "int8 file {int8_len} B, f32 file {f32_len} B");
}

/// The ablation over 2 seeds, 2 runs at a time; a third seed's runs are printed as command lines
/// (and none once they ran), `--merge` refuses missing reports, and running one printed line then
/// merging gives the 3-seed table with spreads and claims.
#[test]
fn ablation_runs_in_parallel_prints_its_runs_and_merges_their_reports() {
    let dir = TempDir::new("ablation");
    let out = dir.path("study");
    let tiny = ["--synthetic", "--synthetic-trials", "20", "--test-fold", "9", "--iters", "2", "--batch", "4"];
    let common =
        [&["ablation"], &tiny[..], &["--stride", "20", "--eval-stride", "50", "--quiet", "--out-dir", s(&out)]]
            .concat();
    let table = ok(&[&common[..], &["--seeds", "1,2", "--jobs", "2"]].concat());
    assert!(table.contains("| + L_rer |") && table.contains(" ± "), "{table}");
    assert!(out.join("runs/lrer-s2.json").exists() && out.join("runs/simlpe-s1.imw").exists());
    let printed = ok(&[&common[..], &["--seeds", "1,2,3", "--jobs", "2", "--print-commands"]].concat());
    let lines: Vec<&str> = printed.lines().collect();
    assert_eq!(lines.len(), 5, "{printed}");
    assert!(
        lines.iter().all(|l| l.ends_with(" --seeds 3") && !l.contains("--jobs") && !l.contains("--print-commands"))
    );
    assert!(lines[0].contains("--only simlpe") && lines[4].contains("--only lrer"));
    let missing = fails(&[&common[..], &["--seeds", "1,2,3", "--merge"]].concat());
    assert!(missing.contains("no report yet for simlpe-s3"), "{missing}");
    for line in &lines {
        let words: Vec<&str> = line.split(' ').skip(1).collect();
        ok(&words);
    }
    assert_eq!(ok(&[&common[..], &["--seeds", "1,2,3", "--print-commands"]].concat()), "");
    ok(&[&common[..], &["--seeds", "1,2,3", "--merge"]].concat());
    let report: Value = serde_json::from_str(&std::fs::read_to_string(out.join("ablation.json")).unwrap()).unwrap();
    assert_eq!(report["rows"].as_array().map(Vec::len), Some(5));
    assert_eq!(report["rows"][0]["seeds"], serde_json::json!([1, 2, 3]));
    assert!(number(&report, "/rows/4/right_hand_l2/std") >= 0.0);
    assert_eq!(report["claims"].as_array().map(Vec::len), Some(4));
}

/// `--horizon 25`: a one-shot predictor's weight file says 25 frames per forward pass; eval and
/// predict use its one 25-frame forward pass and say so; fine-tuning keeps the horizon and refuses
/// another; a one-shot classifier is refused.
#[test]
fn one_shot_predictor_trains_evaluates_and_predicts() {
    let dir = TempDir::new("one-shot");
    let (predictor, tuned, report) = (dir.path("p25.imw"), dir.path("tuned.imw"), dir.path("report.json"));
    let common = ["--synthetic", "--synthetic-trials", "20", "--test-fold", "9", "--iters", "2", "--batch", "4"];
    let quiet = ["--quiet", "--stride", "20"];
    ok(&[&["train"], &common[..], &quiet[..], &["--horizon", "25", "-o", s(&predictor)]].concat());
    assert_eq!(frames_out(&predictor), 25);
    // Fine-tuning keeps the init file's horizon, and refuses another.
    ok(&[&["train"], &common[..], &quiet[..], &["--init", s(&predictor), "-o", s(&tuned)]].concat());
    assert_eq!(frames_out(&tuned), 25);
    let err = fails(
        &[&["train"], &common[..], &quiet[..], &["--init", s(&predictor), "--horizon", "10", "-o", s(&tuned)]].concat(),
    );
    assert!(err.contains("--horizon 10 disagrees with --init") && err.contains("predicts 25 frames"), "{err}");
    let err = fails(
        &[&["train"], &common[..], &quiet[..], &["--model", "classifier", "--horizon", "25", "-o", s(&tuned)]].concat(),
    );
    assert!(err.contains("--horizon 25") && err.contains("classifier predicts 10 frames"), "{err}");
    let err = fails(&[&["train"], &common[..], &["--horizon", "15", "-o", s(&tuned)]].concat());
    assert!(err.contains("horizon must be 10") && err.contains("or 25"), "{err}");
    let help = ok(&["train", "--help"]);
    assert!(help.contains("25 (one-shot: a 25-frame prediction is one forward pass)"), "{help}");

    let eval = ["eval", "--synthetic", "--synthetic-trials", "20", "--test-fold", "9", "--stride", "10"];
    let table = ok(&[&eval[..], &["--predictor", s(&predictor), "--json", s(&report)]].concat());
    assert!(table.contains("25-frame one-shot prediction (1 forward pass, 25 frames per forward)"), "{table}");
    let json: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(number(&json, "/models/predictor/frames_per_forward"), 25.0);
    let body = number(&json, "/mean/body_l2");
    assert!(body.is_finite() && body > 0.0, "body L2 {body}");

    let window = window_csv(&dir, "window.csv", None);
    // The default predictor sees its window from the end effector: the point comes with the window.
    let predict = ["predict", "--predictor", s(&predictor), "--window", s(&window), "--intention", "0"];
    let predict = [&predict[..], &["--end-effector", "0.5,-0.2,1.0"]].concat();
    let err = fails(&[&predict[..7], &["--frames", "25"]].concat());
    assert!(err.contains("--end-effector X,Y,Z"), "{err}");
    let all = ok(&[&predict[..], &["--frames", "25"]].concat());
    let rows: Vec<&str> = all.lines().collect();
    assert_eq!(rows.len(), 25);
    assert!(rows.iter().all(|r| r.split(',').count() == 27), "{all}");
    // Its 10-frame forward is the first 10 of its 25 frames, bit for bit.
    let first = ok(&[&predict[..], &["--frames", "10"]].concat());
    assert_eq!(first.lines().collect::<Vec<_>>(), rows[..10]);
}

/// A 50 × 27 window CSV with `edit` applied to line `line` (1-based, header is line 1).
fn window_csv(dir: &TempDir, name: &str, edit: Option<(usize, &str)>) -> PathBuf {
    let mut lines = vec![(0..27).map(|i| format!("c{i}")).collect::<Vec<_>>().join(",")];
    for t in 0..50 {
        lines.push((0..27).map(|i| format!("{}", 0.01 * (t + i) as f32)).collect::<Vec<_>>().join(","));
    }
    if let Some((line, text)) = edit {
        lines[line - 1] = text.to_string();
    }
    let path = dir.path(name);
    std::fs::write(&path, lines.join("\n")).unwrap();
    path
}

#[test]
fn bad_inputs_fail_with_clear_messages() {
    let dir = TempDir::new("bad");
    let (predictor, classifier) = (dir.path("p.imw"), dir.path("c.imw"));
    ok(&["init", "--model", "predictor", "-o", s(&predictor)]);
    ok(&["init", "--model", "classifier", "-o", s(&classifier)]);
    let good = window_csv(&dir, "good.csv", None);
    let predicted = ok(&["predict", "--predictor", s(&predictor), "--window", s(&good), "--intention", "0"]);
    assert_eq!(predicted.lines().count(), 25, "--frames defaults to 25, as in stream");

    let short_row = vec!["1"; 26].join(",");
    // (file, (line, replacement text), expected message)
    let cases = [
        ("columns.csv", (7, short_row), "line 7: expected 27 values, as the first row, found 26"),
        ("text.csv", (9, format!("abc,{}", vec!["1"; 26].join(","))), "line 9: column 1: \"abc\" is not a number"),
        ("nan.csv", (12, format!("1,NaN,{}", vec!["1"; 25].join(","))), "line 12: column 2: value is not finite"),
        ("rows.csv", (51, String::new()), "expected 50 rows, found 49"),
    ];
    for (name, edit, message) in cases {
        let path = window_csv(&dir, name, Some((edit.0, edit.1.as_str())));
        let err = fails(&["predict", "--predictor", s(&predictor), "--window", s(&path), "--intention", "1"]);
        assert!(err.contains(message) && err.contains(name), "{name}: {err}");
    }
    let err = fails(&["predict", "--predictor", s(&classifier), "--window", s(&good), "--intention", "0"]);
    assert!(err.contains("expected a predictor weight file"), "{err}");
    let err = fails(&["classify", "--classifier", s(&predictor), "--window", s(&good)]);
    assert!(err.contains("expected a classifier weight file"), "{err}");
    let err = fails(&["eval", "--data", s(&dir.path("missing")), "--predictor", s(&predictor)]);
    assert!(err.contains("missing"), "{err}");
    // A trial CSV with a short row: the error names the file and the line.
    let trials = dir.path("trials");
    std::fs::create_dir_all(&trials).unwrap();
    let header = intentmotion_trainer::data::csv::header().join(",");
    let row = |t: usize| format!("{t},{},0,0,1,0", vec!["0.5"; 27].join(","));
    std::fs::write(trials.join("a.csv"), format!("{header}\n{}\n{}\n1,2,3\n", row(0), row(1))).unwrap();
    let err = fails(&["train", "--data", s(&trials), "--iters", "1", "-o", s(&dir.path("x.imw"))]);
    assert!(err.contains("a.csv:4: 3 comma-separated fields, expected 32"), "{err}");
}

fn shared() -> PathBuf {
    std::env::var_os("INTENTMOTION_SHARED")
        .map_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared")), PathBuf::from)
}

fn numbers(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(items) => items.iter().flat_map(numbers).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap()],
        other => panic!("expected numbers, found {other}"),
    }
}

/// Writes a golden case's input as a window CSV.
fn golden_window(dir: &TempDir, case: &Value) -> PathBuf {
    let rows: Vec<String> = numbers(&case["input"])
        .chunks(27)
        .map(|r| r.iter().map(|v| format!("{:?}", *v as f32)).collect::<Vec<_>>().join(","))
        .collect();
    let path = dir.path("golden_window.csv");
    std::fs::write(&path, rows.join("\n")).unwrap();
    path
}

#[test]
#[cfg_attr(not(feature = "shared-data"), ignore = "needs ../shared; run with --features shared-data")]
fn import_pth_then_predict_and_classify_reproduce_golden_case() {
    let dir = TempDir::new("golden");
    let (predictor, classifier) = (dir.path("p.imw"), dir.path("c.imw"));
    let checkpoints = shared().join("checkpoints");
    ok(&["import-pth", s(&checkpoints.join("best_model.pth")), "-o", s(&predictor)]);
    ok(&["import-pth", s(&checkpoints.join("classifier_best.pth")), "-o", s(&classifier)]);
    let read = |name: &str| -> Value {
        serde_json::from_str(&std::fs::read_to_string(shared().join("golden").join(name)).unwrap()).unwrap()
    };
    let golden = read("predictor_best_model.json");
    let case = &golden["cases"][0];
    let window = golden_window(&dir, case);
    let run0 = &case["runs"][0];
    let intention = run0["intention"].as_u64().unwrap().to_string();
    let stdout = ok(&[
        "predict",
        "--predictor",
        s(&predictor),
        "--window",
        s(&window),
        "--intention",
        &intention,
        "--frames",
        "10",
    ]);
    let ours: Vec<f64> = stdout.split([',', '\n']).filter(|t| !t.is_empty()).map(|t| t.parse().unwrap()).collect();
    let want = numbers(&run0["forward"]);
    assert_eq!(ours.len(), want.len());
    let worst = max_abs_difference(ours.iter().copied().zip(want.iter().copied()));
    println!("predict vs golden: max error {worst:e} m");
    assert!(worst < 2e-5);

    let golden = read("classifier_classifier_best.json");
    let case = &golden["cases"][0];
    let window = golden_window(&dir, case);
    let stdout = ok(&["classify", "--classifier", s(&classifier), "--window", s(&window)]);
    let logits: Vec<f64> = stdout.lines().next().unwrap().split(',').skip(1).map(|t| t.parse().unwrap()).collect();
    let want = numbers(&case["forward"]["logits"]);
    let worst = max_abs_difference(logits.iter().copied().zip(want.iter().copied()));
    println!("classify vs golden: max logit error {worst:e}");
    assert!(worst < 5e-5);
    assert!(stdout.contains(&format!("class,{}", case["forward"]["predicted_class"])), "{stdout}");
}

/// The authors' layout end to end: subjects are the folds, lines of another length are skipped.
#[test]
fn train_and_eval_on_the_iri_layout() {
    let dir = TempDir::new("iri");
    let root = dir.path("iri");
    for subject in ["S1", "S2"] {
        let scenario = root.join(subject).join("straight");
        std::fs::create_dir_all(&scenario).unwrap();
        let mut lines: Vec<String> = (0..80)
            .map(|t| {
                let mut v: Vec<String> = (0..137).map(|c| format!("{}", 0.001 * (t * 3 + c % 7) as f32)).collect();
                v[136] = if t < 60 { "1".into() } else { "2".into() };
                v.join(",")
            })
            .collect();
        lines.insert(5, "1,2,3".into()); // a short line: skipped
        std::fs::write(scenario.join("take_01.txt"), lines.join("\n")).unwrap();
    }
    let data = ["--data", s(&root), "--format", "iri", "--test-fold", "1"];
    let predictor = dir.path("p.imw");
    let training = ["--iters", "1", "--batch", "2", "--stride", "10", "--quiet", "-o", s(&predictor)];
    let out = run(&[&["train"], &data[..], &training[..]].concat());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("2 trials of 2 subjects") && stderr.contains("2 lines of another length skipped"),
        "{stderr}"
    );
    let report = dir.path("r.json");
    ok(&[&["eval"], &data[..], &["--predictor", s(&predictor), "--json", s(&report)]].concat());
    let json: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(number(&json, "/data/windows"), 6.0);
}

//! The `intentmotion` binary end to end: `init`, `import-pth`, `predict`, `classify`, and its
//! errors on bad input (clear message naming the line, non-zero exit).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use intentmotion_trainer::metrics::max_abs_difference;

fn intentmotion(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_intentmotion")).args(args).output().unwrap_or_else(|e| panic!("spawn: {e}"))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("intentmotion-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    dir
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap_or_else(|| panic!("non-UTF-8 path"))
}

fn window_csv(rows: &[Vec<f64>]) -> String {
    let header: Vec<String> = (0..27).map(|i| format!("v{i}")).collect();
    let mut text = header.join(",") + "\n";
    for row in rows {
        text += &row.iter().map(|v| format!("{v:?}")).collect::<Vec<_>>().join(",");
        text += "\n";
    }
    text
}

fn walking_window() -> Vec<Vec<f64>> {
    (0..50).map(|t| (0..27).map(|f| 0.2 * (f % 3) as f64 + 0.01 * t as f64 + 0.001 * f as f64).collect()).collect()
}

fn stdout_rows(out: &Output) -> Vec<Vec<String>> {
    String::from_utf8_lossy(&out.stdout).lines().map(|l| l.split(',').map(str::to_string).collect()).collect()
}

fn assert_fails_with(out: &Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "expected failure, got success; stderr: {stderr}");
    assert!(stderr.contains(needle), "stderr {stderr:?} does not mention {needle:?}");
}

#[test]
fn predict_and_classify_with_fresh_weights_and_reject_bad_input() {
    let dir = temp_dir("fresh");
    let (p, c, w) = (dir.join("p.imw"), dir.join("c.imw"), dir.join("w.csv"));
    assert!(intentmotion(&["init", "--model", "predictor", "-o", path(&p)]).status.success());
    assert!(intentmotion(&["init", "--model", "classifier", "-o", path(&c)]).status.success());
    let rows = walking_window();
    std::fs::write(&w, window_csv(&rows)).unwrap_or_else(|e| panic!("{e}"));

    // A fresh predictor repeats the last frame (siMLPe initialisation).
    let out =
        intentmotion(&["predict", "--predictor", path(&p), "--window", path(&w), "--intention", "1", "--frames", "25"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let predicted = stdout_rows(&out);
    assert_eq!(predicted.len(), 25);
    for row in &predicted {
        assert_eq!(row.len(), 27);
        for (v, want) in row.iter().zip(&rows[49]) {
            let v: f64 = v.parse().unwrap_or(f64::NAN);
            assert!((v - want).abs() < 1e-4, "{v} vs last frame {want}");
        }
    }
    let out = intentmotion(&["classify", "--classifier", path(&c), "--window", path(&w), "--predictor", path(&p)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<String> = String::from_utf8_lossy(&out.stdout).lines().map(str::to_string).collect();
    assert!(lines[0].starts_with("logits,") && lines[0].split(',').count() == 3, "{lines:?}");
    assert!(lines[1] == "class,0" || lines[1] == "class,1", "{lines:?}");
    assert!(lines[2].starts_with("step_classes,") && lines[3].starts_with("mode_of_3,"), "{lines:?}");

    // Bad windows: each names the problem and the line (the header is line 1).
    let mut short = rows.clone();
    short[2].pop();
    let mut short_first = rows.clone();
    short_first[0].pop();
    let cases: [(&str, String, &str); 6] = [
        ("columns", window_csv(&short), "line 4: expected 27 values, as the first row, found 26"),
        ("first", window_csv(&short_first), "line 2: expected 27 values (or 30 with the end effector), found 26"),
        ("rows", window_csv(&rows[..49]), "expected 50 rows, found 49"),
        ("text", window_csv(&rows).replacen("0.0", "zero", 1), "is not a number"),
        ("nan", window_csv(&rows).replacen("0.0", "NaN", 1), "not finite"),
        ("far", window_csv(&rows).replacen("0.0", "25.0", 1), "beyond the plausible"),
    ];
    for (name, text, needle) in cases {
        let bad = dir.join(format!("{name}.csv"));
        std::fs::write(&bad, text).unwrap_or_else(|e| panic!("{e}"));
        assert_fails_with(
            &intentmotion(&["predict", "--predictor", path(&p), "--window", path(&bad), "--intention", "0"]),
            needle,
        );
    }
    // Wrong model kind, wrong intention, missing and corrupt files.
    assert_fails_with(
        &intentmotion(&["predict", "--predictor", path(&c), "--window", path(&w), "--intention", "0"]),
        "expected a predictor",
    );
    assert_fails_with(
        &intentmotion(&["classify", "--classifier", path(&p), "--window", path(&w)]),
        "expected a classifier",
    );
    assert_fails_with(
        &intentmotion(&["predict", "--predictor", path(&p), "--window", path(&w), "--intention", "2"]),
        "intention must be 0",
    );
    assert_fails_with(
        &intentmotion(&[
            "predict",
            "--predictor",
            path(&dir.join("none.imw")),
            "--window",
            path(&w),
            "--intention",
            "0",
        ]),
        "none.imw",
    );
    let mut corrupt = std::fs::read(&p).unwrap_or_else(|e| panic!("{e}"));
    corrupt[1000] ^= 1;
    let bad = dir.join("corrupt.imw");
    std::fs::write(&bad, corrupt).unwrap_or_else(|e| panic!("{e}"));
    assert_fails_with(
        &intentmotion(&["predict", "--predictor", path(&bad), "--window", path(&w), "--intention", "0"]),
        "checksum mismatch",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A classifier of the gripper's path (`train --input-frame gripper-path`) reads the end effector
/// of every frame from a window CSV of 30 values per row, and says so when given 27; a predictor
/// refuses to be trained so.
#[test]
fn a_gripper_path_classifier_reads_the_end_effector_from_the_window_rows() {
    let dir = temp_dir("gripper");
    let (c, w, w30) = (dir.join("c.imw"), dir.join("w.csv"), dir.join("w30.csv"));
    let train = |kind: &[&str], out: &Path| {
        let mut args = vec!["train", "--synthetic", "--iters", "2", "--blocks", "1", "--quiet", "--input-frame"];
        args.extend_from_slice(&["gripper-path", "-o", path(out)]);
        args.extend_from_slice(kind);
        intentmotion(&args)
    };
    let out = train(&["--model", "classifier"], &c);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_fails_with(&train(&[], &dir.join("p.imw")), "only a classifier reads the gripper's path");
    let rows = walking_window();
    std::fs::write(&w, window_csv(&rows)).unwrap_or_else(|e| panic!("{e}"));
    let with_path: Vec<Vec<f64>> =
        rows.iter().enumerate().map(|(t, r)| [&r[..], &[0.9, -0.3 + 0.01 * t as f64, 1.1]].concat()).collect();
    std::fs::write(&w30, window_csv(&with_path)).unwrap_or_else(|e| panic!("{e}"));
    assert_fails_with(
        &intentmotion(&["classify", "--classifier", path(&c), "--window", path(&w), "--end-effector", "0.9,-0.3,1.1"]),
        "a window CSV of 30 values per row",
    );
    let out = intentmotion(&["classify", "--classifier", path(&c), "--window", path(&w30)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_fails_with(
        &intentmotion(&["classify", "--classifier", path(&c), "--window", path(&w30), "--end-effector", "0.9,0.2,1.1"]),
        "leave out --end-effector",
    );
    let logits = |out: &Output| String::from_utf8_lossy(&out.stdout).lines().next().map(str::to_string);
    // The path is read: another path, another answer.
    let other: Vec<Vec<f64>> = with_path.iter().map(|r| [&r[..27], &[0.9, -0.3, 1.6]].concat()).collect();
    std::fs::write(&w30, window_csv(&other)).unwrap_or_else(|e| panic!("{e}"));
    let moved = intentmotion(&["classify", "--classifier", path(&c), "--window", path(&w30)]);
    assert!(moved.status.success() && logits(&moved) != logits(&out), "{:?} {:?}", logits(&moved), logits(&out));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A predictor without an intention embedding (siMLPe) predicts without `--intention` and
/// refuses one; a predictor with an embedding needs `--intention`, or `--classifier` to choose it.
#[test]
fn predict_takes_an_intention_only_with_an_embedding() {
    let dir = temp_dir("intention");
    let (simlpe, p, c, w) = (dir.join("simlpe.imw"), dir.join("p.imw"), dir.join("c.imw"), dir.join("w.csv"));
    let train = [
        "train",
        "--synthetic",
        "--synthetic-trials",
        "20",
        "--recipe",
        "simlpe",
        "--iters",
        "2",
        "--batch",
        "4",
        "--stride",
        "20",
        "--quiet",
        "-o",
        path(&simlpe),
    ];
    let out = intentmotion(&train);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(intentmotion(&["init", "--model", "predictor", "-o", path(&p)]).status.success());
    assert!(intentmotion(&["init", "--model", "classifier", "-o", path(&c)]).status.success());
    let rows = walking_window();
    std::fs::write(&w, window_csv(&rows)).unwrap_or_else(|e| panic!("{e}"));
    let predict = |weights: &Path, extra: &[&str]| {
        intentmotion(&[&["predict", "--predictor", path(weights), "--window", path(&w)], extra].concat())
    };

    // siMLPe: no --intention; the rollout's first 10 frames are the one forward.
    let rollout = predict(&simlpe, &[]);
    assert!(rollout.status.success(), "{}", String::from_utf8_lossy(&rollout.stderr));
    let forward = predict(&simlpe, &["--frames", "10"]);
    assert!(forward.status.success(), "{}", String::from_utf8_lossy(&forward.stderr));
    let (rollout, forward) = (stdout_rows(&rollout), stdout_rows(&forward));
    assert_eq!((rollout.len(), forward.len()), (25, 10), "--frames defaults to 25");
    assert!(rollout.iter().all(|row| row.len() == 27 && row.iter().all(|v| v.parse::<f32>().is_ok())));
    assert_eq!(rollout[..10], forward[..]);
    assert_fails_with(
        &predict(&simlpe, &["--intention", "0"]),
        "siMLPe predictor (no intention embedding) takes no --intention",
    );
    assert_fails_with(&predict(&simlpe, &["--classifier", path(&c)]), "takes no --classifier");

    // IntentMotion: --intention or --classifier, not neither and not both.
    assert_fails_with(&predict(&p, &["--frames", "25"]), "needs --intention 0 (collaborative) or 1");
    assert_fails_with(&predict(&p, &["--intention", "0", "--classifier", path(&c)]), "cannot be used with");
    let class = stdout_rows(&intentmotion(&["classify", "--classifier", path(&c), "--window", path(&w)]))[1][1].clone();
    let chosen = predict(&p, &["--classifier", path(&c), "--frames", "10"]);
    assert!(chosen.status.success(), "{}", String::from_utf8_lossy(&chosen.stderr));
    assert!(String::from_utf8_lossy(&chosen.stderr).contains(&format!("intention chosen by the classifier: {class}")));
    assert_eq!(stdout_rows(&chosen), stdout_rows(&predict(&p, &["--intention", &class, "--frames", "10"])));
    let chosen = predict(&p, &["--classifier", path(&c)]);
    assert!(
        String::from_utf8_lossy(&chosen.stderr).contains("mode of 3"),
        "{}",
        String::from_utf8_lossy(&chosen.stderr)
    );
    assert_eq!(stdout_rows(&chosen).len(), 25);
    assert_fails_with(&predict(&p, &["--classifier", path(&p)]), "expected a classifier");
    let _ = std::fs::remove_dir_all(&dir);
}

fn shared() -> PathBuf {
    std::env::var_os("INTENTMOTION_SHARED")
        .map_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared")), PathBuf::from)
}

/// `import-pth` + `predict` / `classify` on golden case 0 reproduce the authors' models.
#[test]
#[cfg_attr(not(feature = "shared-data"), ignore = "needs ../shared; run with --features shared-data")]
fn golden_case_from_the_command_line() {
    let dir = temp_dir("golden");
    let (p, c, w) = (dir.join("p.imw"), dir.join("c.imw"), dir.join("w.csv"));
    let checkpoints = shared().join("checkpoints");
    for (pth, out) in [("best_model.pth", &p), ("classifier_best.pth", &c)] {
        let run = intentmotion(&["import-pth", path(&checkpoints.join(pth)), "-o", path(out)]);
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    }
    let read = |name: &str| -> serde_json::Value {
        let text = std::fs::read_to_string(shared().join("golden").join(name)).unwrap_or_else(|e| panic!("{e}"));
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"))
    };
    let numbers = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .into_iter()
            .flatten()
            .flat_map(|r| r.as_array().cloned().unwrap_or_else(|| vec![r.clone()]))
            .filter_map(|x| x.as_f64())
            .collect()
    };
    let golden = read("predictor_best_model.json");
    let case = &golden["cases"][0];
    let rows: Vec<Vec<f64>> = case["input"].as_array().into_iter().flatten().map(numbers_row).collect();
    std::fs::write(&w, window_csv(&rows)).unwrap_or_else(|e| panic!("{e}"));
    for run in case["runs"].as_array().into_iter().flatten() {
        let intention = run["intention"].to_string();
        for (frames, key) in [("10", "forward"), ("25", "rollout25")] {
            let out = intentmotion(&[
                "predict",
                "--predictor",
                path(&p),
                "--window",
                path(&w),
                "--intention",
                &intention,
                "--frames",
                frames,
            ]);
            assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
            let ours: Vec<f64> = stdout_rows(&out).iter().flatten().filter_map(|v| v.parse().ok()).collect();
            let want = numbers(&run[key]);
            assert_eq!(ours.len(), want.len());
            let worst = max_abs_difference(ours.iter().copied().zip(want.iter().copied()));
            println!("cli predict intention {intention} {key}: max error {worst:.2e} m");
            assert!(worst <= 2e-5, "{key}: {worst}");
        }
    }
    let golden = read("classifier_classifier_best.json");
    let case = &golden["cases"][0];
    let rows: Vec<Vec<f64>> = case["input"].as_array().into_iter().flatten().map(numbers_row).collect();
    std::fs::write(&w, window_csv(&rows)).unwrap_or_else(|e| panic!("{e}"));
    let out = intentmotion(&["classify", "--classifier", path(&c), "--window", path(&w), "--predictor", path(&p)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let lines: Vec<&str> = text.lines().collect();
    let logits: Vec<f64> = lines[0].split(',').skip(1).filter_map(|v| v.parse().ok()).collect();
    let want = numbers(&case["forward"]["logits"]);
    let worst = max_abs_difference(logits.iter().copied().zip(want.iter().copied()));
    println!("cli classify logits: max error {worst:.2e}");
    assert!(worst <= 5e-5 && logits.len() == 2, "{logits:?} vs {want:?}");
    assert_eq!(lines[1], format!("class,{}", case["forward"]["predicted_class"]));
    let steps: Vec<String> =
        case["pipeline"]["step_classes"].as_array().into_iter().flatten().map(|v| v.to_string()).collect();
    assert_eq!(lines[2], format!("step_classes,{}", steps.join(",")));
    assert_eq!(lines[3], format!("mode_of_3,{}", case["pipeline"]["mode_of_3"]));
    let _ = std::fs::remove_dir_all(&dir);
}

fn numbers_row(row: &serde_json::Value) -> Vec<f64> {
    row.as_array().into_iter().flatten().filter_map(serde_json::Value::as_f64).collect()
}

//! Tests of the data layer: readers on fixtures written to temp dirs, the synthetic generator,
//! windowing, and (with `--features shared-data`) the real `dhd-handover` dataset.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use intentmotion_core::dims::{FEATURES, RIGHT_WRIST};
use intentmotion_trainer::data::csv::header;
use intentmotion_trainer::data::windows::{window_label, window_share};
use intentmotion_trainer::data::{
    DataError, Dataset, SyntheticConfig, Trial, WindowSpec, generate, read_csv_dir, read_iri_dir, read_trial_csv,
    windows, write_csv_dir, write_trial_csv,
};

/// A fresh directory under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        static COUNT: AtomicUsize = AtomicUsize::new(0);
        let n = COUNT.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("intentmotion-data-{}-{tag}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        Self(dir)
    }

    fn write(&self, name: &str, text: &str) -> PathBuf {
        let path = self.0.join(name);
        std::fs::create_dir_all(path.parent().expect("parent")).expect("create dirs");
        std::fs::write(&path, text).expect("write fixture");
        path
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A CSV data row for frame `t`: joint value `k` is `t + k / 100`, end effector `0.5, -0.3, 1.2`.
fn row(t: usize, label: u8) -> String {
    let joints: Vec<String> = (0..FEATURES).map(|k| format!("{}", t as f32 + k as f32 / 100.0)).collect();
    format!("{t},{},0.5,-0.3,1.2,{label}", joints.join(","))
}

/// A CSV trial file with `n` rows; `edit(line, row)` may replace the text of a 1-based data line.
fn csv_text(n: usize, edit: impl Fn(usize, String) -> String) -> String {
    let mut text = header().join(",") + "\n";
    for t in 0..n {
        text += &edit(t + 2, row(t, u8::from(t >= n / 2)));
        text += "\n";
    }
    text
}

fn read_err(text: &str) -> DataError {
    let dir = TempDir::new("err");
    let path = dir.write("trial.csv", text);
    read_trial_csv(&path, 0).expect_err("fixture must be rejected")
}

/// Replaces field `column` (1-based) of a CSV line.
fn set_field(line: String, column: usize, value: &str) -> String {
    let mut fields: Vec<&str> = line.split(',').collect();
    fields[column - 1] = value;
    fields.join(",")
}

#[test]
fn csv_good_file() {
    let dir = TempDir::new("good");
    let path = dir.write("motion_000.csv", &csv_text(6, |_, r| r).replace('\n', "\r\n"));
    let trial = read_trial_csv(&path, 3).expect("good file");
    assert_eq!(trial.name, "motion_000.csv");
    assert_eq!(trial.fold, 3);
    assert_eq!(trial.len(), 6);
    assert_eq!(trial.frames[2][5], 2.05);
    assert_eq!(trial.end_effector[4], [0.5, -0.3, 1.2]);
    assert_eq!(trial.intention, [0, 0, 0, 1, 1, 1]);
}

#[test]
fn csv_round_trip_is_bit_exact() {
    let dir = TempDir::new("roundtrip");
    let dataset = generate(SyntheticConfig { trials: 4, ..SyntheticConfig::default() });
    let folds = write_csv_dir(&dir.0, &dataset).expect("write");
    let back = read_csv_dir(&dir.0, Some(&folds)).expect("read back");
    assert_eq!(back, dataset);
    let path = dir.0.join("single.csv");
    write_trial_csv(&path, &dataset.trials[1]).expect("write one");
    assert_eq!(read_trial_csv(&path, 7).expect("read one").frames, dataset.trials[1].frames);
}

#[test]
fn csv_wrong_column_count_names_the_line() {
    let err =
        read_err(&csv_text(5, |line, r| if line == 4 { r.rsplit_once(',').expect("comma").0.to_owned() } else { r }));
    assert!(matches!(err, DataError::WrongColumnCount { line: 4, expected: 32, found: 31, .. }), "{err:?}");
    assert!(err.to_string().contains("trial.csv:4:"), "{err}");
}

#[test]
fn csv_non_numeric_and_non_finite() {
    let err = read_err(&csv_text(5, |line, r| if line == 3 { set_field(r, 5, "abc") } else { r }));
    assert!(matches!(&err, DataError::NotANumber { line: 3, column: 5, text, .. } if text == "abc"), "{err:?}");
    assert!(err.to_string().contains("trial.csv:3:5:"), "{err}");
    for bad in ["NaN", "inf", "-infinity", "1e39"] {
        let err = read_err(&csv_text(5, |line, r| if line == 6 { set_field(r, 29, bad) } else { r }));
        assert!(matches!(&err, DataError::NonFinite { line: 6, column: 29, text, .. } if text == bad), "{err:?}");
    }
}

#[test]
fn csv_bad_intention_and_frame_gap() {
    let err = read_err(&csv_text(5, |line, r| if line == 5 { set_field(r, 32, "2") } else { r }));
    assert!(matches!(err, DataError::BadIntention { line: 5, column: 32, .. }), "{err:?}");
    let err = read_err(&csv_text(5, |line, r| if line == 5 { set_field(r, 1, "7") } else { r }));
    assert!(matches!(err, DataError::FrameGap { line: 5, expected: 3.0, found: 7.0, .. }), "{err:?}");
}

#[test]
fn csv_bad_header_names_the_column() {
    let text = csv_text(3, |_, r| r).replacen("left_elbow_y", "left_elbow_q", 1);
    let err = read_err(&text);
    assert!(
        matches!(&err, DataError::BadHeader { line: 1, column: 12, expected, found, .. }
            if expected == "left_elbow_y" && found == "left_elbow_q"),
        "{err:?}"
    );
    let err = read_err(&csv_text(3, |_, r| r).replacen(",intention", "", 1));
    assert!(matches!(err, DataError::WrongColumnCount { line: 1, expected: 32, found: 31, .. }), "{err:?}");
    // A file without a header row: the first data row is taken for the header and rejected.
    let err = read_err(&row(0, 0));
    assert!(matches!(err, DataError::BadHeader { column: 1, .. }), "{err:?}");
}

#[test]
fn csv_empty_files() {
    assert!(matches!(read_err(""), DataError::Empty { .. }));
    assert!(matches!(read_err("\n\n"), DataError::Empty { .. }));
    assert!(matches!(read_err(&csv_text(0, |_, r| r)), DataError::Empty { .. }));
}

#[test]
fn csv_dir_with_and_without_folds() {
    let root = TempDir::new("dir");
    for name in ["b.csv", "a.csv", "c.csv"] {
        root.write(&format!("track/{name}"), &csv_text(4, |_, r| r));
    }
    root.write("track/notes.txt", "not a trial");
    let track = root.0.join("track");
    let folds = root.write("folds.csv", "file,fold\na.csv,2\nb.csv,0\nc.csv,1\nunused.csv,5\n");
    let data = read_csv_dir(&track, Some(&folds)).expect("dir");
    let names: Vec<(&str, usize)> = data.trials.iter().map(|t| (t.name.as_str(), t.fold)).collect();
    assert_eq!(names, [("a.csv", 2), ("b.csv", 0), ("c.csv", 1)]);
    assert_eq!(data.folds(), [0, 1, 2]);
    assert!(read_csv_dir(&track, None).expect("no folds").trials.iter().all(|t| t.fold == 0));
    assert_eq!(intentmotion_trainer::data::csv::default_folds_file(&track), Some(folds));

    let partial = root.write("partial.csv", "file,fold\na.csv,2\nc.csv,1\n");
    let err = read_csv_dir(&track, Some(&partial)).expect_err("b.csv has no fold");
    assert!(matches!(&err, DataError::UnknownFold { file, .. } if file.ends_with("b.csv")), "{err:?}");
    let dup = root.write("dup.csv", "file,fold\na.csv,2\nb.csv,0\na.csv,1\n");
    let err = read_csv_dir(&track, Some(&dup)).expect_err("duplicate");
    assert!(matches!(&err, DataError::DuplicateFoldEntry { line: 4, name, .. } if name == "a.csv"), "{err:?}");
    let bad = root.write("bad.csv", "file,fold\na.csv,two\n");
    let err = read_csv_dir(&track, Some(&bad)).expect_err("fold not a number");
    assert!(matches!(err, DataError::NotANumber { line: 2, column: 2, .. }), "{err:?}");
    let err = read_csv_dir(&root.0.join("missing"), None).expect_err("missing dir");
    assert!(matches!(err, DataError::Io { .. }));
    let empty = TempDir::new("empty");
    assert!(matches!(read_csv_dir(&empty.0, None), Err(DataError::NoTrials { .. })));
}

/// An IRI line for frame `t` with raw intention `raw`: value of column `c` is `c + t / 1000`.
fn iri_line(t: usize, raw: u8) -> String {
    let mut fields: Vec<String> = (0..136).map(|c| format!("{}", c as f32 + t as f32 / 1000.0)).collect();
    fields.push(raw.to_string());
    fields.join(",")
}

#[test]
fn iri_fixture() {
    let root = TempDir::new("iri");
    let take = |raws: &[u8]| raws.iter().enumerate().map(|(t, &r)| iri_line(t, r) + "\n").collect::<String>();
    root.write("S10/straight/a.txt", &take(&[1, 1, 2, 2]));
    root.write("S10/one_obstacle/a.txt", &take(&[4, 3]));
    root.write("S2/straight/b.txt", &(take(&[1, 4, 3]) + "1,2,3\n"));
    root.write("S2/one_obstacle/c.txt", &take(&[2]));
    root.write("S2/one_obstacle/readme.md", "ignored");
    root.write("notes/straight/x.txt", "ignored: not a subject folder");
    let (data, report) = read_iri_dir(&root.0).expect("fixture");
    assert_eq!(report.subjects, ["S2", "S10"]);
    assert_eq!(report.scenarios, ["one_obstacle", "straight"]);
    assert_eq!((report.files, report.skipped_lines), (4, 1));
    let names: Vec<(&str, usize)> = data.trials.iter().map(|t| (t.name.as_str(), t.fold)).collect();
    assert_eq!(
        names,
        [
            ("S2/one_obstacle/c.txt", 0),
            ("S2/straight/b.txt", 0),
            ("S10/one_obstacle/a.txt", 1),
            ("S10/straight/a.txt", 1)
        ]
    );
    let b = &data.trials[1];
    assert_eq!(b.intention, [0, 0, 1]);
    assert_eq!(data.trials[3].intention, [0, 0, 1, 1]);
    // Joints come from landmarks 0, 11, 12, 13, 14, 15, 16, 23, 24 (x, y, z of 4 values each).
    let columns: Vec<f32> = b.frames[0].iter().map(|v| v.round()).collect();
    let expected: Vec<f32> =
        [0, 11, 12, 13, 14, 15, 16, 23, 24].iter().flat_map(|l| (0..3).map(move |a| (4 * l + a) as f32)).collect();
    assert_eq!(columns, expected);
    assert_eq!(b.frames[2][0], 0.002);
    assert_eq!(b.end_effector[1], [132.001, 133.001, 134.001]);

    root.write("S2/straight/b.txt", &(take(&[1, 4]) + &iri_line(2, 5) + "\n"));
    let err = read_iri_dir(&root.0).expect_err("raw intention 5");
    assert!(
        matches!(&err, DataError::BadIntention { line: 3, column: 137, file, .. } if file.ends_with("b.txt")),
        "{err:?}"
    );
    let empty = TempDir::new("iri-empty");
    assert!(matches!(read_iri_dir(&empty.0), Err(DataError::NoTrials { .. })));
}

fn bits(dataset: &Dataset) -> Vec<u32> {
    dataset
        .trials
        .iter()
        .flat_map(|t| t.frames.iter().flatten().chain(t.end_effector.iter().flatten()))
        .map(|v| v.to_bits())
        .collect()
}

/// Its speed is a benchmark's (`cargo bench -p intentmotion-trainer --bench data`), not a test's.
#[test]
fn synthetic_is_deterministic() {
    let cfg = SyntheticConfig::default();
    assert_eq!(cfg.trials, 200);
    let a = generate(cfg);
    let b = generate(cfg);
    assert_eq!(a, b);
    assert_eq!(bits(&a), bits(&b));
    assert_ne!(bits(&a), bits(&generate(SyntheticConfig { seed: cfg.seed + 1, ..cfg })));
    // Trial i depends only on the seed and i.
    let fewer = generate(SyntheticConfig { trials: 10, ..cfg });
    assert_eq!(fewer.trials[7].frames, a.trials[7].frames);
}

#[test]
fn synthetic_balance_folds_and_lengths() {
    let data = generate(SyntheticConfig::default());
    assert_eq!(data.folds(), (0..10).collect::<Vec<_>>());
    for fold in 0..10 {
        let trials: Vec<&Trial> = data.trials.iter().filter(|t| t.fold == fold).collect();
        let ones = trials.iter().filter(|t| t.intention[0] == 1).count();
        assert_eq!((trials.len(), ones), (20, 10), "fold {fold}");
    }
    for t in &data.trials {
        assert!((90..=200).contains(&t.len()), "{}: {} frames", t.name, t.len());
        assert_eq!((t.end_effector.len(), t.intention.len()), (t.len(), t.len()));
        assert!(t.intention.iter().all(|&l| l == t.intention[0]));
    }
    let lengths: Vec<usize> = data.trials.iter().map(Trial::len).collect();
    let (min, max) = (lengths.iter().min(), lengths.iter().max());
    eprintln!("synthetic lengths {min:?}..{max:?}");
}

fn joint(frame: &[f32; FEATURES], j: usize) -> [f32; 3] {
    [frame[3 * j], frame[3 * j + 1], frame[3 * j + 2]]
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    a.iter().zip(&b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>().sqrt()
}

#[test]
fn synthetic_is_plausible() {
    let data = generate(SyntheticConfig { trials: 100, ..SyntheticConfig::default() });
    for t in &data.trials {
        let name = &t.name;
        for f in &t.frames {
            assert!(f.iter().all(|v| v.is_finite()), "{name}");
            let z = |j: usize| f[3 * j + 2];
            assert!((1.15..2.0).contains(&z(0)), "{name}: nose z {}", z(0));
            assert!((1.0..1.75).contains(&z(1)) && (1.0..1.75).contains(&z(2)), "{name}: shoulders");
            assert!((0.7..1.25).contains(&z(7)) && (0.7..1.25).contains(&z(8)), "{name}: hips");
            assert!((0.5..1.6).contains(&z(5)) && (0.5..1.6).contains(&z(6)), "{name}: wrists");
            let width = dist(joint(f, 1), joint(f, 2));
            assert!((0.25..0.45).contains(&width), "{name}: shoulder width {width}");
            // Bone lengths stay near-constant (noise 5 mm per coordinate).
            let upper = dist(joint(f, 2), joint(f, 4));
            let fore = dist(joint(f, 4), joint(f, RIGHT_WRIST));
            assert!((0.19..0.36).contains(&upper) && (0.18..0.35).contains(&fore), "{name}: arm {upper} {fore}");
        }
        let last = t.frames.last().expect("frames");
        let ee = *t.end_effector.last().expect("ee");
        let wrist = dist(joint(last, RIGHT_WRIST), ee);
        let pelvis = [0, 1, 2].map(|a| (last[21 + a] + last[24 + a]) / 2.0);
        let horizontal = dist([pelvis[0], pelvis[1], 0.0], [ee[0], ee[1], 0.0]);
        if t.intention[0] == 0 {
            assert!(wrist < 0.1, "{name}: collaborative wrist ends {wrist} m from the end effector");
            assert!(horizontal < 0.7, "{name}: stands {horizontal} m away");
        } else {
            let closest = t.frames.iter().map(|f| dist(joint(f, RIGHT_WRIST), ee)).fold(f32::INFINITY, f32::min);
            assert!(closest > 0.4, "{name}: non-collaborative wrist comes {closest} m near the end effector");
        }
        // The person starts 1.5-4 m away (the start may be cropped) and walks towards the robot.
        let first = &t.frames[0];
        let start = [0, 1].map(|a| (first[21 + a] + first[24 + a]) / 2.0);
        let d0 = dist([start[0], start[1], 0.0], [ee[0], ee[1], 0.0]);
        assert!((1.0..4.2).contains(&d0), "{name}: starts {d0} m away");
    }
}

#[test]
fn window_counts_contents_and_labels() {
    let data = generate(SyntheticConfig { trials: 12, ..SyntheticConfig::default() });
    for stride in [1, 3, 7] {
        let spec = WindowSpec { input: 50, target: 25, stride };
        let w = windows(&data.trials, spec);
        let expected: usize = data.trials.iter().map(|t| (t.len() - 75) / stride + 1).sum();
        assert_eq!(w.len(), expected, "stride {stride}");
        assert_eq!(w.class_counts().iter().sum::<usize>(), w.len());
        assert!(w.starts().iter().all(|s| s % stride == 0));
    }
    let w = windows(&data.trials, WindowSpec::TRAIN);
    let i = 123;
    let (trial, start) = (&data.trials[w.trial_indices()[i]], w.starts()[i]);
    assert_eq!(w.input(i), &trial.frames[start..start + 50]);
    assert_eq!(w.target(i), &trial.frames[start + 50..start + 60]);
    assert_eq!(w.end_effectors()[i], trial.end_effector[start + 59]);
    assert_eq!(w.input_end_effectors()[i], trial.end_effector[start + 49]);
    assert_eq!(w.intentions()[i], trial.intention[0]);
    assert_eq!(w.frames(i), &trial.frames[start..start + 60]);
    let batch = w.gather(&[i, 0, i]);
    assert_eq!(batch.inputs.len(), 3 * 50 * FEATURES);
    assert_eq!(batch.targets.len(), 3 * 10 * FEATURES);
    assert_eq!(&batch.inputs[..50 * FEATURES], w.input(i).as_flattened());
    assert_eq!(&batch.targets[2 * 10 * FEATURES..], w.target(i).as_flattened());
    assert_eq!(batch.end_effector[3..6], w.end_effectors()[0]);
    assert_eq!(batch.input_end_effector[..3], w.input_end_effectors()[i]);
    assert_eq!(batch.intention, [w.intentions()[i], w.intentions()[0], w.intentions()[i]]);
}

#[test]
fn window_label_rule_and_short_trials() {
    assert_eq!(window_label(&[0, 0, 0, 0, 0, 1, 1, 1, 1, 1]), 0, "5/5 tie is 0");
    assert_eq!(window_label(&[0, 0, 0, 0, 1, 1, 1, 1, 1, 1]), 1);
    assert_eq!(window_label(&[1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0]), 1, "only the first 10 count");
    assert_eq!(window_label(&[0, 1, 1]), 1);
    assert_eq!(window_label(&[0, 1]), 0);
    assert_eq!(window_label(&[]), 0);

    // Labels 0 for frames < 60, then 1: window with start s has targets s+50..s+60.
    let n = 80;
    let trial = |len: usize| Trial {
        name: "t".into(),
        fold: 0,
        frames: (0..len).map(|t| [t as f32; FEATURES]).collect(),
        end_effector: (0..len).map(|t| [t as f32; 3]).collect(),
        intention: (0..len).map(|t| u8::from(t >= 60)).collect(),
    };
    let w = windows(&[trial(10), trial(n), trial(59)], WindowSpec::TRAIN);
    assert_eq!(w.short_trials(), 2);
    assert_eq!(w.len(), n - 60 + 1);
    assert!(w.trial_indices().iter().all(|&t| t == 1));
    // Start s: target frames s+50..s+60, of which max(0, s-...) are >= 60: s+50+k >= 60 <=> k >= 10-s.
    // Ones = min(s, 10); label 1 iff ones > 5 iff s >= 6.
    let labels: Vec<u8> = w.intentions().to_vec();
    assert_eq!(&labels[..8], &[0, 0, 0, 0, 0, 0, 1, 1]);
    assert_eq!(w.class_counts(), [6, n - 60 + 1 - 6]);
    // Shares: min(s, 10) / 10, and the label is 1 exactly where the share exceeds 0.5.
    let shares: Vec<f32> = w.intention_shares()[..12].to_vec();
    assert_eq!(shares, [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.0]);
    assert!(w.intention_shares().iter().zip(w.intentions()).all(|(&q, &l)| (q > 0.5) == (l == 1)));
    assert_eq!((window_share(&[0, 1, 1, 1]), window_share(&[])), (0.75, 0.0));
    assert_eq!(w.end_effectors()[0], [59.0; 3]);
    assert_eq!(w.input_end_effectors()[1], [50.0; 3]);
    assert_eq!(w.target(2)[0][0], 52.0);
}

#[test]
fn split_by_fold() {
    let data = generate(SyntheticConfig { trials: 20, folds: 4, ..SyntheticConfig::default() });
    let (train, test) = data.clone().split(3).expect("split");
    assert_eq!((train.trials.len(), test.trials.len()), (15, 5));
    assert!(test.trials.iter().all(|t| t.fold == 3) && train.trials.iter().all(|t| t.fold != 3));
    assert!(matches!(data.clone().split(9), Err(DataError::EmptyFold { fold: 9, side: "test" })));
    let one = generate(SyntheticConfig { trials: 4, folds: 1, ..SyntheticConfig::default() });
    assert!(matches!(one.split(0), Err(DataError::EmptyFold { side: "training", .. })));
}

fn shared_dir() -> PathBuf {
    std::env::var_os("INTENTMOTION_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared")))
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("read json")).expect("parse json")
}

#[test]
#[cfg_attr(not(feature = "shared-data"), ignore = "needs ../shared; run with --features shared-data")]
fn dhd_handover_both_tracks() {
    let root = shared_dir().join("datasets/dhd-handover");
    let stats = json(&root.join("stats.json"));
    let baselines = json(&root.join("baselines.json"));
    let folds = root.join("folds.csv");
    let mut labels = Vec::new();
    for track in ["giver", "receiver"] {
        let started = Instant::now();
        let data = read_csv_dir(&root.join(track), Some(&folds)).expect("read track");
        eprintln!("{track}: {} trials, {} frames, read in {:?}", data.trials.len(), data.frames(), started.elapsed());
        let s = &stats[track];
        let n = |v: &serde_json::Value| v.as_u64().expect("count") as usize;
        assert_eq!(data.trials.len(), n(&s["motions"]));
        assert_eq!(data.frames(), n(&s["frames"]));
        assert_eq!(data.frame_class_counts(), [n(&s["frames_label0"]), n(&s["frames_label1"])]);
        assert_eq!(data.folds(), (0..10).collect::<Vec<_>>());
        for (i, t) in data.trials.iter().enumerate() {
            assert_eq!((t.name.clone(), t.fold), (format!("motion_{i:03}.csv"), i / 90));
        }

        // 60-frame windows (50 + 10, label = mode of the last 10 frames): stats and README table.
        let w60 = windows(&data.trials, WindowSpec::TRAIN);
        assert_eq!(w60.len(), n(&s["windows60"]));
        assert_eq!(w60.class_counts(), [n(&s["windows60_label0"]), n(&s["windows60_label1"])]);
        let per_fold = [5492, 5947, 6001, 5903, 5591, 5920, 5795, 5958, 5917, 5994];
        let (train, test) = data.clone().split(9).expect("split");
        for (fold, &expected) in per_fold.iter().enumerate() {
            let trials: Vec<Trial> = data.trials.iter().filter(|t| t.fold == fold).cloned().collect();
            assert_eq!(windows(&trials, WindowSpec::TRAIN).len(), expected, "fold {fold}");
        }

        // 75-frame windows (50 + 25), test fold 9: baselines.json.
        let b = &baselines[track];
        let m75 = &b["intention_majority"]["windows75"];
        let test75 = windows(&test.trials, WindowSpec::EVAL);
        let train75 = windows(&train.trials, WindowSpec::EVAL);
        assert_eq!(test75.len(), n(&b["forecasting"]["n_windows"]));
        assert_eq!(test75.len(), n(&m75["n_windows"]));
        let frac = |w: &intentmotion_trainer::data::Windows| w.class_counts()[1] as f64 / w.len() as f64;
        assert!((frac(&test75) - m75["frac_label1"].as_f64().expect("frac")).abs() < 1e-12);
        assert!((frac(&train75) - m75["train_frac_label1"].as_f64().expect("frac")).abs() < 1e-12);
        assert_eq!(train75.short_trials() + test75.short_trials(), n(&s["motions_shorter_than_75"]));
        let m60 = &b["intention_majority"]["windows60"];
        let test60 = windows(&test.trials, WindowSpec::TRAIN);
        assert_eq!(test60.len(), n(&m60["n_windows"]));
        assert!((frac(&test60) - m60["frac_label1"].as_f64().expect("frac")).abs() < 1e-12);
        eprintln!(
            "{track} fold 9: 50+25 windows {} classes {:?}; 50+10 windows {} classes {:?}; folds 0-8 50+25 {} {:?}",
            test75.len(),
            test75.class_counts(),
            test60.len(),
            test60.class_counts(),
            train75.len(),
            train75.class_counts()
        );
        labels.push(data.trials.into_iter().map(|t| t.intention).collect::<Vec<_>>());
    }
    assert_eq!(labels[0], labels[1], "labels identical across tracks");
}

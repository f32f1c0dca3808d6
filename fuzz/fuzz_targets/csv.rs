//! host-trainer's text readers: `model_file::parse_window` (window CSV), and the trial readers
//! `data::csv::read_trial_csv`, `data::iri::read_trial_iri` and `data::csv::read_csv_dir` (with a
//! folds file). The trial readers only take paths, so the input is written to a per-process
//! temporary folder (on /dev/shm where there is one) first.
//!
//! Input byte 0 picks the reader (`% 4`): 0 window CSV, 1 trial CSV, 2 IRI trial, 3 a folder of
//! one trial CSV and a `folds.csv` (the rest split at the first NUL byte into the two files).
//!
//! Checked: no panic; every accepted trial is consistent (per-frame sequences of one length,
//! finite values, labels 0/1) and writes back (`write_trial_csv`) to a file that reads back equal;
//! every accepted window writes back to CSV text that parses to the same window.

#![no_main]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use intentmotion_fuzz::{Rng, Seeds, install_seeds, skeleton};
use intentmotion_trainer::data::csv::{header, read_csv_dir, read_trial_csv, write_trial_csv};
use intentmotion_trainer::data::iri::read_trial_iri;
use intentmotion_trainer::data::{SyntheticConfig, Trial, generate};
use intentmotion_trainer::model_file::parse_window;
use libfuzzer_sys::fuzz_target;

fn scratch_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let shm = Path::new("/dev/shm");
        let base = if shm.is_dir() { shm.to_path_buf() } else { std::env::temp_dir() };
        let dir = base.join(format!("intentmotion-fuzz-csv-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("trials")).expect("scratch folder");
        std::fs::create_dir_all(dir.join("back")).expect("scratch folder");
        dir
    })
}

/// A window CSV of `frames`, each row followed by the end effector of `path` if there is one.
fn window_text(frames: &[[f32; 27]], path: Option<&[[f32; 3]; 50]>) -> String {
    let mut text = String::from("c0,c1\n");
    for (t, frame) in frames.iter().enumerate() {
        let ee = path.map(|p| &p[t][..]).unwrap_or_default();
        let row: Vec<String> = frame.iter().chain(ee).map(|v| v.to_string()).collect();
        text.push_str(&row.join(","));
        text.push('\n');
    }
    text
}

fn trial_text(trial: &Trial) -> String {
    let path = scratch_dir().join("seed.csv");
    write_trial_csv(&path, trial).expect("write seed");
    std::fs::read_to_string(&path).expect("read seed")
}

fn iri_text(frames: usize, rng: &mut Rng) -> String {
    let mut text = String::new();
    for k in 0..frames {
        let values: Vec<String> = (0..137)
            .map(|c| match c {
                136 => (1 + (k / 7) % 4).to_string(),
                135 => "2".into(),
                _ => format!("{:.5}", rng.symmetric(1.5)),
            })
            .collect();
        text.push_str(&values.join(","));
        text.push('\n');
    }
    text.push_str("1,2,3\n"); // a short line: skipped and counted
    text
}

fn seeds() -> Seeds {
    let mut rng = Rng::new(7);
    let mut seeds = Seeds::new();
    let frames: Vec<[f32; 27]> = (0..50).map(skeleton).collect();
    let path: [[f32; 3]; 50] = std::array::from_fn(|t| [0.9, -0.3 + 0.01 * t as f32, 1.1]);
    seeds.push(("window".into(), [b"\x00".as_slice(), window_text(&frames, None).as_bytes()].concat()));
    seeds.push(("window-path".into(), [b"\x00".as_slice(), window_text(&frames, Some(&path)).as_bytes()].concat()));
    seeds.push(("window-short".into(), [b"\x04".as_slice(), window_text(&frames[..3], None).as_bytes()].concat()));
    let data = generate(SyntheticConfig { trials: 2, seed: 3, folds: 2, noise_std: 0.01 });
    for (i, trial) in data.trials.iter().enumerate() {
        let mut short = trial.clone();
        short.frames.truncate(12);
        short.end_effector.truncate(12);
        short.intention.truncate(12);
        let text = trial_text(&short);
        seeds.push((format!("trial-{i}"), [b"\x01".as_slice(), text.as_bytes()].concat()));
        let folds = format!("file,fold\na.csv,{i}\nother.csv,3\n");
        seeds.push((format!("dir-{i}"), [b"\x03".as_slice(), text.as_bytes(), b"\0", folds.as_bytes()].concat()));
    }
    seeds.push(("header-only".into(), format!("\x01{}\n", header().join(",")).into_bytes()));
    seeds.push(("iri".into(), [b"\x02".as_slice(), iri_text(6, &mut rng).as_bytes()].concat()));
    seeds
}

fn check_trial(trial: &Trial) {
    let n = trial.frames.len();
    assert!(n > 0, "an accepted trial has frames");
    assert_eq!(trial.end_effector.len(), n);
    assert_eq!(trial.intention.len(), n);
    assert!(trial.intention.iter().all(|&l| l <= 1));
    assert!(trial.frames.iter().flatten().chain(trial.end_effector.iter().flatten()).all(|v| v.is_finite()));
}

/// A trial accepted from `a.csv` writes back to a file that reads back equal.
fn round_trip(trial: &Trial) {
    let back = scratch_dir().join("back").join(&trial.name);
    write_trial_csv(&back, trial).expect("write back");
    let again = read_trial_csv(&back, trial.fold).expect("a written trial reads back");
    assert!(again == *trial, "trial changed in a write/read round trip");
}

fuzz_target!(init: install_seeds(seeds), |data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let dir = scratch_dir();
    match mode % 4 {
        0 => {
            let text = String::from_utf8_lossy(rest);
            if let Ok(csv) = parse_window(&text) {
                let written = window_text(csv.window.frames(), csv.end_effector_path.as_ref());
                let again = parse_window(&written).expect("a written window parses");
                assert_eq!(again, csv);
            }
        }
        1 => {
            let path = dir.join("trials").join("a.csv");
            std::fs::write(&path, rest).expect("scratch write");
            if let Ok(trial) = read_trial_csv(&path, usize::from(mode >> 2)) {
                check_trial(&trial);
                assert_eq!(trial.name, "a.csv");
                round_trip(&trial);
            }
        }
        2 => {
            let path = dir.join("trials").join("a.txt");
            std::fs::write(&path, rest).expect("scratch write");
            if let Ok((trial, skipped)) = read_trial_iri(&path, dir, 1) {
                check_trial(&trial);
                assert!(skipped <= rest.iter().filter(|&&b| b == b'\n').count() + 1);
            }
        }
        _ => {
            let (trial, folds) = match rest.iter().position(|&b| b == 0) {
                Some(i) => (&rest[..i], &rest[i + 1..]),
                None => (rest, &[][..]),
            };
            let trials = dir.join("trials");
            std::fs::write(trials.join("a.csv"), trial).expect("scratch write");
            let folds_file = dir.join("folds.csv");
            std::fs::write(&folds_file, folds).expect("scratch write");
            if let Ok(dataset) = read_csv_dir(&trials, Some(&folds_file)) {
                assert_eq!(dataset.trials.len(), 1);
                check_trial(&dataset.trials[0]);
                round_trip(&dataset.trials[0]);
            }
        }
    }
});

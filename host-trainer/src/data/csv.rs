//! The generic CSV layout: one file per trial, one row per frame (30 Hz), metres.
//!
//! ```text
//! t,nose_x,nose_y,nose_z,...,right_hip_z,ree_x,ree_y,ree_z,intention
//! 0,1.70049,-1.22191,1.60412,...,0.92302,0.49143,-0.30985,1.26046,0
//! ```
//!
//! 32 columns: the frame index `t` (must count up by one), the 9 joints of
//! [`JOINT_NAMES`] as `<joint>_x,<joint>_y,<joint>_z`, the end effector `ree_x,ree_y,ree_z`, and
//! `intention` (0 collaborative, 1 non-collaborative). The header is checked name by name.
//! A separate `folds.csv` (`file,fold`, bare file names) assigns each trial its fold; the
//! `dhd-handover` dataset keeps it next to its two track folders `giver/` and `receiver/`.
//! Blank lines are ignored.

use std::collections::HashMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use intentmotion_core::dims::{FEATURES, Frame, JOINT_NAMES};

use super::{DataError, Dataset, Trial, io_error, lines, read_text, sorted_entries};

/// Columns of a trial file: `t`, 27 joint values, 3 end-effector values, `intention`.
pub const COLUMNS: usize = 1 + FEATURES + 3 + 1;

/// File name of the folds file; never read as a trial.
pub const FOLDS_FILE: &str = "folds.csv";

/// The header names of a trial file, in order.
pub fn header() -> Vec<String> {
    let mut names = Vec::with_capacity(COLUMNS);
    names.push("t".to_owned());
    for joint in JOINT_NAMES.iter().chain(&["ree"]) {
        names.extend(["x", "y", "z"].map(|axis| format!("{joint}_{axis}")));
    }
    names.push("intention".to_owned());
    names
}

/// Reads every `*.csv` trial in `dir` (not recursive, sorted by name, `folds.csv` skipped).
///
/// With a folds file every trial must have an entry there ([`DataError::UnknownFold`]);
/// entries for files that are not in `dir` are ignored. Without one, every trial gets fold 0.
pub fn read_csv_dir(dir: &Path, folds: Option<&Path>) -> Result<Dataset, DataError> {
    let folds = folds.map(|f| Ok::<_, DataError>((f, read_folds(f)?))).transpose()?;
    let files: Vec<PathBuf> = sorted_entries(dir)?
        .into_iter()
        .filter(|p| p.is_file() && p.extension().is_some_and(|e| e == "csv"))
        .filter(|p| p.file_name().is_some_and(|n| n != FOLDS_FILE))
        .collect();
    if files.is_empty() {
        return Err(DataError::NoTrials { dir: dir.to_path_buf() });
    }
    let trials = files
        .iter()
        .map(|file| {
            let fold = match &folds {
                None => 0,
                Some((folds_file, map)) => *map
                    .get(&file_name(file))
                    .ok_or_else(|| DataError::UnknownFold { file: file.clone(), folds: folds_file.to_path_buf() })?,
            };
            read_trial_csv(file, fold)
        })
        .collect::<Result<_, _>>()?;
    Ok(Dataset { trials })
}

/// The folds file conventionally used with `dir`: `dir/folds.csv`, else `dir/../folds.csv`.
pub fn default_folds_file(dir: &Path) -> Option<PathBuf> {
    let here = dir.join(FOLDS_FILE);
    let parent = dir.parent().map(|p| p.join(FOLDS_FILE));
    [Some(here), parent].into_iter().flatten().find(|p| p.is_file())
}

/// Reads one trial file; the trial is named after the file and gets `fold`.
pub fn read_trial_csv(path: &Path, fold: usize) -> Result<Trial, DataError> {
    let text = read_text(path)?;
    let mut rows = lines(path, &text);
    rows.next().ok_or_else(|| DataError::Empty { file: path.to_path_buf() })?.header(&header())?;
    let mut trial = Trial { name: file_name(path), fold, ..Trial::default() };
    let mut previous_t: Option<f32> = None;
    for line in rows {
        let fields: [&str; COLUMNS] = line.exact_fields()?;
        let t = line.number(0, fields[0])?;
        if let Some(prev) = previous_t.filter(|&p| t != p + 1.0) {
            return Err(DataError::FrameGap {
                file: path.to_path_buf(),
                line: line.line,
                expected: prev + 1.0,
                found: t,
            });
        }
        previous_t = Some(t);
        let mut frame: Frame = [0.0; FEATURES];
        line.numbers(1, &fields[1..=FEATURES], &mut frame)?;
        let mut ee = [0.0; 3];
        line.numbers(1 + FEATURES, &fields[1 + FEATURES..COLUMNS - 1], &mut ee)?;
        let label = line.label(COLUMNS - 1, fields[COLUMNS - 1], |v| (v == 0.0 || v == 1.0).then_some(v as u8))?;
        trial.frames.push(frame);
        trial.end_effector.push(ee);
        trial.intention.push(label);
    }
    if trial.is_empty() {
        return Err(DataError::Empty { file: path.to_path_buf() });
    }
    Ok(trial)
}

/// Writes one trial in this layout. Values use Rust's shortest round-trip formatting, so
/// [`read_trial_csv`] gives back the same bits.
pub fn write_trial_csv(path: &Path, trial: &Trial) -> Result<(), DataError> {
    let write = || -> std::io::Result<()> {
        let mut out = BufWriter::new(std::fs::File::create(path)?);
        writeln!(out, "{}", header().join(","))?;
        let rows = trial.frames.iter().zip(&trial.end_effector).zip(&trial.intention);
        for (t, ((frame, ee), label)) in rows.enumerate() {
            write!(out, "{t}")?;
            for v in frame.iter().chain(ee) {
                write!(out, ",{v}")?;
            }
            writeln!(out, ",{label}")?;
        }
        out.flush()
    };
    write().map_err(|e| io_error(path, e))
}

/// Writes every trial of `dataset` into `dir` (created if needed) plus `dir/folds.csv`.
/// A trial's file name is its name with path separators replaced by `_`, ending in `.csv`.
/// Returns the folds file's path; `read_csv_dir(dir, Some(&it))` reads the same dataset back
/// (with the sanitized names).
pub fn write_csv_dir(dir: &Path, dataset: &Dataset) -> Result<PathBuf, DataError> {
    std::fs::create_dir_all(dir).map_err(|e| io_error(dir, e))?;
    let mut folds = String::from("file,fold\n");
    for trial in &dataset.trials {
        let mut name = trial.name.replace(['/', '\\'], "_");
        if !name.ends_with(".csv") {
            name.push_str(".csv");
        }
        write_trial_csv(&dir.join(&name), trial)?;
        folds.push_str(&format!("{name},{}\n", trial.fold));
    }
    let folds_file = dir.join(FOLDS_FILE);
    std::fs::write(&folds_file, folds).map_err(|e| io_error(&folds_file, e))?;
    Ok(folds_file)
}

/// Reads a folds file (`file,fold` header, one row per trial file name).
fn read_folds(path: &Path) -> Result<HashMap<String, usize>, DataError> {
    let text = read_text(path)?;
    let mut rows = lines(path, &text);
    rows.next().ok_or_else(|| DataError::Empty { file: path.to_path_buf() })?.header(&["file", "fold"])?;
    let mut map = HashMap::new();
    for line in rows {
        let [name, fold] = line.exact_fields()?;
        let fold = line.integer(1, fold)?;
        if map.insert(name.to_owned(), fold).is_some() {
            return Err(DataError::DuplicateFoldEntry {
                file: path.to_path_buf(),
                line: line.line,
                name: name.to_owned(),
            });
        }
    }
    Ok(map)
}

fn file_name(path: &Path) -> String {
    path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

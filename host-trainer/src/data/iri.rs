//! The authors' IRI layout: `<root>/S<k>/<scenario>/*.txt`, one trial per file.
//!
//! Scenarios are `straight`, `one_obstacle` and `multiple_obstacles` (every sub-folder of a
//! subject folder is read as a scenario). Each line is one frame of 137 comma-separated numbers:
//!
//! | columns | content |
//! |---|---|
//! | 0..=131 | 33 MediaPipe landmarks × (x, y, z, visibility) |
//! | 132..=134 | robot end effector x, y, z |
//! | 135 | phase (not used) |
//! | 136 | intention, raw 1..=4: {1, 4} → 0 collaborative, {2, 3} → 1 non-collaborative |
//!
//! The 9 joints are landmarks 0 (nose), 11/12 (shoulders), 13/14 (elbows), 15/16 (wrists) and
//! 23/24 (hips), left before right. Values are taken as they are (no unit or frame change); only
//! the columns used are parsed. Lines with another number of fields are skipped and counted in
//! [`IriReport::skipped_lines`]; blank lines are ignored. Subject folders `S<k>` are sorted by
//! `k` and numbered from 0: that number is the trial's fold ([`IriReport::subjects`] maps back).

use std::path::{Path, PathBuf};

use intentmotion_core::dims::{FEATURES, Frame, JOINTS};

use super::{DataError, Dataset, Trial, lines, read_text, sorted_entries};

/// Fields per line.
pub const COLUMNS: usize = 137;
/// First column (x) of each of the 9 joints, in [`intentmotion_core::dims::JOINT_NAMES`] order.
pub const JOINT_COLUMNS: [usize; JOINTS] = [0, 44, 48, 52, 56, 60, 64, 92, 96];
/// First column (x) of the robot end effector.
pub const END_EFFECTOR_COLUMN: usize = 132;
/// The raw intention column.
pub const INTENTION_COLUMN: usize = 136;

/// What [`read_iri_dir`] found besides the trials.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct IriReport {
    /// Subject folder names; index = the fold of that subject's trials.
    pub subjects: Vec<String>,
    /// Scenario folder names found, sorted, without repeats.
    pub scenarios: Vec<String>,
    /// Trial files read.
    pub files: usize,
    /// Lines skipped because they did not have [`COLUMNS`] fields.
    pub skipped_lines: usize,
}

/// Reads every trial below `root`. Entries of `root` that are not `S<number>` folders, and files
/// not ending in `.txt`, are ignored.
pub fn read_iri_dir(root: &Path) -> Result<(Dataset, IriReport), DataError> {
    let mut subjects: Vec<(u64, PathBuf)> = sorted_entries(root)?
        .into_iter()
        .filter(|p| p.is_dir())
        .filter_map(|p| {
            let k = p.file_name()?.to_str()?.strip_prefix('S')?.parse().ok()?;
            Some((k, p))
        })
        .collect();
    subjects.sort();
    let mut report = IriReport::default();
    let mut dataset = Dataset::default();
    for (fold, (_, subject)) in subjects.iter().enumerate() {
        report.subjects.push(display_name(subject, root));
        for scenario in sorted_entries(subject)?.into_iter().filter(|p| p.is_dir()) {
            report.scenarios.push(display_name(&scenario, subject));
            for file in sorted_entries(&scenario)? {
                if file.is_file() && file.extension().is_some_and(|e| e == "txt") {
                    let (trial, skipped) = read_trial_iri(&file, root, fold)?;
                    report.files += 1;
                    report.skipped_lines += skipped;
                    dataset.trials.push(trial);
                }
            }
        }
    }
    report.scenarios.sort();
    report.scenarios.dedup();
    if dataset.trials.is_empty() {
        return Err(DataError::NoTrials { dir: root.to_path_buf() });
    }
    Ok((dataset, report))
}

/// Reads one trial file; returns the trial (named by its path below `root`) and the number of
/// skipped lines.
pub fn read_trial_iri(path: &Path, root: &Path, fold: usize) -> Result<(Trial, usize), DataError> {
    let text = read_text(path)?;
    let mut trial = Trial { name: display_name(path, root), fold, ..Trial::default() };
    let mut skipped = 0;
    for line in lines(path, &text) {
        let Ok(fields) = line.fields::<COLUMNS>() else {
            skipped += 1;
            continue;
        };
        let mut frame: Frame = [0.0; FEATURES];
        for (xyz, &column) in frame.chunks_exact_mut(3).zip(&JOINT_COLUMNS) {
            line.numbers(column, &fields[column..column + 3], xyz)?;
        }
        let mut ee = [0.0; 3];
        line.numbers(END_EFFECTOR_COLUMN, &fields[END_EFFECTOR_COLUMN..END_EFFECTOR_COLUMN + 3], &mut ee)?;
        let label = line.label(INTENTION_COLUMN, fields[INTENTION_COLUMN], |raw| match raw {
            1.0 | 4.0 => Some(0),
            2.0 | 3.0 => Some(1),
            _ => None,
        })?;
        trial.frames.push(frame);
        trial.end_effector.push(ee);
        trial.intention.push(label);
    }
    if trial.is_empty() {
        return Err(DataError::Empty { file: path.to_path_buf() });
    }
    Ok((trial, skipped))
}

/// `path` relative to `base`, with `/` separators (the full path if it is not below `base`).
fn display_name(path: &Path, base: &Path) -> String {
    let rel = path.strip_prefix(base).unwrap_or(path);
    rel.components().map(|c| c.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/")
}

//! Trial data: readers for the two on-disk layouts, the synthetic generator, and windowing.
//!
//! Every source produces the same [`Dataset`] of [`Trial`]s: per frame the 9 upper-body joints
//! (`[3 * joint + axis]`, metres, see [`intentmotion_core::dims::JOINT_NAMES`]), the end effector
//! the person interacts with, and the intention label (0 collaborative, 1 non-collaborative).
//!
//! - [`csv`]: the generic layout (`t`, 27 joint columns, `ree_x..z`, `intention`; one file per
//!   trial, `folds.csv` mapping file to fold), e.g. `shared/datasets/dhd-handover/{giver,receiver}`.
//! - [`iri`]: the authors' layout, `<root>/S<k>/<scenario>/*.txt` with 137 values per line.
//! - [`synthetic`]: seeded walk-up-and-reach / stop-short / walk-past trials, the default dataset.
//! - [`windows`](mod@windows): cuts trials into contiguous (input, target) windows with a per-window label.
//!
//! All readers report problems through the one [`DataError`], which names the file and, where it
//! applies, the 1-based line and column.

pub mod csv;
pub mod iri;
pub mod synthetic;
pub mod windows;

use std::fmt;
use std::path::{Path, PathBuf};

use intentmotion_core::dims::Frame;

pub use self::csv::{read_csv_dir, read_trial_csv, write_csv_dir, write_trial_csv};
pub use self::iri::{IriReport, read_iri_dir};
pub use self::synthetic::{SyntheticConfig, generate};
pub use self::windows::{Batch, WindowSpec, Windows, windows};

/// One recorded (or generated) trial: equally long per-frame sequences at 30 Hz.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trial {
    /// Where the trial came from: the file name (CSV layout), the path below the root
    /// (IRI layout, e.g. `S1/straight/take_03.txt`) or a generated name.
    pub name: String,
    /// Fold (CSV layout, synthetic) or subject index (IRI layout) used for cross-validation.
    pub fold: usize,
    /// The 9 joints per frame, `[3 * joint + axis]`, metres.
    pub frames: Vec<Frame>,
    /// End effector position per frame, metres.
    pub end_effector: Vec<[f32; 3]>,
    /// Intention per frame: 0 collaborative, 1 non-collaborative.
    pub intention: Vec<u8>,
}

impl Trial {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// True if the trial has no frames.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }
}

/// A set of trials, each tagged with its fold.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Dataset {
    /// The trials, in a deterministic order (sorted file names for the readers).
    pub trials: Vec<Trial>,
}

impl Dataset {
    /// The distinct fold indices present, ascending.
    pub fn folds(&self) -> Vec<usize> {
        let mut folds: Vec<usize> = self.trials.iter().map(|t| t.fold).collect();
        folds.sort_unstable();
        folds.dedup();
        folds
    }

    /// Total number of frames over all trials.
    pub fn frames(&self) -> usize {
        self.trials.iter().map(Trial::len).sum()
    }

    /// Frames per intention label, `[label 0, label 1]`.
    pub fn frame_class_counts(&self) -> [usize; 2] {
        let ones: usize = self.trials.iter().map(|t| t.intention.iter().filter(|&&l| l == 1).count()).sum();
        [self.frames() - ones, ones]
    }

    /// Splits into `(train, test)`: the test set is every trial of `test_fold`, the training set
    /// all others. Consumes the dataset (clone first to keep it); trial order is kept.
    ///
    /// Fails with [`DataError::EmptyFold`] if either side would be empty.
    pub fn split(self, test_fold: usize) -> Result<(Dataset, Dataset), DataError> {
        let (test, train): (Vec<Trial>, Vec<Trial>) = self.trials.into_iter().partition(|t| t.fold == test_fold);
        if test.is_empty() {
            return Err(DataError::EmptyFold { fold: test_fold, side: "test" });
        }
        if train.is_empty() {
            return Err(DataError::EmptyFold { fold: test_fold, side: "training" });
        }
        Ok((Dataset { trials: train }, Dataset { trials: test }))
    }
}

/// Everything that can go wrong reading trial data. Lines and columns are 1-based.
#[derive(Debug)]
#[non_exhaustive]
pub enum DataError {
    /// A file or directory could not be read or written.
    Io {
        /// The file or directory.
        file: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A file has no data rows.
    Empty {
        /// The file.
        file: PathBuf,
    },
    /// A header column has an unexpected name.
    BadHeader {
        /// The file.
        file: PathBuf,
        /// The header line (the first non-blank line).
        line: usize,
        /// Column of the unexpected name.
        column: usize,
        /// The name the layout requires there.
        expected: String,
        /// The name found.
        found: String,
    },
    /// A line has the wrong number of comma-separated fields.
    WrongColumnCount {
        /// The file.
        file: PathBuf,
        /// The line.
        line: usize,
        /// Fields the layout requires.
        expected: usize,
        /// Fields found.
        found: usize,
    },
    /// A field is not a number.
    NotANumber {
        /// The file.
        file: PathBuf,
        /// The line.
        line: usize,
        /// The column.
        column: usize,
        /// The field's text.
        text: String,
    },
    /// A field is NaN or infinite (or overflows `f32`).
    NonFinite {
        /// The file.
        file: PathBuf,
        /// The line.
        line: usize,
        /// The column.
        column: usize,
        /// The field's text.
        text: String,
    },
    /// An intention field holds a value outside the layout's label set.
    BadIntention {
        /// The file.
        file: PathBuf,
        /// The line.
        line: usize,
        /// The column.
        column: usize,
        /// The field's text.
        text: String,
    },
    /// The frame index column `t` does not count up by one.
    FrameGap {
        /// The file.
        file: PathBuf,
        /// The line.
        line: usize,
        /// The frame index expected (previous + 1).
        expected: f32,
        /// The frame index found.
        found: f32,
    },
    /// A trial file has no entry in the folds file.
    UnknownFold {
        /// The trial file.
        file: PathBuf,
        /// The folds file that lacks it.
        folds: PathBuf,
    },
    /// The folds file lists a trial twice.
    DuplicateFoldEntry {
        /// The folds file.
        file: PathBuf,
        /// The line of the second entry.
        line: usize,
        /// The trial file name listed twice.
        name: String,
    },
    /// A directory holds no trials.
    NoTrials {
        /// The directory.
        dir: PathBuf,
    },
    /// A train/test split would leave one side empty.
    EmptyFold {
        /// The requested test fold.
        fold: usize,
        /// `"test"` or `"training"`.
        side: &'static str,
    },
}

impl fmt::Display for DataError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { file, source } => write!(f, "{}: {source}", file.display()),
            Self::Empty { file } => write!(f, "{}: no data rows", file.display()),
            Self::BadHeader { file, line, column, expected, found } => {
                write!(f, "{}:{line}:{column}: header column is `{found}`, expected `{expected}`", file.display())
            }
            Self::WrongColumnCount { file, line, expected, found } => {
                write!(f, "{}:{line}: {found} comma-separated fields, expected {expected}", file.display())
            }
            Self::NotANumber { file, line, column, text } => {
                write!(f, "{}:{line}:{column}: `{text}` is not a number", file.display())
            }
            Self::NonFinite { file, line, column, text } => {
                write!(f, "{}:{line}:{column}: `{text}` is not finite", file.display())
            }
            Self::BadIntention { file, line, column, text } => {
                write!(f, "{}:{line}:{column}: `{text}` is not a valid intention label", file.display())
            }
            Self::FrameGap { file, line, expected, found } => write!(
                f,
                "{}:{line}:1: frame index {found}, expected {expected} (frames must be consecutive)",
                file.display()
            ),
            Self::UnknownFold { file, folds } => {
                write!(f, "{}: no entry in folds file {}", file.display(), folds.display())
            }
            Self::DuplicateFoldEntry { file, line, name } => {
                write!(f, "{}:{line}: `{name}` is listed a second time", file.display())
            }
            Self::NoTrials { dir } => write!(f, "{}: no trial files found", dir.display()),
            Self::EmptyFold { fold, side } => {
                write!(f, "test fold {fold} leaves the {side} set empty")
            }
        }
    }
}

impl std::error::Error for DataError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// A line of a text file, for parsing fields and naming the place of an error.
#[derive(Clone, Copy)]
pub(crate) struct Line<'a> {
    /// The file.
    pub file: &'a Path,
    /// 1-based line number.
    pub line: usize,
    /// The line's text (without the line break).
    pub text: &'a str,
}

impl<'a> Line<'a> {
    /// Splits the line into exactly `N` comma-separated, trimmed fields, or returns the count.
    pub fn fields<const N: usize>(self) -> Result<[&'a str; N], usize> {
        let mut out = [""; N];
        let mut found = 0;
        for field in self.text.split(',') {
            if let Some(slot) = out.get_mut(found) {
                *slot = field.trim();
            }
            found += 1;
        }
        if found == N { Ok(out) } else { Err(found) }
    }

    /// Like [`Line::fields`], with a wrong count reported as [`DataError::WrongColumnCount`].
    pub fn exact_fields<const N: usize>(self) -> Result<[&'a str; N], DataError> {
        self.fields().map_err(|found| DataError::WrongColumnCount {
            file: self.file.to_path_buf(),
            line: self.line,
            expected: N,
            found,
        })
    }

    /// Parses the field at 0-based index `index` as a finite `f32`.
    pub fn number(self, index: usize, text: &str) -> Result<f32, DataError> {
        let value: f32 = text.parse().map_err(|_| self.error(index, text, Kind::NotANumber))?;
        if value.is_finite() { Ok(value) } else { Err(self.error(index, text, Kind::NonFinite)) }
    }

    /// Parses consecutive fields as finite `f32`s into `out`; `first` is the 0-based index of
    /// `fields[0]` in the line (for error columns).
    pub fn numbers(self, first: usize, fields: &[&str], out: &mut [f32]) -> Result<(), DataError> {
        for (k, (slot, text)) in out.iter_mut().zip(fields).enumerate() {
            *slot = self.number(first + k, text)?;
        }
        Ok(())
    }

    /// Parses an intention field (a number) and maps it to a label with `map`.
    pub fn label(self, index: usize, text: &str, map: fn(f32) -> Option<u8>) -> Result<u8, DataError> {
        let raw = self.number(index, text)?;
        map(raw).ok_or_else(|| self.error(index, text, Kind::BadIntention))
    }

    /// Parses a field as a non-negative integer.
    pub fn integer(self, index: usize, text: &str) -> Result<usize, DataError> {
        text.parse().map_err(|_| self.error(index, text, Kind::NotANumber))
    }

    /// Checks that the line is the header `expected`, column by column.
    pub fn header<S: AsRef<str>>(self, expected: &[S]) -> Result<(), DataError> {
        let found: Vec<&str> = self.text.split(',').map(str::trim).collect();
        for (column, (want, have)) in expected.iter().zip(&found).enumerate() {
            if want.as_ref() != *have {
                return Err(DataError::BadHeader {
                    file: self.file.to_path_buf(),
                    line: self.line,
                    column: column + 1,
                    expected: want.as_ref().to_owned(),
                    found: (*have).to_owned(),
                });
            }
        }
        if found.len() == expected.len() {
            Ok(())
        } else {
            Err(DataError::WrongColumnCount {
                file: self.file.to_path_buf(),
                line: self.line,
                expected: expected.len(),
                found: found.len(),
            })
        }
    }

    fn error(self, index: usize, text: &str, kind: Kind) -> DataError {
        let (file, line, column, text) = (self.file.to_path_buf(), self.line, index + 1, text.to_owned());
        match kind {
            Kind::NotANumber => DataError::NotANumber { file, line, column, text },
            Kind::NonFinite => DataError::NonFinite { file, line, column, text },
            Kind::BadIntention => DataError::BadIntention { file, line, column, text },
        }
    }
}

enum Kind {
    NotANumber,
    NonFinite,
    BadIntention,
}

/// The non-blank lines of `text` with their 1-based numbers (a leading UTF-8 BOM is dropped).
pub(crate) fn lines<'a>(file: &'a Path, text: &'a str) -> impl Iterator<Item = Line<'a>> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()).map(move |(i, l)| Line {
        file,
        line: i + 1,
        text: l,
    })
}

/// Reads a whole file as UTF-8, naming the file on failure.
pub(crate) fn read_text(file: &Path) -> Result<String, DataError> {
    std::fs::read_to_string(file).map_err(|source| io_error(file, source))
}

/// Wraps an I/O error with its path.
pub(crate) fn io_error(file: &Path, source: std::io::Error) -> DataError {
    DataError::Io { file: file.to_path_buf(), source }
}

/// The entries of `dir` (files and folders), sorted by file name.
pub(crate) fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>, DataError> {
    let mut paths = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| io_error(dir, e))? {
        paths.push(entry.map_err(|e| io_error(dir, e))?.path());
    }
    paths.sort();
    Ok(paths)
}

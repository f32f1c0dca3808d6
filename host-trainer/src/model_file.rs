//! Loading weight files and input windows for the CLI and the tests.

use std::fmt;
use std::path::{Path, PathBuf};

use intentmotion_core::format::{self, FormatError, Storage};
use intentmotion_core::{ClassifierWeights, Element, FEATURES, FRAMES_IN, PredictorWeights, Window, WindowError};

/// Why a weight file or a window CSV could not be loaded.
#[derive(Debug)]
pub enum LoadError {
    /// The file could not be read.
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        error: std::io::Error,
    },
    /// The weight file is invalid or of the wrong kind.
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        error: FormatError,
    },
    /// The window CSV is malformed or not a valid model input.
    Window {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        error: WindowCsvError,
    },
}

/// Why window CSV text is not a model input.
#[derive(Debug, PartialEq)]
pub enum WindowCsvError {
    /// A malformed row, or the wrong number of rows.
    Line {
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The values parse but are not a valid window.
    Invalid(WindowError),
}

impl fmt::Display for WindowCsvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Line { line, message } => write!(f, "line {line}: {message}"),
            Self::Invalid(error) => error.fmt(f),
        }
    }
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, error } => write!(f, "{}: {error}", path.display()),
            Self::Format { path, error } => write!(f, "{}: {error}", path.display()),
            Self::Window { path, error } => write!(f, "{}: {error}", path.display()),
        }
    }
}

impl std::error::Error for LoadError {}

fn read(path: &Path) -> Result<Vec<u8>, LoadError> {
    std::fs::read(path).map_err(|error| LoadError::Io { path: path.to_path_buf(), error })
}

/// Reads a predictor weight file (f32 storage).
///
/// # Errors
/// I/O, or any [`FormatError`] (a classifier file is `WrongKind`).
pub fn load_predictor(path: &Path) -> Result<Box<PredictorWeights<f32>>, LoadError> {
    parse_predictor(path, &read(path)?)
}

/// The predictor in `bytes`, read from `path`, in the tables of element type `E`.
fn parse_predictor<E: Element>(path: &Path, bytes: &[u8]) -> Result<Box<PredictorWeights<E>>, LoadError> {
    let mut weights = Box::new(PredictorWeights::zeroed(true));
    format::read_predictor(bytes, &mut weights)
        .map_err(|error| LoadError::Format { path: path.to_path_buf(), error })?;
    Ok(weights)
}

/// Reads a classifier weight file (f32 storage).
///
/// # Errors
/// I/O, or any [`FormatError`] (a predictor file is `WrongKind`).
pub fn load_classifier(path: &Path) -> Result<Box<ClassifierWeights<f32>>, LoadError> {
    parse_classifier(path, &read(path)?)
}

/// The classifier in `bytes`, read from `path`, in the tables of element type `E`.
fn parse_classifier<E: Element>(path: &Path, bytes: &[u8]) -> Result<Box<ClassifierWeights<E>>, LoadError> {
    let mut weights = Box::new(ClassifierWeights::zeroed());
    format::read_classifier(bytes, &mut weights)
        .map_err(|error| LoadError::Format { path: path.to_path_buf(), error })?;
    Ok(weights)
}

/// What produced the weight file at `path`: its note (empty for a file without one).
///
/// # Errors
/// I/O, or a header [`FormatError`].
pub fn read_note(path: &Path) -> Result<String, LoadError> {
    let bytes = read(path)?;
    let note = format::read_note(&bytes).map_err(|error| LoadError::Format { path: path.to_path_buf(), error })?;
    Ok(note.to_string())
}

/// Whether the weight file in `bytes` (read from `path`) stores f32 tables.
fn stores_f32(path: &Path, bytes: &[u8]) -> Result<bool, LoadError> {
    let header = format::read_header(bytes).map_err(|error| LoadError::Format { path: path.to_path_buf(), error })?;
    Ok(header.storage == Storage::F32)
}

/// Reads a predictor weight file into int8 tables as `INTENTMOTION_WEIGHT_STORAGE=int8` builds
/// them for the firmware: an f32 file quantized, an int8 file (`export --int8`) as it is.
///
/// # Errors
/// I/O, or any [`FormatError`].
pub fn load_predictor_int8(path: &Path) -> Result<Box<PredictorWeights<i8>>, LoadError> {
    let bytes = read(path)?;
    if stores_f32(path, &bytes)? {
        return Ok(Box::new(parse_predictor::<f32>(path, &bytes)?.quantize()));
    }
    parse_predictor(path, &bytes)
}

/// Reads a classifier weight file into int8 tables as [`load_predictor_int8`] does a predictor.
///
/// # Errors
/// I/O, or any [`FormatError`].
pub fn load_classifier_int8(path: &Path) -> Result<Box<ClassifierWeights<i8>>, LoadError> {
    let bytes = read(path)?;
    if stores_f32(path, &bytes)? {
        return Ok(Box::new(parse_classifier::<f32>(path, &bytes)?.quantize()));
    }
    parse_classifier(path, &bytes)
}

/// A window read from CSV, with the end effector of each frame if the rows carried it.
#[derive(Clone, Debug, PartialEq)]
pub struct WindowCsv {
    /// The 50 frames.
    pub window: Window,
    /// `[50][3]`: the end effector in each frame (rows of 30 values), oldest first.
    pub end_effector_path: Option<[[f32; 3]; FRAMES_IN]>,
}

/// Reads a window CSV: 50 rows of 27 comma-separated numbers, oldest first, or of 30 (the 27
/// and the end effector in that frame, x,y,z: the path a classifier of the gripper's path
/// reads); an optional first row that does not parse as numbers is a header and is skipped;
/// blank lines are ignored.
///
/// # Errors
/// The line and problem of the first malformed row, a wrong row count, or a [`WindowError`].
pub fn load_window(path: &Path) -> Result<WindowCsv, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|error| LoadError::Io { path: path.to_path_buf(), error })?;
    parse_window(&text).map_err(|error| LoadError::Window { path: path.to_path_buf(), error })
}

/// Parses window CSV text (see [`load_window`]).
///
/// # Errors
/// The first malformed line, rows of another width than the first's, a wrong row count, or an
/// invalid window.
pub fn parse_window(text: &str) -> Result<WindowCsv, WindowCsvError> {
    let line_error = |line: usize, message: String| WindowCsvError::Line { line, message };
    let mut values = Vec::with_capacity(FRAMES_IN * FEATURES);
    let mut path = Vec::with_capacity(FRAMES_IN);
    let mut width = None;
    let mut rows = 0;
    for (index, line) in text.lines().enumerate() {
        let number = index + 1;
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let parsed: Result<Vec<f32>, _> = fields.iter().map(|f| f.parse::<f32>()).collect();
        let row = match parsed {
            Ok(row) => row,
            Err(_) if index == 0 => continue, // a header row
            Err(_) => {
                let (column, bad) =
                    fields.iter().enumerate().find(|(_, f)| f.parse::<f32>().is_err()).unwrap_or((0, &""));
                return Err(line_error(number, format!("column {}: {bad:?} is not a number", column + 1)));
            }
        };
        let first = width.is_none();
        let expected = *width.get_or_insert(if row.len() == FEATURES + 3 { FEATURES + 3 } else { FEATURES });
        if row.len() != expected {
            let why = if first {
                format!(" (or {} with the end effector)", FEATURES + 3)
            } else {
                ", as the first row".into()
            };
            return Err(line_error(number, format!("expected {expected} values{why}, found {}", row.len())));
        }
        if let Some(column) = row.iter().position(|v| !v.is_finite()) {
            return Err(line_error(number, format!("column {}: value is not finite", column + 1)));
        }
        rows += 1;
        if rows > FRAMES_IN {
            return Err(line_error(number, format!("more than {FRAMES_IN} rows")));
        }
        values.extend_from_slice(&row[..FEATURES]);
        if let [x, y, z] = row[FEATURES..] {
            path.push([x, y, z]);
        }
    }
    if rows != FRAMES_IN {
        return Err(line_error(text.lines().count(), format!("expected {FRAMES_IN} rows, found {rows}")));
    }
    let window = Window::from_flat(&values).map_err(WindowCsvError::Invalid)?;
    Ok(WindowCsv { window, end_effector_path: path.try_into().ok() })
}

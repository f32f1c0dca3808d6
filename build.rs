//! Turns weight files from a training run into `static` Rust weight tables.
//!
//! | variable | default | meaning |
//! |---|---|---|
//! | `INTENTMOTION_PREDICTOR_WEIGHTS` | `weights/predictor.imw` | predictor weight file |
//! | `INTENTMOTION_CLASSIFIER_WEIGHTS` | `weights/classifier.imw` | classifier weight file |
//! | `INTENTMOTION_WEIGHT_STORAGE` | `f32` | `f32`, or `int8` (per-channel; f32 files are quantized here) |
//!
//! Relative paths are taken from this crate's directory. The files are parsed by
//! `intentmotion_core::format` (the only parser), quantized by `intentmotion_core::quantize`
//! when asked, and written to `$OUT_DIR/weights.rs` by `intentmotion_core::codegen`.

use std::env;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use intentmotion_core::format::{self, FormatError, Storage};
use intentmotion_core::{ClassifierWeights, Element, PredictorWeights, codegen};

const KRATE: &str = "intentmotion_core";

fn main() {
    if let Err(message) = run() {
        eprintln!("error: {message}");
        std::process::exit(1);
    }
}

/// One weight file: its path and bytes.
struct WeightFile {
    path: PathBuf,
    bytes: Vec<u8>,
}

impl WeightFile {
    fn open(variable: &str, default: &str) -> Result<Self, String> {
        println!("cargo:rerun-if-env-changed={variable}");
        let path = env::var_os(variable).map_or_else(|| PathBuf::from(default), PathBuf::from);
        let path = if path.is_relative() { Path::new(env!("CARGO_MANIFEST_DIR")).join(path) } else { path };
        println!("cargo:rerun-if-changed={}", path.display());
        let bytes = fs::read(&path).map_err(|e| format!("cannot read weight file {}: {e}", path.display()))?;
        Ok(Self { path, bytes })
    }

    fn error(&self, error: FormatError) -> String {
        format!("{}: {error}", self.path.display())
    }

    fn header(&self) -> Result<format::Header, String> {
        format::read_header(&self.bytes).map_err(|e| self.error(e))
    }

    fn predictor<E: Element>(&self) -> Result<Box<PredictorWeights<E>>, String> {
        let mut weights = Box::new(PredictorWeights::zeroed(true));
        format::read_predictor(&self.bytes, &mut weights).map_err(|e| self.error(e))?;
        Ok(weights)
    }

    fn classifier<E: Element>(&self) -> Result<Box<ClassifierWeights<E>>, String> {
        let mut weights = Box::new(ClassifierWeights::zeroed());
        format::read_classifier(&self.bytes, &mut weights).map_err(|e| self.error(e))?;
        Ok(weights)
    }
}

fn run() -> Result<(), String> {
    let predictor = WeightFile::open("INTENTMOTION_PREDICTOR_WEIGHTS", "weights/predictor.imw")?;
    let classifier = WeightFile::open("INTENTMOTION_CLASSIFIER_WEIGHTS", "weights/classifier.imw")?;
    println!("cargo:rerun-if-env-changed=INTENTMOTION_WEIGHT_STORAGE");
    let storage = env::var("INTENTMOTION_WEIGHT_STORAGE").unwrap_or_else(|_| "f32".into());
    let src = match storage.as_str() {
        "f32" => tables::<f32>(&predictor, &classifier, &*predictor.predictor()?, &*classifier.classifier()?)?,
        "int8" => {
            // An f32 file is quantized here; an int8 file (e.g. from `intentmotion export --int8`) is used as is.
            let p = match predictor.header()?.storage {
                Storage::F32 => Box::new(predictor.predictor::<f32>()?.quantize()),
                Storage::Int8 => predictor.predictor::<i8>()?,
            };
            let c = match classifier.header()?.storage {
                Storage::F32 => Box::new(classifier.classifier::<f32>()?.quantize()),
                Storage::Int8 => classifier.classifier::<i8>()?,
            };
            tables::<i8>(&predictor, &classifier, &p, &c)?
        }
        other => return Err(format!("INTENTMOTION_WEIGHT_STORAGE must be f32 or int8, not {other:?}")),
    };
    let out = PathBuf::from(env::var_os("OUT_DIR").ok_or("OUT_DIR not set")?).join("weights.rs");
    fs::write(&out, src).map_err(|e| format!("cannot write {}: {e}", out.display()))
}

/// The generated module: storage type, provenance constants and the two tables.
fn tables<E: Element>(
    predictor_file: &WeightFile,
    classifier_file: &WeightFile,
    predictor: &PredictorWeights<E>,
    classifier: &ClassifierWeights<E>,
) -> Result<String, String> {
    let fmt_error = |_| "formatting the weight tables failed".to_string();
    let mut src = String::new();
    let storage = if E::STORAGE == Storage::F32 { "f32" } else { "i8" };
    writeln!(src, "/// Element storage of the generated tables.\npub type Storage = {storage};").map_err(fmt_error)?;
    writeln!(
        src,
        "/// The weight file the predictor tables were generated from.\npub const PREDICTOR_SOURCE: &str = {:?};",
        predictor_file.path.display().to_string()
    )
    .map_err(fmt_error)?;
    writeln!(
        src,
        "/// The weight file the classifier tables were generated from.\npub const CLASSIFIER_SOURCE: &str = {:?};",
        classifier_file.path.display().to_string()
    )
    .map_err(fmt_error)?;
    for (name, file) in [("PREDICTOR", predictor_file), ("CLASSIFIER", classifier_file)] {
        writeln!(
            src,
            "/// CRC-32 of the payload of {file:?}.\npub const {name}_CRC32: u32 = {:#010x};",
            file.header()?.checksum,
            file = file.path.display().to_string()
        )
        .map_err(fmt_error)?;
    }
    src.push_str("/// The predictor, in flash.\npub static PREDICTOR: intentmotion_core::PredictorWeights<Storage> = ");
    codegen::write_predictor(&mut src, KRATE, predictor).map_err(fmt_error)?;
    src.push_str(";\n/// The intention classifier, in flash.\n");
    src.push_str("pub static CLASSIFIER: intentmotion_core::ClassifierWeights<Storage> = ");
    codegen::write_classifier(&mut src, KRATE, classifier).map_err(fmt_error)?;
    src.push_str(";\n");
    Ok(src)
}

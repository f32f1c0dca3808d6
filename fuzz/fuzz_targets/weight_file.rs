//! The weight-file reader (`intentmotion_core::format`, the one parser that build.rs, the CLI and
//! host-trainer's `model_file` share): `read_header`, `read_predictor` and `read_classifier`, f32
//! and i8, on the raw input and on edited copies of valid files.
//!
//! Input byte 0 picks the mode:
//! - 0: the rest is the file, as is;
//! - 1: the same with the header's payload length and CRC made to match (reaches the payload
//!   checks from any mutation);
//! - 2: edits of a valid built-in file (byte 1 picks which of 6): a new length (bytes 2..6,
//!   cut or zero-padded), then 5-byte `(offset u32, xor u8)` edits; byte 0 bit 2 refreshes the
//!   length and CRC afterwards (so mode 5 = edits + refresh).
//!
//! Checked: no panic; every accepted file writes back to exactly the bytes read (so nothing was
//! accepted that the reader did not fully understand); the header agrees with the full reads.
//! Accepted weights then go through what the root `build.rs` does with them: `codegen` (the
//! `static` tables' source) and, for f32, `quantize` — whose int8 file must read back.

#![no_main]

use std::sync::{Mutex, OnceLock};

use intentmotion_core::format::{self, HEADER_LEN, Header, Storage};
use intentmotion_core::{ClassifierWeights, PredictorWeights, codegen};
use intentmotion_fuzz::{Seeds, install_seeds, random_classifier, random_predictor};
use libfuzzer_sys::fuzz_target;

/// Valid files: predictor with/without intention and classifier, f32 and int8 (two with a note).
fn bases() -> &'static [Vec<u8>; 6] {
    static BASES: OnceLock<[Vec<u8>; 6]> = OnceLock::new();
    BASES.get_or_init(|| {
        let p = random_predictor(1, true);
        let s = random_predictor(2, false);
        let c = random_classifier(3);
        [
            p.to_weight_file_with_note("fuzz base: predictor, seed 1"),
            s.to_weight_file(),
            c.to_weight_file(),
            p.quantize().to_weight_file_with_note("fuzz base: predictor, seed 1, int8"),
            s.quantize().to_weight_file(),
            c.quantize().to_weight_file(),
        ]
    })
}

fn seeds() -> Seeds {
    let mut seeds = Seeds::new();
    let names = ["predictor-f32", "simlpe-f32", "classifier-f32", "predictor-i8", "simlpe-i8", "classifier-i8"];
    for (name, file) in names.iter().zip(bases()) {
        seeds.push((format!("raw-{name}"), [&[0u8][..], file].concat()));
    }
    for (i, name) in names.iter().enumerate() {
        let len = bases()[i].len() as u32;
        seeds.push((format!("edit-{name}"), [&[2u8, i as u8][..], &len.to_le_bytes()].concat()));
        let cut = [&[5u8, i as u8][..], &(len - 7).to_le_bytes(), &100u32.to_le_bytes(), &[0x80]].concat();
        seeds.push((format!("edit-cut-{name}"), cut));
    }
    for name in ["predictor", "classifier"] {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../weights/").to_owned() + name + ".imw";
        if let Ok(bytes) = std::fs::read(&path) {
            seeds.push((format!("repo-{name}"), [&[0u8][..], &bytes].concat()));
        }
    }
    seeds.push(("header-only".into(), [&[1u8][..], &bases()[0][..HEADER_LEN]].concat()));
    seeds
}

/// Rewrites the header's payload length and CRC to match the payload.
fn refresh(file: &mut [u8]) {
    if file.len() < HEADER_LEN {
        return;
    }
    let payload_len = (file.len() - HEADER_LEN) as u32;
    let crc = format::crc32(&file[HEADER_LEN..]);
    file[24..28].copy_from_slice(&payload_len.to_le_bytes());
    file[28..32].copy_from_slice(&crc.to_le_bytes());
}

fn edited(data: &[u8]) -> Option<Vec<u8>> {
    let (&which, rest) = data.split_first()?;
    let base = &bases()[usize::from(which) % 6];
    let (len, edits) = rest.split_first_chunk::<4>()?;
    let len = u32::from_le_bytes(*len) as usize % (base.len() + 64);
    let mut file = base.clone();
    file.resize(len, 0);
    if !file.is_empty() {
        for edit in edits.chunks_exact(5) {
            let offset = u32::from_le_bytes([edit[0], edit[1], edit[2], edit[3]]) as usize % file.len();
            file[offset] ^= edit[4];
        }
    }
    Some(file)
}

struct Weights {
    pf: Box<PredictorWeights<f32>>,
    pq: Box<PredictorWeights<i8>>,
    cf: Box<ClassifierWeights<f32>>,
    cq: Box<ClassifierWeights<i8>>,
}

fn weights() -> &'static Mutex<Weights> {
    static WEIGHTS: OnceLock<Mutex<Weights>> = OnceLock::new();
    WEIGHTS.get_or_init(|| {
        Mutex::new(Weights {
            pf: Box::new(PredictorWeights::zeroed(true)),
            pq: Box::new(PredictorWeights::zeroed(true)),
            cf: Box::new(ClassifierWeights::zeroed()),
            cq: Box::new(ClassifierWeights::zeroed()),
        })
    })
}

/// Counts what the code generator writes, without keeping it.
struct Sink(usize);

impl std::fmt::Write for Sink {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        self.0 += s.len();
        Ok(())
    }
}

/// The root build.rs's steps on the weights read `i` accepted: tables as Rust source, and the
/// int8 quantization of f32 weights (whose weight file must be valid).
fn build_rs_side(
    i: usize,
    pf: &PredictorWeights<f32>,
    pq: &PredictorWeights<i8>,
    cf: &ClassifierWeights<f32>,
    cq: &ClassifierWeights<i8>,
) {
    let mut sink = Sink(0);
    let written = match i {
        0 => codegen::write_predictor(&mut sink, "intentmotion_core", pf),
        1 => codegen::write_predictor(&mut sink, "intentmotion_core", pq),
        2 => codegen::write_classifier(&mut sink, "intentmotion_core", cf),
        _ => codegen::write_classifier(&mut sink, "intentmotion_core", cq),
    };
    assert!(written.is_ok() && sink.0 > 0, "codegen failed");
    match i {
        0 => {
            let file = pf.quantize().to_weight_file();
            let mut back = Box::new(PredictorWeights::<i8>::zeroed(true));
            format::read_predictor(&file, &mut back).expect("a quantized predictor is a valid int8 file");
        }
        2 => {
            let file = cf.quantize().to_weight_file();
            let mut back = Box::new(ClassifierWeights::<i8>::zeroed());
            format::read_classifier(&file, &mut back).expect("a quantized classifier is a valid int8 file");
        }
        _ => {}
    }
}

fn check(file: &[u8]) {
    let header = format::read_header(file);
    let mut w = weights().lock().unwrap_or_else(|e| e.into_inner());
    let Weights { pf, pq, cf, cq } = &mut *w;
    let note = format::read_note(file).unwrap_or_default();
    let results = [
        format::read_predictor(file, pf).map(|h| (h, pf.to_weight_file_with_note(note))),
        format::read_predictor(file, pq).map(|h| (h, pq.to_weight_file_with_note(note))),
        format::read_classifier(file, cf).map(|h| (h, cf.to_weight_file_with_note(note))),
        format::read_classifier(file, cq).map(|h| (h, cq.to_weight_file_with_note(note))),
    ];
    let mut accepted = 0;
    for (i, result) in results.into_iter().enumerate() {
        let Ok((h, written)) = result else {
            continue;
        };
        accepted += 1;
        assert_eq!(Ok(h), header, "read {i} accepted what read_header rejects");
        let (want_storage, classifier) =
            [(Storage::F32, false), (Storage::Int8, false), (Storage::F32, true), (Storage::Int8, true)][i];
        assert_eq!(h.storage, want_storage);
        assert_eq!(h.kind.is_classifier(), classifier);
        // A file of an older version writes back as the current one: the same tensors.
        let tensors = |f: &[u8]| format::read_header(f).map(|h| f[h.tensors_start()..].to_vec());
        let same = if h.version == format::VERSION { written == file } else { tensors(&written) == tensors(file) };
        assert!(same, "read {i}: an accepted file does not write back to the same bytes");
        build_rs_side(i, pf, pq, cf, cq);
    }
    if let Ok(Header { .. }) = header {
        assert!(accepted <= 1, "one file, one model");
    }
}

fuzz_target!(init: install_seeds(seeds), |data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    match mode % 3 {
        0 => check(rest),
        1 => {
            let mut file = rest.to_vec();
            refresh(&mut file);
            check(&file);
        }
        _ => {
            if let Some(mut file) = edited(rest) {
                if mode & 4 != 0 {
                    refresh(&mut file);
                }
                check(&file);
            }
        }
    }
});

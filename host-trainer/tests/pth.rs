//! Tests of the `.pth` reader: the two shared IntentMotion checkpoints (feature `shared-data`)
//! and small torch-format archives built here, valid, damaged and hostile.

use std::collections::BTreeMap;
use std::io::{Cursor, Write};
use std::path::PathBuf;

use intentmotion_trainer::pth::{
    CheckpointKind, MAX_NESTING_OPS, PthError, StateDict, Tensor, detect_kind, parse_state_dict, read_state_dict,
};
use zip::write::SimpleFileOptions;

// ---------------------------------------------------------------- building torch archives

/// One `_rebuild_tensor_v2` record of a hand-assembled `data.pkl`.
struct Rec<'a> {
    name: &'a str,
    storage: &'a str,
    key: &'a str,
    numel: usize,
    offset: usize,
    shape: &'a [usize],
    stride: &'a [usize],
}

impl<'a> Rec<'a> {
    /// A contiguous float32 tensor filling storage `key`.
    fn new(name: &'a str, key: &'a str, shape: &'a [usize], stride: &'a [usize]) -> Self {
        let numel = shape.iter().product();
        Rec { name, storage: "FloatStorage", key, numel, offset: 0, shape, stride }
    }
}

fn global(p: &mut Vec<u8>, module: &str, name: &str) {
    p.push(b'c');
    p.extend_from_slice(format!("{module}\n{name}\n").as_bytes());
}

fn unicode(p: &mut Vec<u8>, s: &str) {
    p.push(b'X');
    p.extend_from_slice(&u32::try_from(s.len()).unwrap().to_le_bytes());
    p.extend_from_slice(s.as_bytes());
}

fn int(p: &mut Vec<u8>, v: usize) {
    match i32::try_from(v) {
        Ok(small) => {
            p.push(b'J');
            p.extend_from_slice(&small.to_le_bytes());
        }
        Err(_) => {
            p.extend_from_slice(&[0x8a, 8]); // LONG1 with 8 bytes
            p.extend_from_slice(&u64::try_from(v).unwrap().to_le_bytes());
        }
    }
}

fn int_tuple(p: &mut Vec<u8>, values: &[usize]) {
    p.push(b'(');
    values.iter().for_each(|&v| int(p, v));
    p.push(b't');
}

/// `torch.save(state_dict)` as pickle protocol 2, opcode by opcode (without memo opcodes).
fn state_dict_pickle(recs: &[Rec<'_>]) -> Vec<u8> {
    let mut p = vec![0x80, 2];
    global(&mut p, "collections", "OrderedDict");
    p.extend_from_slice(b")R(");
    for r in recs {
        unicode(&mut p, r.name);
        global(&mut p, "torch._utils", "_rebuild_tensor_v2");
        p.extend_from_slice(b"((");
        unicode(&mut p, "storage");
        global(&mut p, "torch", r.storage);
        unicode(&mut p, r.key);
        unicode(&mut p, "cpu");
        int(&mut p, r.numel);
        p.extend_from_slice(b"tQ");
        int(&mut p, r.offset);
        int_tuple(&mut p, r.shape);
        int_tuple(&mut p, r.stride);
        p.push(0x89); // requires_grad = False
        global(&mut p, "collections", "OrderedDict");
        p.extend_from_slice(b")RtR");
    }
    p.push(b'u');
    // The state dict's `_metadata` attribute, as torch writes it: BUILD with a state dict.
    p.push(b'}');
    unicode(&mut p, "_metadata");
    global(&mut p, "collections", "OrderedDict");
    p.extend_from_slice(b")Rsb.");
    p
}

/// A zip laid out like `torch.save`'s: `archive/data.pkl`, `archive/byteorder`, storages.
fn torch_zip(pickle: &[u8], storages: &[(&str, Vec<u8>)], byteorder: &str) -> Vec<u8> {
    let mut w = zip::ZipWriter::new(Cursor::new(Vec::new()));
    let opts = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    w.start_file("archive/data.pkl", opts).unwrap();
    w.write_all(pickle).unwrap();
    w.start_file("archive/byteorder", opts).unwrap();
    w.write_all(byteorder.as_bytes()).unwrap();
    for (key, bytes) in storages {
        w.start_file(format!("archive/data/{key}"), opts).unwrap();
        w.write_all(bytes).unwrap();
    }
    w.finish().unwrap().into_inner()
}

fn f32_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn ramp(n: usize) -> Vec<f32> {
    (0..n).map(|i| i as f32 * 0.5 - 3.0).collect()
}

/// Parses one tensor record with storage `0` holding `storage`.
fn parse_one(rec: Rec<'_>, storage: &[f32]) -> Result<StateDict, PthError> {
    parse_state_dict(&torch_zip(&state_dict_pickle(&[rec]), &[("0", f32_bytes(storage))], "little"))
}

/// A checkpoint with one (2, 27) tensor under a `module.` prefix.
fn tiny_checkpoint() -> Vec<u8> {
    let rec = Rec::new("module.motion_int.weight", "0", &[2, 27], &[27, 1]);
    torch_zip(&state_dict_pickle(&[rec]), &[("0", f32_bytes(&ramp(54)))], "little")
}

fn malformed_pickle(pickle: &[u8]) -> String {
    match parse_state_dict(&torch_zip(pickle, &[], "little")) {
        Err(PthError::Malformed(message)) => message,
        other => panic!("expected Malformed, got {other:?}"),
    }
}

fn bad_storage_reason(result: Result<StateDict, PthError>) -> String {
    match result {
        Err(PthError::BadStorage { name, reason }) => {
            assert_eq!(name, "w");
            reason
        }
        other => panic!("expected BadStorage, got {other:?}"),
    }
}

// ---------------------------------------------------------------- valid small archives

#[test]
fn tiny_checkpoint_round_trips() {
    let mut sd = parse_state_dict(&tiny_checkpoint()).unwrap();
    assert_eq!(sd.remaining().collect::<Vec<_>>(), ["motion_int.weight"]);
    let t = &sd.tensors["motion_int.weight"];
    assert_eq!(t.shape, [2, 27]);
    assert_eq!(t.data, ramp(54));
    // No backbone: not an IntentMotion network.
    assert_eq!(detect_kind(&sd), Err(PthError::MissingParameter("motion_fc_in.weight".into())));
    assert_eq!(sd.take("motion_int.weight", &[2, 27]).unwrap(), ramp(54));
    assert_eq!(sd.remaining().count(), 0);
}

#[test]
fn contiguous_view_into_a_larger_storage_is_read() {
    let rec = Rec { offset: 1, numel: 8, ..Rec::new("w", "0", &[2, 3], &[3, 1]) };
    let sd = parse_one(rec, &ramp(8)).unwrap();
    assert_eq!(sd.tensors["w"].data, ramp(8)[1..7]);
}

#[test]
fn size_one_dimensions_may_have_any_stride() {
    let sd = parse_one(Rec::new("w", "0", &[1, 27, 1], &[1, 1, 99]), &ramp(27)).unwrap();
    assert_eq!(sd.tensors["w"].shape, [1, 27, 1]);
}

// ---------------------------------------------------------------- rejected archives

#[test]
fn garbage_is_an_error() {
    let mut seed = 0x2545_f491_u32;
    let mut noise = |n: usize| -> Vec<u8> {
        (0..n)
            .map(|_| {
                seed ^= seed << 13;
                seed ^= seed >> 17;
                seed ^= seed << 5;
                seed.to_le_bytes()[0]
            })
            .collect()
    };
    let mut inputs = vec![Vec::new(), b"PK\x03\x04".to_vec(), b"\x80\x02}q\x00.".to_vec()];
    inputs.extend((0..50).map(|i| noise(i * 37)));
    for input in inputs {
        assert!(matches!(parse_state_dict(&input), Err(PthError::NotZip(_))));
    }
}

#[test]
fn zip_without_data_pkl_is_an_error() {
    let mut w = zip::ZipWriter::new(Cursor::new(Vec::new()));
    w.start_file("archive/version", SimpleFileOptions::default()).unwrap();
    w.write_all(b"3\n").unwrap();
    let bytes = w.finish().unwrap().into_inner();
    assert_eq!(parse_state_dict(&bytes), Err(PthError::MissingDataPkl));
}

#[test]
fn two_data_pkl_are_an_error() {
    let mut w = zip::ZipWriter::new(Cursor::new(Vec::new()));
    for name in ["a/data.pkl", "b/data.pkl"] {
        w.start_file(name, SimpleFileOptions::default()).unwrap();
        w.write_all(&state_dict_pickle(&[])).unwrap();
    }
    let bytes = w.finish().unwrap().into_inner();
    assert_eq!(parse_state_dict(&bytes), Err(PthError::MissingDataPkl));
}

#[test]
fn every_truncation_is_an_error() {
    let full = tiny_checkpoint();
    assert!(parse_state_dict(&full).is_ok());
    for len in 0..full.len() {
        assert!(parse_state_dict(&full[..len]).is_err(), "truncated to {len} bytes");
    }
}

#[test]
fn mutated_pickles_never_panic() {
    let rec = Rec::new("w", "0", &[2, 27], &[27, 1]);
    let pickle = state_dict_pickle(&[rec]);
    let storages = [("0", f32_bytes(&ramp(54)))];
    let replacements = [0x00, 0xff, b'(', b't', b'R', b'X', b'Q', b'h', b'q', b'u', b'b', 0x8a];
    for i in 0..pickle.len() {
        for &byte in &replacements {
            let mut mutated = pickle.clone();
            mutated[i] = byte;
            let _ = parse_state_dict(&torch_zip(&mutated, &storages, "little"));
        }
        let _ = parse_state_dict(&torch_zip(&pickle[..i], &storages, "little"));
    }
}

#[test]
fn hostile_pickles_are_errors() {
    // LONG1 with 9 bytes would overflow candle's shift.
    let mut long1 = b"\x80\x02\x8a\x09".to_vec();
    long1.extend_from_slice(&[1; 9]);
    long1.push(b'.');
    assert!(malformed_pickle(&long1).contains("LONG1"));

    // A 4 GiB string length in a tiny pickle.
    assert!(malformed_pickle(b"\x80\x02X\xff\xff\xff\xffabc.").contains("past the end"));

    // Memo doubling: 64 rounds would make 2^64 objects.
    let mut bomb = b"\x80\x02)q\x00".to_vec();
    (0..64).for_each(|_| bomb.extend_from_slice(b"h\x00h\x00\x86q\x00"));
    bomb.push(b'.');
    assert!(malformed_pickle(&bomb).contains("memo"));

    // Nesting past the limit, and just under it (the deep object is dropped and formatted).
    let deep = |levels: usize, tail: &[u8]| {
        let mut p = b"\x80\x02)".to_vec();
        p.resize(p.len() + levels, 0x85); // TUPLE1
        p.extend_from_slice(tail);
        p
    };
    assert!(malformed_pickle(&deep(MAX_NESTING_OPS + 1, b".")).contains("nested"));
    assert!(malformed_pickle(&deep(MAX_NESTING_OPS - 1, b".")).contains("does not hold a dict"));
    assert!(malformed_pickle(&deep(MAX_NESTING_OPS - 1, b"Na.")).contains("expected a list"));

    // Protocol 4 opcodes are not read.
    assert!(malformed_pickle(b"\x80\x04\x95\x00\x00\x00\x00\x00\x00\x00\x00.").contains("0x95"));
    assert!(malformed_pickle(b"\x80\x02").contains("without STOP"));
}

#[test]
fn pickles_that_are_not_state_dicts_are_errors() {
    assert!(malformed_pickle(b"\x80\x02]q\x00.").contains("does not hold a dict"));
    let mut epoch = b"\x80\x02}(".to_vec();
    unicode(&mut epoch, "epoch");
    epoch.extend_from_slice(b"K\x05u.");
    assert!(malformed_pickle(&epoch).contains("entry `epoch` is not a tensor"));
}

#[test]
fn non_float32_tensors_are_rejected() {
    let rec = Rec { storage: "HalfStorage", ..Rec::new("w", "0", &[2], &[1]) };
    assert_eq!(
        parse_one(rec, &[0.0]),
        Err(PthError::UnsupportedDtype { name: "w".into(), dtype: "torch.HalfStorage".into() })
    );
}

#[test]
fn odd_storages_are_rejected() {
    let transposed = Rec::new("w", "0", &[2, 3], &[1, 2]);
    assert!(bad_storage_reason(parse_one(transposed, &ramp(6))).contains("not contiguous"));

    let past_end = Rec { offset: 2, ..Rec::new("w", "0", &[2, 3], &[3, 1]) };
    assert!(bad_storage_reason(parse_one(past_end, &ramp(6))).contains("run past its storage"));

    let rank = Rec::new("w", "0", &[2, 3], &[1]);
    assert!(bad_storage_reason(parse_one(rank, &ramp(6))).contains("rank"));

    let short_entry = Rec::new("w", "0", &[2, 3], &[3, 1]);
    assert!(bad_storage_reason(parse_one(short_entry, &ramp(5))).contains("not 24 bytes"));

    let missing_entry = Rec::new("w", "7", &[2, 3], &[3, 1]);
    assert!(bad_storage_reason(parse_one(missing_entry, &ramp(6))).contains("missing"));

    let huge = Rec { numel: 1 << 40, ..Rec::new("w", "0", &[2, 3], &[3, 1]) };
    assert!(bad_storage_reason(parse_one(huge, &ramp(6))).contains("larger than the file"));

    // Candle's SETITEMS hands the pairs over in reverse, so either tensor may be named.
    let shared = [Rec::new("v", "0", &[6], &[1]), Rec::new("w", "0", &[6], &[1])];
    let bytes = torch_zip(&state_dict_pickle(&shared), &[("0", f32_bytes(&ramp(6)))], "little");
    let err = parse_state_dict(&bytes);
    assert!(matches!(err, Err(PthError::BadStorage { reason, .. }) if reason.contains("shares storage 0")));
}

#[test]
fn big_endian_and_duplicate_names_are_rejected() {
    let one = [Rec::new("w", "0", &[2], &[1])];
    let big = torch_zip(&state_dict_pickle(&one), &[("0", f32_bytes(&[1.0, 2.0]))], "big");
    assert!(matches!(parse_state_dict(&big), Err(PthError::Malformed(m)) if m.contains("little-endian")));

    let twice = [Rec::new("module.w", "0", &[2], &[1]), Rec::new("w", "1", &[2], &[1])];
    let storages = [("0", f32_bytes(&[1.0, 2.0])), ("1", f32_bytes(&[3.0, 4.0]))];
    let bytes = torch_zip(&state_dict_pickle(&twice), &storages, "little");
    assert!(matches!(parse_state_dict(&bytes), Err(PthError::Malformed(m)) if m.contains("`w` appears twice")));
}

#[test]
fn read_state_dict_names_the_file() {
    let path = PathBuf::from("/nonexistent/intentmotion.pth");
    let err = read_state_dict(&path).unwrap_err();
    assert!(matches!(&err, PthError::File { path: p, source } if *p == path && matches!(**source, PthError::Io(_))));
    assert!(err.to_string().starts_with("/nonexistent/intentmotion.pth: I/O error"));
    assert!(std::error::Error::source(&err).is_some());
}

// ---------------------------------------------------------------- StateDict and detect_kind

fn state_dict(params: &[(&str, &[usize])]) -> StateDict {
    let tensors = params
        .iter()
        .map(|&(name, shape)| {
            let tensor = Tensor { shape: shape.to_vec(), data: vec![0.0; shape.iter().product()] };
            (name.to_owned(), tensor)
        })
        .collect::<BTreeMap<_, _>>();
    StateDict { tensors }
}

#[test]
fn take_checks_names_and_shapes() {
    let mut sd = state_dict(&[("a", &[2, 3]), ("b", &[4])]);
    assert_eq!(sd.take("c", &[1]), Err(PthError::MissingParameter("c".into())));
    assert_eq!(
        sd.take("a", &[3, 2]),
        Err(PthError::WrongShape { name: "a".into(), expected: vec![3, 2], found: vec![2, 3] })
    );
    assert_eq!(sd.take("a", &[2, 3]).unwrap().len(), 6);
    assert_eq!(sd.take("a", &[2, 3]), Err(PthError::MissingParameter("a".into())));
    assert_eq!(sd.remaining().collect::<Vec<_>>(), ["b"]);
}

#[test]
fn kinds_are_detected_from_names_and_shapes() {
    const FC_IN: (&str, &[usize]) = ("motion_fc_in.weight", &[27, 27]);
    let kind = |params: &[(&str, &[usize])]| detect_kind(&state_dict(params));
    assert_eq!(kind(&[FC_IN]), Ok(CheckpointKind::PredictorNoIntention));
    assert_eq!(kind(&[FC_IN, ("motion_int.weight", &[2, 27])]), Ok(CheckpointKind::Predictor));
    assert_eq!(kind(&[FC_IN, ("int_classifier.0.weight", &[128, 27])]), Ok(CheckpointKind::Classifier));

    let flatten = kind(&[FC_IN, ("int_classifier.0.weight", &[128, 270])]);
    assert_eq!(flatten, Err(PthError::FlattenClassifierUnsupported));
    let message = flatten.unwrap_err().to_string();
    assert!(message.contains("flatten") && message.contains("mean-pooling"), "{message}");

    assert!(matches!(
        kind(&[FC_IN, ("int_classifier.0.weight", &[64, 27])]),
        Err(PthError::WrongShape { name, .. }) if name == "int_classifier.0.weight"
    ));
    assert!(matches!(
        kind(&[FC_IN, ("motion_int.weight", &[3, 27])]),
        Err(PthError::WrongShape { name, .. }) if name == "motion_int.weight"
    ));
    assert_eq!(
        kind(&[FC_IN, ("motion_int.weight", &[2, 27]), ("int_classifier.0.weight", &[128, 27])]),
        Err(PthError::UnexpectedParameter("motion_int.weight".into()))
    );
}

// ---------------------------------------------------------------- the shared checkpoints

fn shared_checkpoint(file: &str) -> StateDict {
    let shared = std::env::var_os("INTENTMOTION_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared")));
    read_state_dict(&shared.join("checkpoints").join(file)).unwrap()
}

/// Takes every backbone parameter with the README's shape.
fn take_backbone(sd: &mut StateDict) {
    for i in 0..48 {
        let block = format!("motion_mlp.mlps.{i}");
        sd.take(&format!("{block}.fc0.fc.weight"), &[50, 50]).unwrap();
        sd.take(&format!("{block}.fc0.fc.bias"), &[50]).unwrap();
        sd.take(&format!("{block}.norm0.alpha"), &[1, 27, 1]).unwrap();
        sd.take(&format!("{block}.norm0.beta"), &[1, 27, 1]).unwrap();
    }
    for layer in ["motion_fc_in", "motion_fc_out"] {
        sd.take(&format!("{layer}.weight"), &[27, 27]).unwrap();
        sd.take(&format!("{layer}.bias"), &[27]).unwrap();
    }
}

fn param_count(sd: &StateDict) -> usize {
    sd.tensors.values().map(|t| t.data.len()).sum()
}

/// Sum in f64 over all values, tensors in name order (as computed with Python's zipfile).
fn checksum(data: &[f32]) -> f64 {
    data.iter().fold(0.0, |acc, &v| acc + f64::from(v))
}

fn total_checksum(sd: &StateDict) -> f64 {
    sd.tensors.values().flat_map(|t| &t.data).fold(0.0, |acc, &v| acc + f64::from(v))
}

#[test]
#[cfg_attr(not(feature = "shared-data"), ignore = "needs ../shared; run with --features shared-data")]
fn shared_best_model_is_a_predictor() {
    let mut sd = shared_checkpoint("best_model.pth");
    assert_eq!(sd.tensors.len(), 197);
    assert_eq!(param_count(&sd), 126_558);
    assert_eq!(detect_kind(&sd), Ok(CheckpointKind::Predictor));
    assert_eq!(total_checksum(&sd), 512.8066249212178);

    let fc_in = &sd.tensors["motion_fc_in.weight"].data;
    assert_eq!(fc_in[0].to_bits(), 0xbdcd_6e9a);
    assert_eq!(fc_in[728].to_bits(), 0x3dba_685d);
    assert_eq!(checksum(fc_in), 11.538719791220501);
    let beta = &sd.tensors["motion_mlp.mlps.47.norm0.beta"].data;
    assert_eq!(checksum(beta), 0.12463392817880958);

    let int = sd.take("motion_int.weight", &[2, 27]).unwrap();
    assert_eq!((int[0].to_bits(), int[53].to_bits()), (0x3f02_fae1, 0xbf5f_a0ea));
    assert_eq!(checksum(&int), -3.3100855574011803);
    take_backbone(&mut sd);
    assert_eq!(sd.remaining().count(), 0);
}

#[test]
#[cfg_attr(not(feature = "shared-data"), ignore = "needs ../shared; run with --features shared-data")]
fn shared_classifier_is_a_mean_pooling_classifier() {
    let mut sd = shared_checkpoint("classifier_best.pth");
    assert_eq!(sd.tensors.len(), 202);
    assert_eq!(param_count(&sd), 138_474);
    assert_eq!(detect_kind(&sd), Ok(CheckpointKind::Classifier));
    assert_eq!(total_checksum(&sd), 840.4052001102092);
    assert_eq!(checksum(&sd.tensors["motion_fc_in.weight"].data), -0.5365693865169305);

    let head0 = sd.take("int_classifier.0.weight", &[128, 27]).unwrap();
    assert_eq!((head0[0].to_bits(), head0[3455].to_bits()), (0xb6b6_3d44, 0x1804_4f18));
    assert_eq!(checksum(&head0), -13.511531362421639);
    // The trained head holds many subnormal weights (weight decay); they are read as they are.
    assert_eq!(head0.iter().filter(|v| v.is_subnormal()).count(), 829);
    for (name, shape) in [
        ("int_classifier.0.bias", &[128][..]),
        ("int_classifier.2.weight", &[64, 128]),
        ("int_classifier.2.bias", &[64]),
        ("int_classifier.4.weight", &[2, 64]),
        ("int_classifier.4.bias", &[2]),
    ] {
        sd.take(name, shape).unwrap();
    }
    take_backbone(&mut sd);
    assert_eq!(sd.remaining().count(), 0);
}

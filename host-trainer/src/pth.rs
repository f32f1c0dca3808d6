//! Reads PyTorch `.pth` checkpoints (a plain `torch.save(model.state_dict())`) without Python.
//!
//! # Format
//!
//! A current-format checkpoint (torch ≥ 1.6) is a zip archive whose entries share one
//! directory prefix (`model-iter-5000/` in the IntentMotion checkpoints):
//!
//! - `<prefix>/data.pkl`: the state dict, pickled (protocol 2). Each tensor is
//!   `torch._utils._rebuild_tensor_v2(storage, offset, size, stride, requires_grad, hooks)`,
//!   where `storage` is the persistent id `('storage', torch.FloatStorage, key, location,
//!   numel)`; `torch.save` also stores a `_metadata` entry (module versions), which is skipped.
//! - `<prefix>/data/<key>`: the raw bytes of storage `key`, stored uncompressed.
//! - `<prefix>/byteorder` (`little`), `<prefix>/version` and others, which are not needed.
//!
//! The zip container is read with the `zip` crate and `data.pkl` is run through the pickle
//! machine of `candle_core::pickle` (the trainer's tensor library), driven one opcode at a time.
//! Candle's own `.pth` functions (`read_pth_tensor_info`, `PthTensors`, `read_all`) are not
//! used: they only open paths (the fuzz target has bytes in memory), they panic
//! (`Vec::remove`) on malformed tensor records, and they accept Fortran-ordered tensors and skip
//! storage offsets without checking the storage's size. Its pickle machine is not hardened
//! against hostile input either, so before each opcode the driver checks what could make it
//! panic, allocate without bound or recurse without bound: `LONG1` longer than 8 bytes (an
//! overflowing shift), strings longer than the rest of the pickle, memo copies past a byte
//! budget (pickle bombs), and more than [`MAX_NESTING_OPS`] container-building opcodes (so
//! objects nest at most that deep; the machine runs on its own thread with a large stack).
//! Storage reads are bounded by the file's length. [`parse_state_dict`] therefore returns an
//! error, never a panic, on any input.
//!
//! # What is rejected
//!
//! - anything but a zip archive with exactly one `<prefix>/data.pkl` (legacy pre-1.6 files,
//!   compressed entries, big-endian files, pickle opcodes of protocols above 2);
//! - a pickle that is not a flat dict from names to tensors (e.g. `{"model": ..., "optim": ...}`);
//! - tensors that are not float32 ([`PthError::UnsupportedDtype`]);
//! - tensors that are not row-major contiguous, run past their storage, share a storage with
//!   another tensor, or whose storage entry has the wrong length ([`PthError::BadStorage`]).
//!
//! Names lose a leading `module.` (from `nn.DataParallel`), so they read like
//! `motion_mlp.mlps.0.fc0.fc.weight`.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::fmt;
use std::io::{Cursor, Read};
use std::path::{Path, PathBuf};

use candle_core::pickle::{Object, OpCode, Stack};

/// Largest `data.pkl` read (the IntentMotion ones are about 35 KB, 175 bytes a tensor).
pub const MAX_PICKLE_BYTES: usize = 1 << 20;
/// Most container-building pickle opcodes accepted; this bounds how deep objects nest.
/// A state dict takes about 8 per tensor (the IntentMotion ones about 1,600).
pub const MAX_NESTING_OPS: usize = 1 << 15;
/// Bytes the pickle memo may copy in all (`BINPUT`/`BINGET` clone objects).
const MEMO_BUDGET_BYTES: usize = 64 << 20;
/// Stack of the thread running the pickle machine: its objects are dropped, cloned and
/// formatted recursively, up to [`MAX_NESTING_OPS`] levels deep. A debug build needs 0.5 to
/// 1 KiB a level (65,535 levels overflowed 32 MiB and fit in 64 MiB); the memory is only
/// reserved, not used, unless a pickle nests that deep.
const PICKLE_THREAD_STACK: usize = 128 << 20;

/// One tensor of a state dict: row-major f32 values and their shape.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    /// Size of each dimension, outermost first.
    pub shape: Vec<usize>,
    /// The values in row-major order; `data.len()` is the product of `shape`.
    pub data: Vec<f32>,
}

/// A checkpoint's state dict: parameter name → tensor, names in sorted order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StateDict {
    /// The tensors by parameter name (without any `module.` prefix).
    pub tensors: BTreeMap<String, Tensor>,
}

impl StateDict {
    /// Removes and returns the tensor `name` after checking its shape is `shape`.
    pub fn take(&mut self, name: &str, shape: &[usize]) -> Result<Vec<f32>, PthError> {
        let tensor = self.tensors.get(name).ok_or_else(|| PthError::MissingParameter(name.into()))?;
        if tensor.shape != shape {
            return Err(PthError::WrongShape {
                name: name.into(),
                expected: shape.to_vec(),
                found: tensor.shape.clone(),
            });
        }
        Ok(self.tensors.remove(name).map(|t| t.data).unwrap_or_default())
    }

    /// Names not taken yet (used to reject unexpected parameters).
    pub fn remaining(&self) -> impl Iterator<Item = &str> {
        self.tensors.keys().map(String::as_str)
    }

    fn shape_of(&self, name: &str) -> Option<&[usize]> {
        self.tensors.get(name).map(|t| t.shape.as_slice())
    }
}

/// The kind of IntentMotion checkpoint, detected from parameter names and shapes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CheckpointKind {
    /// Motion predictor with intention embedding: has `motion_int.weight` (2, 27).
    Predictor,
    /// siMLPe-style predictor: neither `motion_int` nor `int_classifier`.
    PredictorNoIntention,
    /// Intention classifier with the mean-pooling head: `int_classifier.0.weight` (128, 27).
    Classifier,
}

/// Why a checkpoint could not be read or used.
#[derive(Debug, Clone, PartialEq)]
pub enum PthError {
    /// An error while reading the checkpoint file `path`.
    File {
        /// The checkpoint file.
        path: PathBuf,
        /// What went wrong.
        source: Box<PthError>,
    },
    /// Reading failed (the operating system's message).
    Io(String),
    /// The bytes are not a zip archive (the zip reader's message).
    NotZip(String),
    /// The zip archive has no single `<prefix>/data.pkl`.
    MissingDataPkl,
    /// `data.pkl` or the archive around it is not a plain state dict this reader handles.
    Malformed(String),
    /// A tensor is not float32.
    UnsupportedDtype {
        /// Parameter name.
        name: String,
        /// The storage type in the checkpoint, e.g. `torch.HalfStorage`.
        dtype: String,
    },
    /// A tensor is not contiguous or its storage is odd (too short, shared, wrong length).
    BadStorage {
        /// Parameter name.
        name: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A parameter the model needs is absent.
    MissingParameter(String),
    /// A parameter has another shape than the model needs.
    WrongShape {
        /// Parameter name.
        name: String,
        /// The shape the model needs.
        expected: Vec<usize>,
        /// The shape in the checkpoint.
        found: Vec<usize>,
    },
    /// A parameter the model does not have.
    UnexpectedParameter(String),
    /// A classifier with the authors' flatten head, `int_classifier.0.weight` (128, 270).
    FlattenClassifierUnsupported,
}

impl fmt::Display for PthError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::File { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Io(e) => write!(f, "I/O error: {e}"),
            Self::NotZip(e) => write!(
                f,
                "not a PyTorch zip checkpoint ({e}); files written by torch < 1.6 or with \
                 _use_new_zipfile_serialization=False are not supported"
            ),
            Self::MissingDataPkl => {
                write!(f, "not a PyTorch checkpoint: the zip archive has no single <prefix>/data.pkl")
            }
            Self::Malformed(e) => write!(f, "malformed checkpoint: {e}"),
            Self::UnsupportedDtype { name, dtype } => {
                write!(f, "tensor `{name}` is {dtype}; only float32 (torch.FloatStorage) is supported")
            }
            Self::BadStorage { name, reason } => write!(f, "tensor `{name}`: {reason}"),
            Self::MissingParameter(name) => write!(f, "missing parameter `{name}`"),
            Self::WrongShape { name, expected, found } => {
                write!(f, "parameter `{name}` has shape {found:?}, expected {expected:?}")
            }
            Self::UnexpectedParameter(name) => write!(f, "unexpected parameter `{name}`"),
            Self::FlattenClassifierUnsupported => write!(
                f,
                "classifier checkpoint has the flatten head (`int_classifier.0.weight` is \
                 [128, 270]: 10 DCT rows x 27 features); only the mean-pooling head \
                 (classifier.flatten=False, head input 27) is supported"
            ),
        }
    }
}

impl std::error::Error for PthError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::File { source, .. } => Some(source.as_ref()),
            _ => None,
        }
    }
}

/// Reads the state dict of the checkpoint file `path`; errors name the file.
pub fn read_state_dict(path: &Path) -> Result<StateDict, PthError> {
    let in_file = |source| PthError::File { path: path.to_owned(), source: Box::new(source) };
    let bytes = std::fs::read(path).map_err(|e| in_file(PthError::Io(e.to_string())))?;
    parse_state_dict(&bytes).map_err(in_file)
}

/// Same from bytes in memory (the fuzz target uses this). Never panics on any input.
pub fn parse_state_dict(bytes: &[u8]) -> Result<StateDict, PthError> {
    let mut zip = zip::ZipArchive::new(Cursor::new(bytes)).map_err(|e| PthError::NotZip(e.to_string()))?;
    let pkl_names: Vec<String> = zip
        .file_names()
        .filter_map(Result::ok)
        .filter(|n| n.strip_suffix("/data.pkl").is_some_and(|p| !p.is_empty() && !p.contains('/')))
        .map(|n| n.into_owned())
        .collect();
    let [pkl_name] = pkl_names.as_slice() else {
        return Err(PthError::MissingDataPkl);
    };
    let prefix = pkl_name.strip_suffix("data.pkl").unwrap_or_default().to_owned();

    let byteorder = format!("{prefix}byteorder");
    if zip.index_for_name(&byteorder).is_some() {
        let order = read_entry(&mut zip, &byteorder, 16)?;
        if order.trim_ascii() != b"little" {
            return Err(PthError::Malformed("storages are not little-endian".into()));
        }
    }
    let pkl = read_entry(&mut zip, pkl_name, MAX_PICKLE_BYTES)?;
    let records = unpickle_tensor_records(pkl)?;

    // Storage bytes read in all may not exceed the file: a zip whose entries overlap cannot
    // make us allocate more than that.
    let mut budget = bytes.len();
    let mut used_storages = HashSet::new();
    let mut tensors = BTreeMap::new();
    for rec in records {
        let name = rec.name.strip_prefix("module.").unwrap_or(&rec.name).to_owned();
        let tensor = load_tensor(&mut zip, &prefix, &name, &rec, &mut used_storages, &mut budget)?;
        if tensors.insert(name.clone(), tensor).is_some() {
            return Err(PthError::Malformed(format!("parameter `{name}` appears twice")));
        }
    }
    Ok(StateDict { tensors })
}

/// Tells which IntentMotion network `sd` holds. Only the distinguishing parameters are
/// checked here; [`StateDict::take`] checks every shape when the weights are loaded.
pub fn detect_kind(sd: &StateDict) -> Result<CheckpointKind, PthError> {
    const CLASSIFIER: &str = "int_classifier.0.weight";
    const INTENTION: &str = "motion_int.weight";
    const BACKBONE: &str = "motion_fc_in.weight";
    let wrong = |name: &str, expected: &[usize], found: &[usize]| PthError::WrongShape {
        name: name.into(),
        expected: expected.to_vec(),
        found: found.to_vec(),
    };
    if sd.shape_of(BACKBONE).is_none() {
        return Err(PthError::MissingParameter(BACKBONE.into()));
    }
    match (sd.shape_of(CLASSIFIER), sd.shape_of(INTENTION)) {
        (Some([128, 270]), _) => Err(PthError::FlattenClassifierUnsupported),
        (Some([128, 27]), None) => Ok(CheckpointKind::Classifier),
        (Some([128, 27]), Some(_)) => Err(PthError::UnexpectedParameter(INTENTION.into())),
        (Some(found), _) => Err(wrong(CLASSIFIER, &[128, 27], found)),
        (None, Some([2, 27])) => Ok(CheckpointKind::Predictor),
        (None, Some(found)) => Err(wrong(INTENTION, &[2, 27], found)),
        (None, None) => Ok(CheckpointKind::PredictorNoIntention),
    }
}

/// One `_rebuild_tensor_v2` call of `data.pkl`, not yet checked.
struct TensorRecord {
    name: String,
    storage_type: String,
    storage_key: String,
    storage_numel: usize,
    offset: usize,
    shape: Vec<usize>,
    stride: Vec<usize>,
}

type Archive<'a> = zip::ZipArchive<Cursor<&'a [u8]>>;

/// Reads the whole entry `name`, refusing more than `limit` bytes.
fn read_entry(zip: &mut Archive<'_>, name: &str, limit: usize) -> Result<Vec<u8>, PthError> {
    let entry = zip.by_name(name).map_err(|e| PthError::Malformed(format!("entry {name}: {e}")))?;
    let size = usize::try_from(entry.size()).unwrap_or(usize::MAX);
    if size > limit {
        return Err(PthError::Malformed(format!("entry {name} has {size} bytes, more than {limit}")));
    }
    let mut buf = Vec::with_capacity(size);
    // Reading to the end (limit + 1 lets us see an overlong entry) also checks the CRC.
    entry
        .take(limit as u64 + 1)
        .read_to_end(&mut buf)
        .map_err(|e| PthError::Malformed(format!("entry {name}: {e}")))?;
    if buf.len() != size {
        return Err(PthError::Malformed(format!("entry {name} is not {size} bytes long")));
    }
    Ok(buf)
}

/// Checks `rec` and reads its values from the storage entry.
fn load_tensor(
    zip: &mut Archive<'_>,
    prefix: &str,
    name: &str,
    rec: &TensorRecord,
    used_storages: &mut HashSet<String>,
    budget: &mut usize,
) -> Result<Tensor, PthError> {
    let bad = |reason: String| PthError::BadStorage { name: name.into(), reason };
    if rec.storage_type != "torch.FloatStorage" {
        return Err(PthError::UnsupportedDtype { name: name.into(), dtype: rec.storage_type.clone() });
    }
    if rec.shape.len() != rec.stride.len() {
        return Err(bad(format!("shape {:?} and stride {:?} differ in rank", rec.shape, rec.stride)));
    }
    // Row-major strides; a dimension of size 1 may have any stride (as in torch's `is_contiguous`).
    let mut numel = 1usize;
    for (&dim, &stride) in rec.shape.iter().zip(&rec.stride).rev() {
        if dim != 1 && stride != numel {
            return Err(bad(format!(
                "not contiguous (shape {:?}, stride {:?}); save `tensor.contiguous()`",
                rec.shape, rec.stride
            )));
        }
        numel = numel.checked_mul(dim).ok_or_else(|| bad(format!("shape {:?} overflows", rec.shape)))?;
    }
    let end = rec.offset.checked_add(numel).filter(|&end| end <= rec.storage_numel);
    let Some(end) = end else {
        return Err(bad(format!(
            "elements {}..{}+{numel} run past its storage of {} elements",
            rec.offset, rec.offset, rec.storage_numel
        )));
    };
    if !used_storages.insert(rec.storage_key.clone()) {
        return Err(bad(format!("shares storage {} with another tensor", rec.storage_key)));
    }
    let size = rec.storage_numel.checked_mul(4).filter(|&s| s <= *budget);
    let Some(size) = size else {
        return Err(bad(format!("storage of {} elements is larger than the file", rec.storage_numel)));
    };
    *budget -= size;
    let path = format!("{prefix}data/{}", rec.storage_key);
    let raw = read_entry(zip, &path, size).ok().filter(|raw| raw.len() == size);
    let Some(raw) = raw else {
        return Err(bad(format!("storage entry {path} is missing or not {size} bytes long")));
    };
    let (words, _) = raw.as_chunks::<4>();
    let data = words.get(rec.offset..end).unwrap_or_default().iter().map(|w| f32::from_le_bytes(*w)).collect();
    Ok(Tensor { shape: rec.shape.clone(), data })
}

/// Runs `data.pkl` through candle's pickle machine on a thread with a large stack.
fn unpickle_tensor_records(pkl: Vec<u8>) -> Result<Vec<TensorRecord>, PthError> {
    std::thread::scope(|scope| {
        let worker = std::thread::Builder::new()
            .name("pth-unpickle".into())
            .stack_size(PICKLE_THREAD_STACK)
            .spawn_scoped(scope, || unpickle(&pkl).and_then(tensor_records))
            .map_err(|e| PthError::Io(format!("cannot start the unpickling thread: {e}")))?;
        worker.join().map_err(|_| PthError::Malformed("the pickle decoder panicked".into()))?
    })
}

/// Feeds `pkl` to candle's [`Stack`] one opcode at a time, checking each opcode first.
fn unpickle(pkl: &[u8]) -> Result<Object, PthError> {
    let malformed = |pos: usize, what: String| PthError::Malformed(format!("data.pkl byte {pos}: {what}"));
    let mut reader = Cursor::new(pkl);
    let mut stack = Stack::empty();
    let mut memo_bytes: HashMap<u32, usize> = HashMap::new();
    let mut memo_budget = MEMO_BUDGET_BYTES;
    let mut nesting_ops = 0usize;
    loop {
        let pos = usize::try_from(reader.position()).unwrap_or(usize::MAX);
        let Some((&code, args)) = pkl.get(pos..).and_then(<[u8]>::split_first) else {
            return Err(malformed(pos, "ends without STOP".into()));
        };
        let op = OpCode::try_from(code)
            .map_err(|c| malformed(pos, format!("unsupported opcode 0x{c:02x} (only pickle protocol 2 is read)")))?;
        let u32_arg = || args.first_chunk::<4>().map(|b| u32::from_le_bytes(*b));
        match op {
            OpCode::Long1 if args.first().is_some_and(|&n| n > 8) => {
                return Err(malformed(pos, "LONG1 integer longer than 8 bytes".into()));
            }
            OpCode::BinUnicode if u32_arg().is_some_and(|n| n as usize > args.len().saturating_sub(4)) => {
                return Err(malformed(pos, "string runs past the end".into()));
            }
            OpCode::BinPut | OpCode::LongBinPut => {
                let id = if op == OpCode::BinPut { args.first().map(|&b| u32::from(b)) } else { u32_arg() };
                if let (Some(id), Some(top)) = (id, stack.stack().last()) {
                    let cost = heap_bytes(top, memo_budget);
                    memo_budget = memo_budget.checked_sub(cost).ok_or_else(|| memo_exhausted(pos))?;
                    memo_bytes.insert(id, cost);
                }
            }
            OpCode::BinGet | OpCode::LongBinGet => {
                let id = if op == OpCode::BinGet { args.first().map(|&b| u32::from(b)) } else { u32_arg() };
                let cost = id.and_then(|id| memo_bytes.get(&id)).copied().unwrap_or(0);
                memo_budget = memo_budget.checked_sub(cost).ok_or_else(|| memo_exhausted(pos))?;
            }
            OpCode::Tuple
            | OpCode::Tuple1
            | OpCode::Tuple2
            | OpCode::Tuple3
            | OpCode::Dict
            | OpCode::Reduce
            | OpCode::Build
            | OpCode::NewObj
            | OpCode::BinPersId
            | OpCode::Append
            | OpCode::Appends
            | OpCode::SetItem
            | OpCode::SetItems => {
                nesting_ops += 1;
                if nesting_ops > MAX_NESTING_OPS {
                    return Err(malformed(pos, format!("more than {MAX_NESTING_OPS} nested objects")));
                }
            }
            _ => {}
        }
        match stack.read(&mut reader) {
            Ok(true) => break,
            Ok(false) => {}
            Err(e) => return Err(malformed(pos, short(&e.to_string()))),
        }
    }
    stack.finalize().map_err(|e| PthError::Malformed(format!("data.pkl: {}", short(&e.to_string()))))
}

fn memo_exhausted(pos: usize) -> PthError {
    PthError::Malformed(format!("data.pkl byte {pos}: the pickle memo copies more than {MEMO_BUDGET_BYTES} bytes"))
}

/// Candle's messages can quote whole objects; keep the first line's first 200 characters.
fn short(message: &str) -> String {
    let line = message.lines().next().unwrap_or_default();
    match line.char_indices().nth(200) {
        Some((cut, _)) => format!("{}...", &line[..cut]),
        None => line.to_owned(),
    }
}

/// Approximate heap size of a clone of `obj`, counting no further than `limit`.
fn heap_bytes(obj: &Object, limit: usize) -> usize {
    let mut total = 0usize;
    let mut todo = vec![obj];
    while let Some(obj) = todo.pop() {
        total = total.saturating_add(size_of::<Object>());
        match obj {
            Object::Class { module_name, class_name } => {
                total = total.saturating_add(module_name.len() + class_name.len());
            }
            Object::Unicode(s) => total = total.saturating_add(s.len()),
            Object::Tuple(items) | Object::List(items) => todo.extend(items),
            Object::Dict(items) => todo.extend(items.iter().flat_map(|(k, v)| [k, v])),
            Object::Reduce { callable, args } | Object::Build { callable, args } => {
                todo.extend([callable.as_ref(), args.as_ref()]);
            }
            Object::PersistentLoad(id) => todo.push(id),
            _ => {}
        }
        if total > limit {
            break;
        }
    }
    total
}

/// Turns the unpickled state dict into tensor records.
fn tensor_records(obj: Object) -> Result<Vec<TensorRecord>, PthError> {
    let Object::Dict(items) = obj else {
        return Err(PthError::Malformed("data.pkl does not hold a dict (expected a plain state_dict)".into()));
    };
    let mut records = Vec::with_capacity(items.len());
    for (key, value) in items {
        let Object::Unicode(name) = key else {
            return Err(PthError::Malformed("state dict has a key that is not a string".into()));
        };
        if name == "_metadata" {
            continue;
        }
        let record = tensor_record(name.clone(), value).ok_or_else(|| {
            PthError::Malformed(format!(
                "entry `{name}` is not a tensor stored by torch.save (expected a plain \
                 torch.save(model.state_dict()))"
            ))
        })?;
        records.push(record);
    }
    Ok(records)
}

/// Decodes `_rebuild_tensor_v2(('storage', type, key, location, numel), offset, size, stride, ...)`.
fn tensor_record(name: String, value: Object) -> Option<TensorRecord> {
    let Object::Reduce { callable, args } = value else {
        return None;
    };
    let Object::Class { module_name, class_name } = *callable else {
        return None;
    };
    if (module_name.as_str(), class_name.as_str()) != ("torch._utils", "_rebuild_tensor_v2") {
        return None;
    }
    let Object::Tuple(args) = *args else {
        return None;
    };
    let mut args = args.into_iter();
    let (Some(Object::PersistentLoad(pid)), Some(offset), Some(Object::Tuple(shape)), Some(Object::Tuple(stride))) =
        (args.next(), args.next(), args.next(), args.next())
    else {
        return None;
    };
    let Object::Tuple(pid) = *pid else {
        return None;
    };
    let [Object::Unicode(tag), Object::Class { module_name, class_name }, Object::Unicode(key), _, numel] =
        <[Object; 5]>::try_from(pid).ok()?
    else {
        return None;
    };
    let ints = |items: Vec<Object>| items.iter().map(as_usize).collect::<Option<Vec<_>>>();
    (tag == "storage").then_some(())?;
    Some(TensorRecord {
        name,
        storage_type: format!("{module_name}.{class_name}"),
        storage_key: key,
        storage_numel: as_usize(&numel)?,
        offset: as_usize(&offset)?,
        shape: ints(shape)?,
        stride: ints(stride)?,
    })
}

fn as_usize(obj: &Object) -> Option<usize> {
    match *obj {
        Object::Int(i) => usize::try_from(i).ok(),
        Object::Long(i) => usize::try_from(i).ok(),
        _ => None,
    }
}

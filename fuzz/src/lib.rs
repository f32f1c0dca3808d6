//! Shared parts of the fuzz targets: seed corpora (generated, never copied from elsewhere into the
//! repository), a seeded RNG, weights for the protocol target, and a torch-format archive writer.
//!
//! Each target calls [`install_seeds`] from libFuzzer's init hook, which runs before libFuzzer
//! reads its corpus directories: a fresh clone (CI) therefore starts from the same seeds as a
//! developer's machine, and `fuzz/corpus/` stays out of git.

use std::io::{Cursor, Write};
use std::path::PathBuf;

use intentmotion_core::format::{FormatError, MAX_ROW_SHIFT, TensorVisitor};
use intentmotion_core::{
    BLOCKS, ClassifierWeights, FEATURES, FRAMES_IN, Frame, HEAD_HIDDEN1, HEAD_HIDDEN2, INTENTIONS, Linear,
    PredictorWeights,
};

/// Named seed inputs.
pub type Seeds = Vec<(String, Vec<u8>)>;

/// Writes `seeds()` as `seed-<name>` files into the first corpus directory on the command line,
/// unless it already holds a `seed-*` file. Does nothing when libFuzzer is given a file (a
/// reproducer run) or no directory.
pub fn install_seeds(seeds: impl FnOnce() -> Seeds) {
    let Some(dir) = std::env::args().skip(1).filter(|a| !a.starts_with('-')).map(PathBuf::from).find(|p| p.is_dir())
    else {
        return;
    };
    let seeded = std::fs::read_dir(&dir)
        .map(|entries| entries.flatten().any(|e| e.file_name().to_string_lossy().starts_with("seed-")))
        .unwrap_or(true);
    if seeded {
        return;
    }
    let seeds = seeds();
    let count = seeds.len();
    for (name, bytes) in seeds {
        let path = dir.join(format!("seed-{name}"));
        if let Err(e) = std::fs::write(&path, bytes) {
            eprintln!("cannot write seed {}: {e}", path.display());
        }
    }
    eprintln!("INFO: wrote {count} seed inputs into {}", dir.display());
}

/// The shared data folder (`$INTENTMOTION_SHARED`, else `../shared` beside the repository), if present.
pub fn shared_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("INTENTMOTION_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared")));
    dir.is_dir().then_some(dir)
}

/// xorshift64*: a tiny seeded generator, the same sequence on every machine.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator from `seed` (0 is mapped to a fixed non-zero state).
    pub fn new(seed: u64) -> Self {
        Self(if seed == 0 { 0x9E37_79B9_7F4A_7C15 } else { seed })
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in `[-scale, scale)`.
    pub fn symmetric(&mut self, scale: f32) -> f32 {
        (self.unit() * 2.0 - 1.0) * scale
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }
}

/// Fills every tensor with small random values: f32 in ±`scale`, any i8, row shifts in
/// `0..=MAX_ROW_SHIFT`, bf16 scales in [0, 0.03).
pub struct RandomFill<'a>(pub &'a mut Rng, pub f32);

impl TensorVisitor for RandomFill<'_> {
    type Error = FormatError;

    fn f32s(&mut self, values: &mut [f32]) -> Result<(), FormatError> {
        values.iter_mut().for_each(|v| *v = self.0.symmetric(self.1));
        Ok(())
    }

    fn i8s(&mut self, values: &mut [i8]) -> Result<(), FormatError> {
        values.iter_mut().for_each(|v| *v = self.0.next_u64() as i8);
        Ok(())
    }

    fn row_shifts(&mut self, values: &mut [i8]) -> Result<(), FormatError> {
        values.iter_mut().for_each(|v| *v = self.0.below(MAX_ROW_SHIFT as u64 + 1) as i8);
        Ok(())
    }

    fn bf16s(&mut self, values: &mut [u16]) -> Result<(), FormatError> {
        values.iter_mut().for_each(|v| *v = ((self.0.unit() * 0.03).to_bits() >> 16) as u16);
        Ok(())
    }
}

/// A predictor with small seeded random weights.
pub fn random_predictor(seed: u64, conditioned: bool) -> Box<PredictorWeights<f32>> {
    let mut weights = Box::new(PredictorWeights::zeroed(conditioned));
    let _ = weights.visit(&mut RandomFill(&mut Rng::new(seed), 0.05));
    weights
}

/// A classifier with small seeded random weights.
pub fn random_classifier(seed: u64) -> Box<ClassifierWeights<f32>> {
    let mut weights = Box::new(ClassifierWeights::zeroed());
    let _ = weights.visit(&mut RandomFill(&mut Rng::new(seed), 0.05));
    weights
}

/// A protocol frame line `{"t":..,"joints":[..]}` (with `,"valid":m` when `valid` is given).
pub fn frame_line(t: u64, joints: &Frame, valid: Option<u16>) -> String {
    let numbers: Vec<String> = joints.iter().map(|v| v.to_string()).collect();
    match valid {
        Some(mask) => format!(r#"{{"t":{t},"joints":[{}],"valid":{mask}}}"#, numbers.join(",")),
        None => format!(r#"{{"t":{t},"joints":[{}]}}"#, numbers.join(",")),
    }
}

/// A plausible standing skeleton drifting with `k`, `[3 * joint + axis]` metres.
pub fn skeleton(k: usize) -> Frame {
    const REST: Frame = [
        0.0, 0.0, 1.6, 0.0, -0.2, 1.4, 0.0, 0.2, 1.4, 0.0, -0.3, 1.1, 0.0, 0.3, 1.1, 0.1, -0.3, 0.9, 0.1, 0.3, 0.9,
        0.0, -0.1, 1.0, 0.0, 0.1, 1.0,
    ];
    core::array::from_fn(|f| REST[f] + 0.01 * k as f32 * if f % 3 == 0 { 1.0 } else { 0.1 })
}

// ------------------------------------------------------------------ torch-format archives

/// One tensor of a state dict: name, shape (outermost first), row-major values.
pub type NamedTensor = (String, Vec<usize>, Vec<f32>);

/// `torch.save(state_dict)`'s `data.pkl` (pickle protocol 2): tensor `i` lives in storage `"i"`.
pub fn state_dict_pickle(tensors: &[NamedTensor]) -> Vec<u8> {
    fn global(p: &mut Vec<u8>, module: &str, name: &str) {
        p.push(b'c');
        p.extend_from_slice(format!("{module}\n{name}\n").as_bytes());
    }
    fn unicode(p: &mut Vec<u8>, s: &str) {
        p.push(b'X');
        p.extend_from_slice(&(s.len() as u32).to_le_bytes());
        p.extend_from_slice(s.as_bytes());
    }
    fn int(p: &mut Vec<u8>, v: usize) {
        p.push(b'J');
        p.extend_from_slice(&(v as i32).to_le_bytes());
    }
    fn ints(p: &mut Vec<u8>, values: &[usize]) {
        p.push(b'(');
        values.iter().for_each(|&v| int(p, v));
        p.push(b't');
    }
    let mut p = vec![0x80, 2];
    global(&mut p, "collections", "OrderedDict");
    p.extend_from_slice(b")R(");
    for (key, (name, shape, data)) in tensors.iter().enumerate() {
        unicode(&mut p, name);
        global(&mut p, "torch._utils", "_rebuild_tensor_v2");
        p.extend_from_slice(b"((");
        unicode(&mut p, "storage");
        global(&mut p, "torch", "FloatStorage");
        unicode(&mut p, &key.to_string());
        unicode(&mut p, "cpu");
        int(&mut p, data.len());
        p.extend_from_slice(b"tQ");
        int(&mut p, 0);
        ints(&mut p, shape);
        let strides: Vec<usize> = (0..shape.len()).map(|d| shape[d + 1..].iter().product()).collect();
        ints(&mut p, &strides);
        p.push(0x89); // requires_grad = False
        global(&mut p, "collections", "OrderedDict");
        p.extend_from_slice(b")RtR");
    }
    p.push(b'u');
    p.push(b'}');
    unicode(&mut p, "_metadata");
    global(&mut p, "collections", "OrderedDict");
    p.extend_from_slice(b")Rsb.");
    p
}

/// A zip laid out like `torch.save`'s: `archive/data.pkl`, `archive/byteorder`, `archive/data/<key>`.
pub fn torch_zip(pickle: &[u8], storages: &[(String, Vec<u8>)]) -> Vec<u8> {
    let mut w = zip::ZipWriter::new(Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    let mut put = |name: String, bytes: &[u8]| {
        w.start_file(name, opts).and_then(|()| w.write_all(bytes).map_err(Into::into)).expect("in-memory zip");
    };
    put("archive/data.pkl".into(), pickle);
    put("archive/byteorder".into(), b"little");
    for (key, bytes) in storages {
        put(format!("archive/data/{key}"), bytes);
    }
    w.finish().expect("in-memory zip").into_inner()
}

/// The checkpoint `torch.save` writes for `tensors`.
pub fn checkpoint(tensors: &[NamedTensor]) -> Vec<u8> {
    let storages: Vec<(String, Vec<u8>)> = tensors
        .iter()
        .enumerate()
        .map(|(key, (_, _, data))| (key.to_string(), data.iter().flat_map(|v| v.to_le_bytes()).collect()))
        .collect();
    torch_zip(&state_dict_pickle(tensors), &storages)
}

fn linear<const IN: usize, const OUT: usize>(out: &mut Vec<NamedTensor>, prefix: &str, l: &Linear<f32, IN, OUT>) {
    // PyTorch stores `[out][in]`; core stores input-major `[in][out]`.
    let weight = (0..OUT).flat_map(|o| (0..IN).map(move |i| l.matrix.weight[i][o])).collect();
    out.push((format!("{prefix}.weight"), vec![OUT, IN], weight));
    out.push((format!("{prefix}.bias"), vec![OUT], l.bias.to_vec()));
}

fn backbone(out: &mut Vec<NamedTensor>, b: &intentmotion_core::Backbone<f32>, module: &str) {
    linear(out, &format!("{module}motion_fc_in"), &b.fc_in);
    for (i, block) in b.blocks.iter().enumerate().take(BLOCKS) {
        let p = format!("{module}motion_mlp.mlps.{i}");
        let w = (0..FRAMES_IN).flat_map(|o| (0..FRAMES_IN).map(move |i| block.temporal.weight[i][o])).collect();
        out.push((format!("{p}.fc0.fc.weight"), vec![FRAMES_IN, FRAMES_IN], w));
        out.push((format!("{p}.fc0.fc.bias"), vec![FRAMES_IN], vec![0.25; FRAMES_IN]));
        out.push((format!("{p}.norm0.alpha"), vec![1, FEATURES, 1], block.alpha.to_vec()));
        out.push((format!("{p}.norm0.beta"), vec![1, FEATURES, 1], block.beta.to_vec()));
    }
    linear(out, &format!("{module}motion_fc_out"), &b.fc_out);
}

/// The state dict of a predictor, named as in the authors' checkpoints (`module` is `""` or `"module."`).
pub fn predictor_tensors(w: &PredictorWeights<f32>, module: &str) -> Vec<NamedTensor> {
    let mut out = Vec::new();
    backbone(&mut out, &w.backbone, module);
    if w.conditioned {
        out.push((
            format!("{module}motion_int.weight"),
            vec![INTENTIONS, FEATURES],
            w.embedding.as_flattened().to_vec(),
        ));
    }
    out
}

/// The state dict of a classifier (mean-pooling head).
pub fn classifier_tensors(w: &ClassifierWeights<f32>) -> Vec<NamedTensor> {
    let mut out = Vec::new();
    backbone(&mut out, &w.backbone, "");
    linear::<FEATURES, HEAD_HIDDEN1>(&mut out, "int_classifier.0", &w.head.hidden1);
    linear::<HEAD_HIDDEN1, HEAD_HIDDEN2>(&mut out, "int_classifier.2", &w.head.hidden2);
    linear::<HEAD_HIDDEN2, INTENTIONS>(&mut out, "int_classifier.4", &w.head.logits);
    out
}

//! Batch-1, single-thread latency of the `core` forward pass (predictor forward, 25-frame
//! rollout, classifier forward, streaming push + predict) and of the trainer library's own forward
//! (candle) of the same model on the same weights, in one run so the ratio is measured side by side.
//!
//! Run with `RAYON_NUM_THREADS=1 cargo bench -p intentmotion-trainer --bench forward` so that
//! candle, like `core`, uses one thread. The build uses AVX2 and FMA (`.cargo/config.toml`:
//! x86-64-v3); `RUSTFLAGS="-C target-cpu=native"` (with its own `CARGO_TARGET_DIR`) uses the
//! build machine's full vector width (AVX-512 where it has it). The summary names the host tile
//! `core` was built with. Weights: the authors' checkpoints from `$INTENTMOTION_SHARED/checkpoints` when present
//! (default `../shared`), else the seeded initialisation (the timing does not depend on the values).

use std::hint::black_box;
use std::path::PathBuf;

use candle_core::{Device, Tensor};
use criterion::{Criterion, criterion_group};
use intentmotion_core::linear::{TILE_COLS, host_tile_rows};
use intentmotion_core::protocol::{REPLY_CAPACITY, Session};
use intentmotion_core::stream::StreamConfig;
use intentmotion_core::{EndEffector, FEATURES, FRAMES_IN, Intention, RolloutScratch, Scratch, Window};
use intentmotion_trainer::import::{ImportedModel, import};
use intentmotion_trainer::{init, model, pth};

fn shared() -> PathBuf {
    std::env::var_os("INTENTMOTION_SHARED")
        .map_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared")), PathBuf::from)
}

fn window() -> Window {
    let frames = core::array::from_fn(|t| core::array::from_fn(|f| 0.3 * (f as f32 * 0.7 + t as f32 * 0.05).sin()));
    Window::new(frames).unwrap_or_else(|e| panic!("{e}"))
}

fn bench(c: &mut Criterion) {
    let checkpoint =
        |name: &str| pth::read_state_dict(&shared().join("checkpoints").join(name)).ok().and_then(|sd| import(sd).ok());
    let predictor = match checkpoint("best_model.pth") {
        Some(ImportedModel::Predictor(w)) => w,
        _ => init::predictor(888, true, intentmotion_core::BLOCKS),
    };
    let classifier = match checkpoint("classifier_best.pth") {
        Some(ImportedModel::Classifier(w)) => w,
        _ => init::classifier(888, intentmotion_core::BLOCKS),
    };
    let window = window();
    let mut scratch = Box::new(Scratch::new());
    let mut rollout = Box::new(RolloutScratch::new());
    c.bench_function("core predictor forward", |b| {
        b.iter(|| predictor.forward(black_box(&window), Intention::Collaborative, EndEffector::UNKNOWN, &mut scratch))
    });
    c.bench_function("core predictor rollout25", |b| {
        b.iter(|| predictor.rollout(black_box(&window), Intention::Collaborative, EndEffector::UNKNOWN, &mut rollout))
    });
    c.bench_function("core classifier forward", |b| {
        b.iter(|| {
            classifier.classify(black_box(&window), black_box(EndEffector::at(Some([0.5, -1.0, 1.0]))), &mut scratch)
        })
    });

    // Streaming: one JSON frame line in, then a 10-frame predict command, through the UART session.
    let mut session = Box::new(Session::new(&predictor, &classifier, StreamConfig::DEFAULT));
    let mut reply = vec![0u8; REPLY_CAPACITY];
    let frame_line = |t: u64| {
        let joints: Vec<String> = window.frames()[(t as usize) % FRAMES_IN].iter().map(|v| format!("{v:?}")).collect();
        format!("{{\"t\":{t},\"joints\":[{}]}}", joints.join(","))
    };
    let mut t = 0u64;
    for _ in 0..FRAMES_IN {
        t += 33;
        let _ = session.handle_line(frame_line(t).as_bytes(), &mut reply);
    }
    let predict = br#"{"cmd":"predict","intention":0}"#;
    c.bench_function("core session push + predict", |b| {
        b.iter(|| {
            t += 33;
            let line = frame_line(t);
            let _ = session.handle_line(black_box(line.as_bytes()), &mut reply);
            session.handle_line(black_box(predict), &mut reply)
        })
    });

    // The peer: candle's forward of the same predictor on the same weights, batch 1.
    let device = Device::Cpu;
    let peer = model::Predictor::from_weights(&predictor, &device).unwrap_or_else(|e| panic!("{e}"));
    let inputs = Tensor::from_slice(window.frames().as_flattened(), (1, FRAMES_IN, FEATURES), &device)
        .unwrap_or_else(|e| panic!("{e}"));
    let label = Tensor::new(&[0u32], &device).unwrap_or_else(|e| panic!("{e}"));
    c.bench_function("candle predictor forward (peer)", |b| b.iter(|| peer.forward(black_box(&inputs), &label)));
}

criterion_group!(benches, bench);

/// Criterion's file `name` of benchmark `id`, if it was written after `since`.
fn criterion_json(id: &str, name: &str, since: std::time::SystemTime) -> Option<serde_json::Value> {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../target")), PathBuf::from);
    let path = target.join("criterion").join(id).join("new").join(name);
    if std::fs::metadata(&path).and_then(|m| m.modified()).ok()? < since {
        return None;
    }
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// Criterion's median estimate of benchmark `id`, in µs, if it was measured after `since`.
fn median_us(id: &str, since: std::time::SystemTime) -> Option<f64> {
    Some(criterion_json(id, "estimates.json", since)?.pointer("/median/point_estimate")?.as_f64()? / 1e3)
}

/// The time per iteration of benchmark `id`'s fastest sample, in µs, if it was measured after
/// `since`: other processes only ever add time, so on a shared machine this is the steadier figure.
fn fastest_us(id: &str, since: std::time::SystemTime) -> Option<f64> {
    let samples = criterion_json(id, "sample.json", since)?;
    let (iters, times) = (samples.get("iters")?.as_array()?, samples.get("times")?.as_array()?);
    let per_iter = iters.iter().zip(times).filter_map(|(n, t)| Some(t.as_f64()? / n.as_f64()?));
    per_iter.reduce(f64::min).map(|ns| ns / 1e3)
}

/// The vector width `core` was compiled for (its AVX-512 tile is chosen at run time, see the
/// summary's host tile).
const VECTORS: &str = if cfg!(target_feature = "avx512f") {
    "built for AVX-512"
} else if cfg!(target_feature = "avx2") {
    "built for AVX2"
} else {
    "built without AVX2"
};

fn main() {
    let started = std::time::SystemTime::now();
    benches();
    Criterion::default().configure_from_args().final_summary();
    // The ratios measured side by side above (absent if either was filtered out).
    let (core, peer) = ("core predictor forward", "candle predictor forward (peer)");
    let estimates = [
        ("medians", median_us(core, started), median_us(peer, started)),
        ("fastest samples", fastest_us(core, started), fastest_us(peer, started)),
    ];
    let build = format!("{VECTORS}, host tile {} × {TILE_COLS}", host_tile_rows());
    for (what, core, peer) in estimates {
        if let (Some(core), Some(peer)) = (core, peer) {
            println!(
                "predictor forward {what}: core {core:.1} µs, candle {peer:.1} µs: core is {:.2}× faster ({build})",
                peer / core
            );
        }
    }
}

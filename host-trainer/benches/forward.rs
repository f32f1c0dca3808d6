//! Batch-1, single-thread latency of the `core` forward pass (predictor forward, 25-frame
//! rollout, classifier forward, streaming push + predict) and of the trainer library's own forward
//! (candle) of the same model on the same weights, in one run so the ratio is measured side by side.
//!
//! Run with `RAYON_NUM_THREADS=1 cargo bench -p intentmotion-trainer --bench forward` so that
//! candle, like `core`, uses one thread. Weights: the authors' checkpoints from
//! `$INTENTMOTION_SHARED/checkpoints` when present (default `../shared`), else the seeded
//! initialisation (the timing does not depend on the values).

use std::hint::black_box;
use std::path::PathBuf;

use candle_core::{Device, Tensor};
use criterion::{Criterion, criterion_group};
use intentmotion_core::protocol::{REPLY_CAPACITY, Session};
use intentmotion_core::stream::StreamConfig;
use intentmotion_core::{FEATURES, FRAMES_IN, Intention, RolloutScratch, Scratch, Window};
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
        _ => init::predictor(888, true),
    };
    let classifier = match checkpoint("classifier_best.pth") {
        Some(ImportedModel::Classifier(w)) => w,
        _ => init::classifier(888),
    };
    let window = window();
    let mut scratch = Box::new(Scratch::new());
    let mut rollout = Box::new(RolloutScratch::new());
    c.bench_function("core predictor forward", |b| {
        b.iter(|| predictor.forward(black_box(&window), Intention::Collaborative, &mut scratch))
    });
    c.bench_function("core predictor rollout25", |b| {
        b.iter(|| predictor.rollout(black_box(&window), Intention::Collaborative, &mut rollout))
    });
    c.bench_function("core classifier forward", |b| b.iter(|| classifier.classify(black_box(&window), &mut scratch)));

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

/// Criterion's median estimate of benchmark `id`, in µs, if it was written after `since`.
fn median_us(id: &str, since: std::time::SystemTime) -> Option<f64> {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../target")), PathBuf::from);
    let path = target.join("criterion").join(id).join("new/estimates.json");
    if std::fs::metadata(&path).and_then(|m| m.modified()).ok()? < since {
        return None;
    }
    let text = std::fs::read_to_string(path).ok()?;
    let estimates: serde_json::Value = serde_json::from_str(&text).ok()?;
    Some(estimates.pointer("/median/point_estimate")?.as_f64()? / 1e3)
}

fn main() {
    let started = std::time::SystemTime::now();
    benches();
    Criterion::default().configure_from_args().final_summary();
    // The ratio of the medians measured side by side above (absent if either was filtered out).
    let medians = (median_us("core predictor forward", started), median_us("candle predictor forward (peer)", started));
    if let (Some(core), Some(peer)) = medians {
        println!(
            "predictor forward medians: core {core:.1} µs, candle {peer:.1} µs: core is {:.2}× faster",
            peer / core
        );
    }
}

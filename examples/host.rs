//! IntentMotion on a host (a robot computer, a ROS node): weight files read at run time, a trial
//! streamed frame by frame, the intention and the right hand's predicted path printed per frame.
//! Copy it into your own crate with `intentmotion-core` (features `std`) as its only dependency.
//!
//! ```sh
//! cargo run --release --example host                                   # weights/*.imw, a synthetic reach
//! cargo run --release --example host -- P.imw C.imw TRIAL.csv          # your weights and a trial CSV
//! ```
//!
//! A trial CSV has the training layout (docs/training.md): a header row, then per frame `t` (the
//! frame number at 30 Hz), 27 joint values in metres, `ree_x, ree_y, ree_z` (the robot's end
//! effector) and `intention`.

use std::error::Error;
use std::path::Path;

use intentmotion_core::format::{read_classifier, read_predictor};
use intentmotion_core::stream::ALL_JOINTS;
use intentmotion_core::{
    ClassifierWeights, FEATURES, Frame, FrameStream, PredictorWeights, RIGHT_WRIST, RolloutScratch, Scratch,
    StreamConfig,
};

/// One tracker frame: 27 joint values and the robot's end effector, metres.
type TrackerFrame = (Frame, [f32; 3]);

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let (predictor_path, classifier_path) = match &args[..] {
        [p, c, ..] => (Path::new(p).to_path_buf(), Path::new(c).to_path_buf()),
        _ => (root.join("weights/predictor.imw"), root.join("weights/classifier.imw")),
    };
    // The weights are about 0.5 MB each: on the heap, read from their files.
    let mut predictor = Box::new(PredictorWeights::<f32>::zeroed(true));
    read_predictor(&std::fs::read(&predictor_path)?, &mut predictor)?;
    let mut classifier = Box::new(ClassifierWeights::<f32>::zeroed());
    read_classifier(&std::fs::read(&classifier_path)?, &mut classifier)?;
    let frames = match args.get(2) {
        Some(csv) => read_trial(Path::new(csv))?,
        None => synthetic_reach(),
    };

    let mut stream = FrameStream::new(StreamConfig::DEFAULT);
    let mut scratch = Box::new(Scratch::new());
    let mut rollout = Box::new(RolloutScratch::new());
    println!(
        "frame,intention,logit_collaborative,logit_non_collaborative,hand_x_0.33s,hand_y_0.33s,hand_z_0.33s,hand_x_0.83s,hand_y_0.83s,hand_z_0.83s"
    );
    for (k, (joints, gripper)) in frames.iter().enumerate() {
        // 30 Hz: 33 or 34 ms steps.
        let t_ms = (k as u64 * 100).div_ceil(3);
        stream.push_with_end_effector(t_ms, joints, ALL_JOINTS, Some(*gripper))?;
        let Ok(window) = stream.window() else { continue }; // fewer than 50 usable frames yet
        let ee = stream.end_effector();
        let verdict = classifier.classify(&window, ee, &mut scratch)?;
        let future = predictor.rollout(&window, verdict.intention, ee, &mut rollout)?; // [25][27] m
        let hand = |n: usize| &future[n - 1][3 * RIGHT_WRIST..3 * RIGHT_WRIST + 3];
        let numbers: Vec<String> =
            verdict.logits.iter().chain(hand(10)).chain(hand(25)).map(|v| format!("{v:.4}")).collect();
        println!("{k},{},{}", verdict.intention.label(), numbers.join(","));
    }
    Ok(())
}

/// The frames of a trial CSV (training layout): joints from columns 1..28, end effector 28..31.
fn read_trial(path: &Path) -> Result<Vec<TrackerFrame>, Box<dyn Error>> {
    let text = std::fs::read_to_string(path)?;
    let mut frames = Vec::new();
    for (line, row) in text.lines().enumerate().skip(1) {
        let values: Vec<f32> = row.split(',').map(|v| v.trim().parse()).collect::<Result<_, _>>()?;
        let (Some(joints), Some(ee)) = (values.get(1..1 + FEATURES), values.get(1 + FEATURES..4 + FEATURES)) else {
            return Err(format!("{}: line {}: expected at least 31 columns", path.display(), line + 1).into());
        };
        frames.push((joints.try_into()?, ee.try_into()?));
    }
    Ok(frames)
}

/// 90 frames of a person standing 1.2 m in front of the robot's gripper and reaching for it with
/// the right hand from frame 40 on.
fn synthetic_reach() -> Vec<TrackerFrame> {
    // Rest pose, metres: facing +x, the person's left towards +y, z up.
    let rest: [[f32; 3]; 9] = [
        [0.0, 0.0, 1.62],
        [0.0, 0.19, 1.44],
        [0.0, -0.19, 1.44],
        [0.02, 0.24, 1.17],
        [0.02, -0.24, 1.17],
        [0.05, 0.26, 0.92],
        [0.05, -0.26, 0.92],
        [0.0, 0.15, 0.95],
        [0.0, -0.15, 0.95],
    ];
    let gripper = [1.2, -0.1, 1.1];
    (0..90)
        .map(|k| {
            let reach = ((k as f32 - 40.0) / 30.0).clamp(0.0, 1.0);
            let mut frame = [0.0; FEATURES];
            for (joint, point) in rest.iter().enumerate() {
                for (axis, value) in point.iter().enumerate() {
                    frame[3 * joint + axis] = *value;
                }
            }
            // The right wrist (and, half as far, the elbow) moves towards the gripper.
            for (joint, share) in [(RIGHT_WRIST, 0.8), (4, 0.4)] {
                for axis in 0..3 {
                    let at = &mut frame[3 * joint + axis];
                    *at += reach * share * (gripper[axis] - *at);
                }
            }
            (frame, gripper)
        })
        .collect()
}

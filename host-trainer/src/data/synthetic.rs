//! Seeded synthetic handover trials: the default dataset of `intentmotion demo` and the tests.
//!
//! Layout and conventions follow the `dhd-handover` receiver track: 30 Hz, metres, z up, the
//! person walks in the x/y plane towards an end effector held still at 1.0–1.2 m height near the
//! origin, starting 2–4 m away (mostly on the +x side). Each trial is one of:
//!
//! - **collaborative** (label 0, every even trial): walks up, decelerates, starts reaching with
//!   the right hand (joint 6; the elbow follows by two-bone IK, leaning forward if needed) in
//!   the last 0.3–0.8 m, stops 0.2–0.5 m from the end effector and holds the wrist at it;
//! - **non-collaborative** (label 1, odd trials), half of them *stopping short* (a long gentle
//!   deceleration to a stop 1.1–1.9 m away, hands low) and half *walking past* (0.8–1.4 m to
//!   one side of the end effector, hands low, the trial ending 0.8–2 m past it).
//!
//! Per trial: body scale 0.85–1.15 (nose ≈ 1.60 m, shoulders ≈ 1.42 m and 0.35 m apart, hips
//! ≈ 0.95 m and 0.20 m apart, upper arm 0.27 m, forearm 0.26 m, all × scale), walking speed
//! 0.5–1.2 m/s, straight or curved (cubic Bézier) path, gait with the step frequency (vertical
//! bob, lateral sway, counter-rotating hips and shoulders, arm swing, all fading as the person
//! slows), a slow standing sway, and Gaussian tracker noise on every joint coordinate. The
//! intention label is constant per trial. Trials are 90–200 frames long: long walks lose their
//! first frames, short ones are padded by standing / holding longer.
//!
//! Deterministic: the same [`SyntheticConfig`] gives a bit-identical [`Dataset`] (a small
//! built-in SplitMix64 generator, no external RNG whose streams could change between versions;
//! trial `i` depends only on the seed and `i`).

use std::f32::consts::TAU;

use intentmotion_core::dims::{FEATURES, Frame, JOINTS};

use super::{Dataset, Trial};

/// Frame period of the generated trials (30 Hz).
pub const DT: f32 = 1.0 / 30.0;
/// Shortest generated trial, frames.
pub const MIN_FRAMES: usize = 90;
/// Longest generated trial, frames.
pub const MAX_FRAMES: usize = 200;

/// What to generate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SyntheticConfig {
    /// Number of trials; even-numbered trials are collaborative, odd ones not.
    pub trials: usize,
    /// Seed of the generator.
    pub seed: u64,
    /// Folds to spread the trials over, in consecutive blocks (as in `dhd-handover`); 0 is 1.
    pub folds: usize,
    /// Standard deviation of the tracker noise added to each joint coordinate, metres.
    pub noise_std: f32,
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        Self { trials: 200, seed: 0x1A7E_4D07, folds: 10, noise_std: 0.005 }
    }
}

/// Generates the dataset described by `cfg` (see the module docs).
pub fn generate(cfg: SyntheticConfig) -> Dataset {
    let folds = cfg.folds.max(1);
    let trials = (0..cfg.trials)
        .map(|i| {
            let mut rng = Rng::new(cfg.seed, i as u64);
            let mut trial = trial(&mut rng, i % 2 == 0, cfg.noise_std);
            trial.name = format!("synthetic_{i:04}.csv");
            trial.fold = i * folds / cfg.trials;
            trial
        })
        .collect();
    Dataset { trials }
}

type V3 = [f32; 3];

fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn mul(a: V3, k: f32) -> V3 {
    [a[0] * k, a[1] * k, a[2] * k]
}

fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: V3) -> f32 {
    dot(a, a).sqrt()
}

/// `a / |a|`, or `fallback` if `a` is (nearly) zero.
fn unit(a: V3, fallback: V3) -> V3 {
    let n = norm(a);
    if n > 1e-6 { mul(a, 1.0 / n) } else { fallback }
}

fn lerp(a: V3, b: V3, t: f32) -> V3 {
    add(a, mul(sub(b, a), t))
}

/// Minimum-jerk profile on [0, 1].
fn min_jerk(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
}

/// SplitMix64 (Steele, Lea & Flood 2014): tiny, fast, good enough for synthetic data.
struct Rng {
    state: u64,
    spare: Option<f32>,
}

impl Rng {
    fn new(seed: u64, stream: u64) -> Self {
        let mut rng = Self { state: seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03), spare: None };
        rng.next_u64();
        rng
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }

    /// Uniform in [lo, hi).
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }

    fn chance(&mut self, p: f32) -> bool {
        self.unit() < p
    }

    /// Standard normal (Box–Muller, both values used).
    fn normal(&mut self) -> f32 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let r = (-2.0 * (1.0 - self.unit()).ln()).sqrt();
        let angle = TAU * self.unit();
        self.spare = Some(r * angle.sin());
        r * angle.cos()
    }
}

/// Body dimensions of one person, metres.
struct Body {
    hip_height: f32,
    hip_half_width: f32,
    shoulder_height: f32,
    shoulder_half_width: f32,
    nose_height: f32,
    nose_forward: f32,
    upper_arm: f32,
    forearm: f32,
}

impl Body {
    fn random(rng: &mut Rng) -> Self {
        let s = rng.range(0.85, 1.15);
        let mut jitter = |x: f32| x * s * rng.range(0.96, 1.04);
        Self {
            hip_height: jitter(0.95),
            hip_half_width: jitter(0.10),
            shoulder_height: jitter(1.42),
            shoulder_half_width: jitter(0.175),
            nose_height: jitter(1.60),
            nose_forward: jitter(0.10),
            upper_arm: jitter(0.27),
            forearm: jitter(0.26),
        }
    }

    fn arm(&self) -> f32 {
        self.upper_arm + self.forearm
    }
}

/// A cubic Bézier path in the floor plane, tabulated by arc length.
struct Path {
    points: Vec<[f32; 2]>,
    lengths: Vec<f32>,
}

impl Path {
    const SAMPLES: usize = 128;

    /// Joined cubic Bézier segments, each given by its 4 control points.
    fn cubics(segments: &[[[f32; 2]; 4]]) -> Self {
        let mut points = Vec::with_capacity(segments.len() * Self::SAMPLES + 1);
        for (k, p) in segments.iter().enumerate() {
            let at = |t: f32| {
                let u = 1.0 - t;
                let w = [u * u * u, 3.0 * u * u * t, 3.0 * u * t * t, t * t * t];
                [0, 1].map(|axis| w.iter().zip(p).map(|(w, p)| w * p[axis]).sum::<f32>())
            };
            let first = usize::from(k > 0);
            points.extend((first..=Self::SAMPLES).map(|i| at(i as f32 / Self::SAMPLES as f32)));
        }
        let mut lengths = vec![0.0];
        let mut total = 0.0;
        for pair in points.windows(2) {
            total += (pair[1][0] - pair[0][0]).hypot(pair[1][1] - pair[0][1]);
            lengths.push(total);
        }
        Self { points, lengths }
    }

    fn length(&self) -> f32 {
        self.lengths.last().copied().unwrap_or(0.0)
    }

    /// Position and unit tangent at arc length `s` (clamped to the path).
    fn at(&self, s: f32) -> ([f32; 2], [f32; 2]) {
        let i = self.lengths.partition_point(|&l| l < s).clamp(1, self.points.len() - 1);
        let (a, b) = (self.points[i - 1], self.points[i]);
        let seg = self.lengths[i] - self.lengths[i - 1];
        let t = if seg > 0.0 { ((s - self.lengths[i - 1]) / seg).clamp(0.0, 1.0) } else { 0.0 };
        let d = unit([b[0] - a[0], b[1] - a[1], 0.0], [1.0, 0.0, 0.0]);
        ([a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t], [d[0], d[1]])
    }
}

/// The whole-body state of one frame, from which the joints follow.
struct Pose {
    /// Pelvis position on the floor.
    position: [f32; 2],
    /// Facing direction (unit, floor plane).
    facing: [f32; 2],
    /// Gait amplitude: the walking speed in m/s (0 standing).
    gait: f32,
    /// Gait phase, radians (one stride per 2π).
    phase: f32,
    /// Forward torso lean, radians.
    lean: f32,
    /// Right-hand reach progress 0..1 towards `reach_target`.
    reach: f32,
    reach_target: V3,
    /// Slow standing sway, metres (to the right).
    idle: f32,
}

impl Pose {
    /// The 9 joints (noise-free).
    fn joints(&self, body: &Body) -> [V3; JOINTS] {
        let f = [self.facing[0], self.facing[1], 0.0];
        let r = [self.facing[1], -self.facing[0], 0.0];
        let z = [0.0, 0.0, 1.0];
        let origin = [self.position[0], self.position[1], 0.0];
        let a = self.gait;
        let sin = self.phase.sin();
        let sway = 0.02 * body.hip_height * a * sin + self.idle;
        let bob = 0.012 * body.hip_height * a * (2.0 * self.phase).cos();
        let (hip_yaw, shoulder_yaw) = (0.10 * a * sin, -0.07 * a * sin);
        let hip_z = body.hip_height + bob;
        let (lean_sin, lean_cos) = self.lean.sin_cos();
        // Body-local (forward, right, up) → world; points above the hips lean forward about them.
        let world = |fwd: f32, right: f32, up: f32, leans: bool| {
            let (fwd, up) = if leans {
                let rel = up - hip_z;
                (fwd * lean_cos + rel * lean_sin, hip_z + rel * lean_cos - fwd * lean_sin)
            } else {
                (fwd, up)
            };
            add(add(origin, mul(f, fwd)), add(mul(r, right), mul(z, up)))
        };
        let pair = |half: f32, yaw: f32, up: f32, leans: bool| {
            let (s, c) = yaw.sin_cos();
            let left = world(half * s, sway - half * c, up, leans);
            let right = world(-half * s, sway + half * c, up, leans);
            (left, right)
        };
        let (left_hip, right_hip) = pair(body.hip_half_width, hip_yaw, hip_z, false);
        let (left_shoulder, right_shoulder) =
            pair(body.shoulder_half_width, shoulder_yaw, body.shoulder_height + bob, true);
        let nose = world(body.nose_forward, sway, body.nose_height + bob, true);
        // Hanging arms swing opposite to the legs; `out` points away from the body.
        let hanging = |shoulder: V3, swing: f32, out: V3| {
            let abduct = 0.08_f32;
            let dir = |angle: f32| {
                let (s, c) = angle.sin_cos();
                add(mul(f, s * abduct.cos()), sub(mul(out, abduct.sin()), mul(z, c * abduct.cos())))
            };
            let elbow = add(shoulder, mul(dir(swing), body.upper_arm));
            let wrist = add(elbow, mul(dir(swing + 0.2 + 0.1 * a), body.forearm));
            (elbow, wrist)
        };
        let swing = 0.3 * a.min(1.0) * sin;
        let (left_elbow, left_wrist) = hanging(left_shoulder, -swing, mul(r, -1.0));
        let (hang_elbow, hang_wrist) = hanging(right_shoulder, swing, r);
        let (right_elbow, right_wrist) = if self.reach > 0.0 {
            let wrist = lerp(hang_wrist, self.reach_target, self.reach);
            let pole = add(sub(hang_elbow, right_shoulder), mul(r, 0.3 * self.reach));
            two_bone_ik(right_shoulder, wrist, pole, body.upper_arm, body.forearm)
        } else {
            (hang_elbow, hang_wrist)
        };
        [nose, left_shoulder, right_shoulder, left_elbow, right_elbow, left_wrist, right_wrist, left_hip, right_hip]
    }
}

/// Elbow and wrist of a two-bone arm from `shoulder` towards `target`, the elbow bending
/// towards `pole`. A target out of reach is replaced by the nearest reachable point.
fn two_bone_ik(shoulder: V3, target: V3, pole: V3, upper: f32, fore: f32) -> (V3, V3) {
    let axis = unit(sub(target, shoulder), [0.0, 0.0, -1.0]);
    let d = norm(sub(target, shoulder)).clamp((upper - fore).abs() + 1e-4, upper + fore - 1e-4);
    let along = (upper * upper - fore * fore + d * d) / (2.0 * d);
    let across = (upper * upper - along * along).max(0.0).sqrt();
    let bend = unit(sub(pole, mul(axis, dot(pole, axis))), [0.0, 0.0, -1.0]);
    let elbow = add(shoulder, add(mul(axis, along), mul(bend, across)));
    (elbow, add(shoulder, mul(axis, d)))
}

#[derive(Clone, Copy, PartialEq)]
enum Behaviour {
    Reach,
    StopShort,
    WalkPast,
}

/// One trial (name and fold are set by the caller).
fn trial(rng: &mut Rng, collaborative: bool, noise_std: f32) -> Trial {
    let behaviour = match (collaborative, rng.chance(0.5)) {
        (true, _) => Behaviour::Reach,
        (false, true) => Behaviour::StopShort,
        (false, false) => Behaviour::WalkPast,
    };
    let body = Body::random(rng);
    let ee: V3 = [rng.range(-0.1, 0.1), rng.range(-0.1, 0.1), rng.range(1.0, 1.2)];
    let speed = rng.range(0.5, 1.2);
    let start_distance = rng.range(2.0, 4.0);
    let bearing = rng.range(-0.8, 0.8);
    let curve = if rng.chance(0.5) { rng.range(-0.25, 0.25) * start_distance } else { 0.0 };
    let start = [ee[0] + start_distance * bearing.cos(), ee[1] + start_distance * bearing.sin()];
    // Approach direction `u` (towards the end effector) and its right-hand normal `n`.
    let u = [-bearing.cos(), -bearing.sin()];
    let n = [u[1], -u[0]];
    let at = |along: f32, right: f32| [ee[0] + u[0] * along + n[0] * right, ee[1] + u[1] * along + n[1] * right];

    // Where the walk ends, as (along `u`, to the right) of the end effector.
    let (end, lean) = match behaviour {
        Behaviour::Reach => reach_stance(rng, &body, ee),
        Behaviour::StopShort => ((-rng.range(1.1, 1.9).min(start_distance - 0.6), rng.range(-0.2, 0.2)), 0.0),
        Behaviour::WalkPast => {
            let side = if rng.chance(0.5) { 1.0 } else { -1.0 };
            ((-1.0, side * rng.range(0.8, 1.4)), 0.0)
        }
    };
    // A possibly curved approach that arrives facing along `u` (at the end effector, or, walking
    // past, 1 m before it on a straight line that continues 3 m beyond it).
    let arrive = at(end.0, end.1);
    let chord = [arrive[0] - start[0], arrive[1] - start[1]];
    let third = chord[0].hypot(chord[1]) / 3.0;
    let c1 = [start[0] + chord[0] / 3.0 + n[0] * curve, start[1] + chord[1] / 3.0 + n[1] * curve];
    let c2 = [arrive[0] - u[0] * third, arrive[1] - u[1] * third];
    let mut segments = vec![[start, c1, c2, arrive]];
    if behaviour == Behaviour::WalkPast {
        let on_line = |along: f32| at(along, end.1);
        segments.push([arrive, on_line(0.33), on_line(1.67), on_line(3.0)]);
    }
    let path = Path::cubics(&segments);
    let length = path.length();

    let deceleration = match behaviour {
        Behaviour::Reach => rng.range(0.7, 1.3),
        Behaviour::StopShort => rng.range(0.25, 0.5),
        Behaviour::WalkPast => f32::INFINITY,
    };
    let reach_onset = rng.range(0.3, 0.8);
    let walk_past_end = rng.range(0.8, 2.0);
    let reach_frames = rng.range(0.7, 1.2) / DT;
    let tail_frames = match behaviour {
        Behaviour::WalkPast => 0,
        _ => (rng.range(0.5, 2.0) / DT) as usize,
    };
    let drop_frames = (rng.range(0.0, 0.5) / DT) as usize;
    let idle_phase = rng.range(0.0, TAU);
    let stride_hz = 0.7 + 0.3 * speed;
    let target = add(ee, [-u[0] * 0.05, -u[1] * 0.05, 0.02]);

    let mut poses: Vec<Pose> = Vec::with_capacity(3 * MAX_FRAMES);
    let (mut s, mut v) = (0.0_f32, speed * rng.range(0.8, 1.0));
    let mut phase = rng.range(0.0, TAU);
    let mut facing = path.at(0.0).1;
    let mut reach_start: Option<usize> = None;
    let mut done_at: Option<usize> = None;
    for k in 0..3 * MAX_FRAMES {
        let remaining = length - s;
        let allowed =
            if deceleration.is_finite() { (2.0 * deceleration * remaining.max(0.0)).sqrt() } else { f32::INFINITY };
        v = speed.min(allowed).min(v + 1.5 * DT);
        s = (s + v * DT).min(length);
        let (position, tangent) = path.at(s);
        if v > 0.05 {
            facing = tangent;
        }
        phase += TAU * stride_hz * DT;
        if behaviour == Behaviour::Reach && reach_start.is_none() && length - s <= reach_onset {
            reach_start = Some(k);
        }
        let reach = reach_start.map_or(0.0, |k0| min_jerk((k - k0) as f32 / reach_frames));
        let done = match behaviour {
            Behaviour::Reach => reach >= 1.0 && s >= length,
            Behaviour::StopShort => s >= length,
            Behaviour::WalkPast => {
                let past = (position[0] - ee[0]) * u[0] + (position[1] - ee[1]) * u[1];
                past >= walk_past_end || s >= length
            }
        };
        if done && done_at.is_none() {
            done_at = Some(k);
        }
        let standing = (1.0 - v / 0.3).clamp(0.0, 1.0);
        poses.push(Pose {
            position,
            facing,
            gait: v,
            phase,
            lean: lean * reach,
            reach,
            reach_target: target,
            idle: standing * 0.008 * (TAU * 0.25 * k as f32 * DT + idle_phase).sin(),
        });
        if done_at.is_some_and(|d| k + 1 >= (d + tail_frames).max(MIN_FRAMES + drop_frames)) {
            break;
        }
    }
    // Keep 90..=200 frames: drop a few leading frames, more if the walk was long.
    let total = poses.len();
    let first = (total - MIN_FRAMES.min(total)).min(drop_frames).max(total.saturating_sub(MAX_FRAMES));
    let label = u8::from(!collaborative);
    let mut trial = Trial::default();
    for pose in &poses[first..] {
        let mut frame: Frame = [0.0; FEATURES];
        for (xyz, joint) in frame.chunks_exact_mut(3).zip(pose.joints(&body)) {
            for (v, j) in xyz.iter_mut().zip(joint) {
                *v = j + noise_std * rng.normal();
            }
        }
        trial.frames.push(frame);
        trial.end_effector.push(ee);
        trial.intention.push(label);
    }
    trial
}

/// Where to stand for a right-hand reach to `ee`: returns ((along, right) of the pelvis relative
/// to `ee` in the approach frame, forward lean). Prefers standing upright 0.3–0.5 m away and
/// leans up to 40° or steps closer until the shoulder is within 90 % of the arm's length.
fn reach_stance(rng: &mut Rng, body: &Body, ee: V3) -> ((f32, f32), f32) {
    let mut distance = rng.range(0.3, 0.5);
    let offset = rng.range(0.05, 0.15) * body.shoulder_half_width / 0.175;
    let torso = body.shoulder_height - body.hip_height;
    let reachable = |distance: f32, lean: f32| {
        let (s, c) = f32::sin_cos(lean);
        let shoulder = [torso * s, body.shoulder_half_width, body.hip_height + torso * c];
        let delta = [distance - shoulder[0], offset - shoulder[1], ee[2] - shoulder[2]];
        delta[0] > 0.05 && norm(delta) <= 0.9 * body.arm()
    };
    let max_lean = 40_f32.to_radians();
    let mut lean = 0.0;
    while !reachable(distance, lean) {
        lean += 2_f32.to_radians();
        if lean > max_lean {
            if distance <= 0.2 {
                break;
            }
            distance -= 0.05;
            lean = 0.0;
        }
    }
    ((-distance, -offset), lean.min(max_lean))
}

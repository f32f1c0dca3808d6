//! Floor-plane augmentation: each training window moved rigidly on the floor, as if the same motion
//! had been recorded at another place and heading.
//!
//! The model sees positions in the recording's world frame, so a person who approaches from
//! another direction or stands elsewhere is, to it, a motion it has never seen. A robot's frame is
//! its own: people will be elsewhere. [`Augment`] draws, per window and iteration, a rotation about
//! the vertical axis through the window's pelvis and a shift along the floor, and applies the same
//! move to every frame (input and target) and to the end effector, so every loss sees a motion that
//! is as physical as the recorded one. The vertical axis is `z` (the `dhd-handover` layout and the
//! synthetic trials'); heights are never changed.
//!
//! With [`Augment::OFF`] (the default) nothing is drawn, so the batch order, the reversals and every
//! weight of a run are those of a trainer without this module.

use intentmotion_core::dims::{FEATURES, FRAMES_IN, JOINTS};
use rand::Rng;

/// The left and right hip joints (9-joint order): their midpoint is the pelvis the rotation turns
/// about.
const HIPS: [usize; 2] = [7, 8];

/// How far windows are moved: uniform in `±yaw_deg` about the vertical axis and `±shift_m` along
/// each floor axis.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Augment {
    /// Largest rotation about the vertical axis, degrees.
    pub yaw_deg: f32,
    /// Largest shift along x and along y, metres.
    pub shift_m: f32,
}

impl Augment {
    /// No augmentation (the paper's).
    pub const OFF: Self = Self { yaw_deg: 0.0, shift_m: 0.0 };

    /// Whether windows are moved at all.
    pub fn is_on(&self) -> bool {
        self.yaw_deg > 0.0 || self.shift_m > 0.0
    }

    /// One window's move.
    pub fn draw(&self, rng: &mut impl Rng) -> FloorMove {
        let mut uniform = |half: f32| if half > 0.0 { rng.random_range(-half..=half) } else { 0.0 };
        let yaw = uniform(self.yaw_deg);
        FloorMove::new(yaw, [uniform(self.shift_m), uniform(self.shift_m)])
    }
}

/// A rotation about the vertical axis through a pivot, then a shift along the floor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloorMove {
    cos: f32,
    sin: f32,
    shift: [f32; 2],
}

impl FloorMove {
    /// The move that turns by `yaw_deg` about the vertical axis, then shifts by `shift` (x, y).
    pub fn new(yaw_deg: f32, shift: [f32; 2]) -> Self {
        let yaw = yaw_deg.to_radians();
        Self { cos: yaw.cos(), sin: yaw.sin(), shift }
    }

    /// Moves `frames` (a window, `[frame][27]`) and the points `others` (x, y, z each: the end
    /// effector) in place, turning about the pelvis of the window's last observed frame (frame 49).
    pub fn apply(&self, frames: &mut [[f32; FEATURES]], others: &mut [f32]) {
        let Some(last) = frames.get(FRAMES_IN - 1).or(frames.last()) else { return };
        let pivot = [0, 1].map(|axis| HIPS.iter().map(|&j| last[3 * j + axis]).sum::<f32>() / HIPS.len() as f32);
        self.apply_about(pivot, frames, others);
    }

    /// Moves `frames` and the points `others` (x, y, z each) in place, turning about `pivot` (x, y).
    pub fn apply_about(&self, pivot: [f32; 2], frames: &mut [[f32; FEATURES]], others: &mut [f32]) {
        let mut point = |p: &mut [f32]| {
            let (x, y) = (p[0] - pivot[0], p[1] - pivot[1]);
            p[0] = pivot[0] + self.cos * x - self.sin * y + self.shift[0];
            p[1] = pivot[1] + self.sin * x + self.cos * y + self.shift[1];
        };
        for frame in frames.iter_mut() {
            frame.chunks_exact_mut(3).take(JOINTS).for_each(&mut point);
        }
        others.chunks_exact_mut(3).for_each(point);
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn window() -> Vec<[f32; FEATURES]> {
        (0..60).map(|t| core::array::from_fn(|i| 0.01 * t as f32 + 0.1 * i as f32)).collect()
    }

    fn dist(a: &[f32], b: &[f32]) -> f32 {
        a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>().sqrt()
    }

    #[test]
    fn a_move_keeps_distances_heights_and_the_pivot_up_to_its_shift() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let aug = Augment { yaw_deg: 45.0, shift_m: 0.5 };
        for _ in 0..20 {
            let m = aug.draw(&mut rng);
            let (before, mut after) = (window(), window());
            let (ee0, mut ee) = ([1.0, -2.0, 1.2], [1.0, -2.0, 1.2]);
            m.apply(&mut after, &mut ee);
            assert!(m.shift.iter().all(|s| s.abs() <= 0.5) && m.sin.abs() <= 45f32.to_radians().sin() + 1e-6);
            let points = |w: &[[f32; FEATURES]], e: [f32; 3]| {
                let mut p: Vec<[f32; 3]> =
                    w.iter().flat_map(|f| f.chunks_exact(3).map(|c| [c[0], c[1], c[2]])).collect();
                p.push(e);
                p
            };
            let (p0, p1) = (points(&before, ee0), points(&after, ee));
            for (a, b) in p0.iter().zip(&p1) {
                assert_eq!(a[2], b[2], "heights stay");
            }
            for i in (0..p0.len()).step_by(37) {
                for j in (0..p0.len()).step_by(53) {
                    assert!((dist(&p0[i], &p0[j]) - dist(&p1[i], &p1[j])).abs() < 1e-4, "rigid");
                }
            }
            // the pivot (frame 49's mid-hip) moves by the shift alone
            let hip = |w: &[[f32; FEATURES]], axis: usize| (w[49][21 + axis] + w[49][24 + axis]) / 2.0;
            for axis in 0..2 {
                assert!((hip(&after, axis) - hip(&before, axis) - m.shift[axis]).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn a_scene_move_turns_about_its_pivot_then_shifts() {
        let mut frames = vec![[0.0; FEATURES]];
        frames[0][..3].copy_from_slice(&[1.0, 0.0, 1.5]);
        let mut ee = [2.0, 1.0, 0.9];
        FloorMove::new(90.0, [0.5, -1.0]).apply_about([1.0, 0.0], &mut frames, &mut ee);
        let near = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
        assert!(near(&frames[0][..3], &[1.5, -1.0, 1.5]), "{:?}", &frames[0][..3]);
        assert!(near(&ee, &[0.5, 0.0, 0.9]), "{ee:?}");
    }

    #[test]
    fn off_draws_no_move_and_no_move_changes_nothing() {
        assert!(!Augment::OFF.is_on() && Augment { yaw_deg: 0.0, shift_m: 0.1 }.is_on());
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let none = FloorMove::new(0.0, [0.0, 0.0]);
        assert_eq!(Augment::OFF.draw(&mut rng), none);
        let (mut w, mut ee) = (window(), [1.0, 2.0, 3.0]);
        none.apply(&mut w, &mut ee);
        // exact up to the rounding of `pivot + (x - pivot)`
        let near = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-6);
        assert!(w.iter().zip(window()).all(|(a, b)| near(a, &b)) && near(&ee, &[1.0, 2.0, 3.0]));
    }
}

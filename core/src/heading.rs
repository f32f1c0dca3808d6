//! The body's frame ([`InputFrame::Body`](crate::InputFrame::Body)): the window seen from the
//! person's pelvis at its last frame, turned about the vertical axis so that the person's right
//! is `+x` and their front `+y`.
//!
//! ```text
//! pelvis  o = (left_hip + right_hip) / 2                      at frame 49, [3]
//! right   d = (right_shoulder − left_shoulder) + (right_hip − left_hip), its floor part (x, y)
//!         summed over the window's frames (HEADING_FRAMES)
//! heading (cos, sin) = d / |d|                                (|d| < 1 cm: no turn, cos 1, sin 0)
//! to the body:  p' = R (p − o),  R = [[cos, sin, 0], [−sin, cos, 0], [0, 0, 1]]
//! to the world: p  = Rᵀ p' + o
//! ```
//!
//! The vertical axis is `z` (the layout of `dhd-handover` and of the synthetic trials: z-up,
//! right-handed, so the person's right is their front × up). A scene turned by any angle about `z`
//! and moved anywhere (joints and end effector together) gives the same body-frame window, up to
//! f32 rounding: a model of the body's frame predicts the same motion turned and moved with it.
//! Nine points per frame, 4 multiplies and 2 additions each; one square root and two divisions
//! per window.

use crate::dims::{FEATURES, Frame, JOINTS};
use crate::norm::sqrt;

/// The joints the heading is read from: (left, right) shoulders and (left, right) hips.
const ACROSS: [(usize, usize); 2] = [(1, 2), (7, 8)];
/// The hips, whose midpoint is the pelvis.
const HIPS: (usize, usize) = (7, 8);
/// Below this floor length (metres) of the across-the-body vector the heading is not read: no turn.
const MIN_ACROSS_M: f32 = 0.01;

/// A turn about the vertical axis: the unit floor vector of the person's right.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Heading {
    cos: f32,
    sin: f32,
}

impl Heading {
    /// No turn.
    pub const NONE: Self = Self { cos: 1.0, sin: 0.0 };

    /// The heading of the person over `frames`: the floor part of the shoulders' and the hips'
    /// left-to-right vectors, summed over the frames, as a unit vector ([`Heading::NONE`] if the
    /// sum is shorter than 1 cm).
    pub fn of(frames: &[Frame]) -> Self {
        let mut across = [0.0f32; 2];
        for frame in frames {
            for (left, right) in ACROSS {
                let (l, r) = (point(frame, left), point(frame, right));
                for ((a, l), r) in across.iter_mut().zip(l).zip(r) {
                    *a += r - l;
                }
            }
        }
        let [x, y] = across;
        let length = sqrt(x * x + y * y);
        if length.is_nan() || length < MIN_ACROSS_M {
            return Self::NONE;
        }
        Self { cos: x / length, sin: y / length }
    }

    /// `p` turned into the body's axes (a direction, or a point already taken from the origin).
    pub fn to_body(self, [x, y, z]: [f32; 3]) -> [f32; 3] {
        [self.cos * x + self.sin * y, self.cos * y - self.sin * x, z]
    }

    /// `p` turned back from the body's axes into the window's.
    pub fn to_world(self, [x, y, z]: [f32; 3]) -> [f32; 3] {
        [self.cos * x - self.sin * y, self.sin * x + self.cos * y, z]
    }

    /// Every joint of `row` (`[27]`, 9 points) turned into the body's axes, in place.
    pub fn turn_row_to_body(self, row: &mut [f32; FEATURES]) {
        turn_each_joint(row, |p| self.to_body(p));
    }

    /// Every joint of `row` turned back into the window's axes, in place.
    pub fn turn_row_to_world(self, row: &mut [f32; FEATURES]) {
        turn_each_joint(row, |p| self.to_world(p));
    }
}

/// `turn` applied to each of the 9 points of `row`, in place.
fn turn_each_joint(row: &mut [f32; FEATURES], turn: impl Fn([f32; 3]) -> [f32; 3]) {
    for joint in row.chunks_exact_mut(3) {
        if let [x, y, z] = joint {
            [*x, *y, *z] = turn([*x, *y, *z]);
        }
    }
}

/// The midpoint of the hips in `frame`: the body frame's origin.
pub fn pelvis(frame: &Frame) -> [f32; 3] {
    let (l, r) = (point(frame, HIPS.0), point(frame, HIPS.1));
    [0, 1, 2].map(|axis| 0.5 * (l.get(axis).copied().unwrap_or(0.0) + r.get(axis).copied().unwrap_or(0.0)))
}

/// Joint `joint` of `frame` (`[0; 3]` past the 9 joints).
fn point(frame: &Frame, joint: usize) -> [f32; 3] {
    match frame.chunks_exact(3).take(JOINTS).nth(joint) {
        Some(&[x, y, z]) => [x, y, z],
        _ => [0.0; 3],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A person at (2, 3) facing `facing` radians from `+y`, shoulders 0.36 m and hips 0.3 m apart.
    fn person(facing: f32) -> Frame {
        let (s, c) = facing.sin_cos();
        // the person's right: front (−sin, cos) × up = (cos, sin)
        let right = [c, s];
        let mut frame = [0.0; FEATURES];
        for (joint, half, height) in [(1, -0.18, 1.4), (2, 0.18, 1.4), (7, -0.15, 0.9), (8, 0.15, 0.9)] {
            frame[3 * joint] = 2.0 + half * right[0];
            frame[3 * joint + 1] = 3.0 + half * right[1];
            frame[3 * joint + 2] = height;
        }
        frame
    }

    #[test]
    fn the_heading_is_the_persons_right() {
        let h = Heading::of(&[person(0.0)]);
        assert!((h.cos - 1.0).abs() < 1e-6 && h.sin.abs() < 1e-6, "{h:?}");
        let h = Heading::of(&[person(core::f32::consts::FRAC_PI_2)]);
        assert!(h.cos.abs() < 1e-6 && (h.sin - 1.0).abs() < 1e-6, "{h:?}");
        // the right shoulder turned into the body's axes lies on +x
        let frame = person(1.0);
        let h = Heading::of(&[frame]);
        let o = pelvis(&frame);
        let p = h.to_body([frame[6] - o[0], frame[7] - o[1], frame[8] - o[2]]);
        assert!((p[0] - 0.18).abs() < 1e-5 && p[1].abs() < 1e-5 && (p[2] - 0.5).abs() < 1e-5, "{p:?}");
        assert_eq!(o, [2.0, 3.0, 0.9]);
    }

    #[test]
    fn a_windows_heading_sums_its_frames() {
        let h = Heading::of(&[person(0.0), person(core::f32::consts::FRAC_PI_2)]);
        let half = core::f32::consts::FRAC_1_SQRT_2;
        assert!((h.cos - half).abs() < 1e-6 && (h.sin - half).abs() < 1e-6, "{h:?}");
        let (many, one) = (Heading::of(&[person(0.4); 50]), Heading::of(&[person(0.4)]));
        assert!((many.cos - one.cos).abs() < 1e-6 && (many.sin - one.sin).abs() < 1e-6, "{many:?} {one:?}");
        assert_eq!(Heading::of(&[]), Heading::NONE);
    }

    #[test]
    fn to_world_undoes_to_body() {
        let h = Heading::of(&[person(2.5)]);
        let p = [0.3, -1.2, 0.7];
        let back = h.to_world(h.to_body(p));
        assert!(p.iter().zip(back).all(|(a, b)| (a - b).abs() < 1e-6), "{back:?}");
        let mut row = [0.0; FEATURES];
        row.iter_mut().enumerate().for_each(|(i, v)| *v = 0.1 * i as f32 - 1.0);
        let mut turned = row;
        h.turn_row_to_body(&mut turned);
        assert_eq!(turned[..3], h.to_body([row[0], row[1], row[2]]));
        assert_ne!(turned, row);
        h.turn_row_to_world(&mut turned);
        assert!(row.iter().zip(turned).all(|(a, b)| (a - b).abs() < 1e-6));
    }

    #[test]
    fn a_collapsed_body_is_not_turned() {
        assert_eq!(Heading::of(&[[0.0; FEATURES]]), Heading::NONE);
        let mut frame = person(0.3);
        frame[0] = f32::NAN; // the nose is not read
        assert_ne!(Heading::of(&[frame]), Heading::NONE);
        for joint in [1, 2, 7, 8] {
            frame[3 * joint] = 1.0;
            frame[3 * joint + 1] = 1.0;
        }
        assert_eq!(Heading::of(&[frame]), Heading::NONE);
    }
}

//! The siMLPe backbone's forward pass: DCT → fc_in → (+ offset) → `depth` blocks (48 in the
//! paper), then fc_out on just what the predictor or the classifier reads.
//!
//! ```text
//! window      [50 frames][27]        oldest first
//! fold window             [50][27]             spare           (x[n] ± x[49 − n]; InputFrame::GripperPath: the
//!                                                               left wrist's 3 columns fold the end effector's path)
//! DCT of the folded window [50 coeffs][27]     frame_major     (rows in the order of dct::coefficient_of_row;
//!                                                               a second model can run from it)
//! turned to the heading    [50][27]             frame_major     (in place; InputFrame::Body, EndEffectorBody)
//! fc_in (each row)        [50][27]             spare
//! fc_in of row 0 − origin · DC_ROW_SUM  [27]   spare row 0     (origin: the end effector, InputFrame::EndEffector;
//!                                                               the pelvis turned, InputFrame::Body;
//!                                                               else 0, and nothing is recomputed)
//! transpose + offset      [27][50]             feature_major   (columns back in the natural order 0..50;
//!                                                               offset: intention embedding or 0)
//! depth × z += LN(temporal z)  [27][50] → [27][50]  temporal holds temporal(z)
//! ```
//!
//! The model then applies fc_out (Linear 27 → 27, over features) to all 50 DCT rows and the
//! inverse DCT (over time) to the result. The two act on different axes, so they commute:
//!
//! ```text
//! motion:  z · IDCT_COLS        [27][H]   (IDCT rows 0..H of z; H = 10, or 25 one-shot)
//!          transpose            [H][27]
//!          fc_out W (each row)  [H][27]   + bias · IDCT_ROW_SUMS[t] (InputFrame::Body: turned back)
//!                                         + last observed frame
//! pooled:  mean of z[.][0..10]  [27]      (DCT rows 0..10, as the classifier reads them)
//!          fc_out (W, bias)     [27]
//! ```
//!
//! fc_out runs on 10 rows (predictor) or 1 row (classifier) instead of 50: 29 k and 36 k fewer
//! multiply-adds per forward. Only the rounding differs from the reference order (the parity
//! tests bound it against the float64 reference).

use crate::dct::{DC_ROW_SUM, coefficient_of_row, dct_of_folded, fold_into};
use crate::dims::{FEATURES, FRAMES_IN, FRAMES_OUT, Frame};
use crate::element::Element;
use crate::error::EndEffectorError;
use crate::heading::{Heading, pelvis};
use crate::linear::matmul;
use crate::norm::add_layer_norm;
use crate::qmatmul::TemporalScratch;
use crate::weights::{Backbone, GRIPPER_PATH_COLUMNS, InputFrame};
use crate::window::{EndEffector, check_values};

/// The frames of a window the person's heading is read from ([`Heading::of`]).
pub const HEADING_FRAMES: core::ops::Range<usize> = FRAMES_IN - 1..FRAMES_IN;

/// Caller-owned working memory of one forward pass (29.3 KB; reused, never initialised per call).
#[derive(Clone, Debug)]
pub struct Scratch {
    /// `[50][27]`: DCT of the window, rows in the order of [`coefficient_of_row`].
    frame_major: [[f32; FEATURES]; FRAMES_IN],
    /// `[50][27]`: the folded window, then fc_in's output.
    spare: [[f32; FEATURES]; FRAMES_IN],
    /// `[27][50]`: the residual stream `z` of the blocks.
    feature_major: [[f32; FRAMES_IN]; FEATURES],
    /// `[27][50]`: one temporal layer's output.
    temporal: [[f32; FRAMES_IN]; FEATURES],
    /// The int8 temporal kernel's packed operands (7.7 KB).
    packed: TemporalScratch,
    /// The heading `frame_major` is turned to (`None`: the window's axes, as [`transform`] leaves it).
    turned: Option<Heading>,
}

impl Scratch {
    /// Zeroed scratch; any contents are fine, every forward overwrites what it reads.
    pub const fn new() -> Self {
        Self {
            frame_major: [[0.0; FEATURES]; FRAMES_IN],
            spare: [[0.0; FEATURES]; FRAMES_IN],
            feature_major: [[0.0; FRAMES_IN]; FEATURES],
            temporal: [[0.0; FRAMES_IN]; FEATURES],
            packed: TemporalScratch::new(),
            turned: None,
        }
    }
}

impl Default for Scratch {
    fn default() -> Self {
        Self::new()
    }
}

/// Where a model sees a window from ([`Backbone::view`]): every joint of every frame minus
/// `origin`, then turned to `heading`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct View {
    /// The point taken off every joint of every frame, in the window's frame (`[0; 3]`: none).
    pub origin: [f32; 3],
    /// The turn about the vertical axis after that ([`InputFrame::Body`]; `None`: none).
    pub heading: Option<Heading>,
}

impl View {
    /// The window as it is (the world frame).
    pub const WORLD: Self = Self { origin: [0.0; 3], heading: None };

    /// The origin in the model's axes: `origin`, turned to `heading`.
    fn turned_origin(self) -> [f32; 3] {
        self.heading.map_or(self.origin, |h| h.to_body(self.origin))
    }
}

/// How a backbone sees its window, checked ([`Backbone::seen`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Seen<'a> {
    /// The origin and the turn.
    pub view: View,
    /// `[50][3]`: the end effector's path, read in the slot of [`GRIPPER_PATH_JOINT`](crate::GRIPPER_PATH_JOINT) instead of
    /// the window's own joint ([`InputFrame::GripperPath`]; `None`: the window's joint).
    pub path: Option<&'a [[f32; 3]; FRAMES_IN]>,
}

impl Seen<'_> {
    /// The window as it is, seen as `view` says.
    pub(crate) const fn at(view: View) -> Self {
        Self { view, path: None }
    }
}

impl<E: Element> Backbone<E> {
    /// Where this backbone sees the window `frames` from: as it is in the world frame; from the
    /// robot's end effector at the window's last frame in [`InputFrame::EndEffector`] (and in
    /// [`InputFrame::GripperPath`], whose path only a classifier reads: see
    /// [`ClassifierWeights::classify`](crate::ClassifierWeights::classify)); from the pelvis of the
    /// last frame, turned to the person's heading (read from the frames of [`HEADING_FRAMES`]), in
    /// [`InputFrame::Body`]; from the end effector, turned so, in [`InputFrame::EndEffectorBody`].
    ///
    /// # Errors
    /// [`EndEffectorError::NoEndEffector`] if the model needs the end effector and
    /// `end_effector.last` is `None`; [`EndEffectorError::BadEndEffector`] if a needed one is not
    /// finite or beyond ±[`PLAUSIBLE_LIMIT_M`](crate::PLAUSIBLE_LIMIT_M).
    pub fn view(&self, frames: &[Frame; FRAMES_IN], end_effector: EndEffector<'_>) -> Result<View, EndEffectorError> {
        let origin = match self.end_effector(end_effector)? {
            Some(point) => point,
            None if self.input == InputFrame::Body => frames.last().map_or([0.0; 3], pelvis),
            None => [0.0; 3],
        };
        let heading = self.input.turns().then(|| Heading::of(frames.get(HEADING_FRAMES).unwrap_or_default()));
        Ok(View { origin, heading })
    }

    /// The end effector this backbone sees its windows from, checked (`None`: it needs none).
    fn end_effector(&self, end_effector: EndEffector<'_>) -> Result<Option<[f32; 3]>, EndEffectorError> {
        if !self.input.needs_end_effector() {
            return Ok(None);
        }
        let point = end_effector.last.ok_or(EndEffectorError::NoEndEffector)?;
        check_values(&point).map_err(|(axis, value)| EndEffectorError::BadEndEffector { axis, value })?;
        Ok(Some(point))
    }

    /// Whether this backbone can run with `end_effector` (what [`Backbone::view`] checks), for
    /// any window.
    ///
    /// # Errors
    /// As [`Backbone::view`].
    pub fn check_end_effector(&self, end_effector: EndEffector<'_>) -> Result<(), EndEffectorError> {
        self.end_effector(end_effector).map(|_| ())
    }

    /// How a classifier's backbone sees a window whose last frame is `last`: [`Backbone::view`],
    /// and in [`InputFrame::GripperPath`] the end effector's path, whose last point is the origin.
    ///
    /// # Errors
    /// As [`Backbone::view`]; [`EndEffectorError::NoEndEffectorPath`] if the model reads the
    /// path and `end_effector` has none, [`EndEffectorError::BadEndEffector`] for a bad point of it.
    pub(crate) fn seen<'a>(
        &self,
        frames: &[Frame; FRAMES_IN],
        end_effector: EndEffector<'a>,
    ) -> Result<Seen<'a>, EndEffectorError> {
        if self.input != InputFrame::GripperPath {
            return Ok(Seen::at(self.view(frames, end_effector)?));
        }
        let path = checked_path(end_effector)?;
        let origin = path.last().copied().unwrap_or([0.0; 3]);
        Ok(Seen { view: View { origin, heading: None }, path: Some(path) })
    }

    /// Whether a classifier's backbone can see a window with `end_effector` (what
    /// [`Backbone::seen`] checks), for any window.
    ///
    /// # Errors
    /// As [`Backbone::seen`].
    pub(crate) fn check_seen(&self, end_effector: EndEffector<'_>) -> Result<(), EndEffectorError> {
        match self.input {
            InputFrame::GripperPath => checked_path(end_effector).map(|_| ()),
            _ => self.check_end_effector(end_effector),
        }
    }

    /// Runs the backbone up to the blocks' output on `window` as `seen` says (every joint of
    /// every frame minus `seen.origin`, a point in metres; the end effector's path in the slot of
    /// [`GRIPPER_PATH_JOINT`](crate::GRIPPER_PATH_JOINT) if `seen.path` holds one), adding `offset` to every DCT row after
    /// fc_in; leaves `z` (`[27][50]`) in `scratch` for [`Backbone::motion`] and
    /// [`Backbone::pooled`]: [`transform`] then [`Backbone::run_on_transform`].
    pub(crate) fn forward(
        &self,
        window: &[Frame; FRAMES_IN],
        seen: Seen<'_>,
        offset: &[f32; FEATURES],
        scratch: &mut Scratch,
    ) {
        transform(window, seen.path, scratch);
        self.run_on_transform(seen.view, offset, scratch);
    }

    /// The backbone from the DCT that [`transform`] left in `scratch`: the DCT turned to
    /// `view.heading` (in place, once: every joint of every DCT row, the turn being linear and the
    /// same for every frame, it commutes with the DCT over time), fc_in, the window seen from
    /// `view.origin`, `offset`, the blocks. A second model of the window's axes, or of the same
    /// heading, can run from the same DCT after it.
    ///
    /// A constant shift of the frames moves only the DC coefficient: `DCT · (window − origin)` is
    /// `DCT · window` with `origin · DC_ROW_SUM` taken off row 0 (every other DCT row sums to 0;
    /// turned, `R (window − origin)` is `R window − R origin`). So fc_in runs on the DCT as it is,
    /// and its row 0 again on the shifted DC row (fc_in's rows are independent, so that row's bits
    /// are those of fc_in on the shifted DCT). A zero origin (all bits zero) takes nothing off.
    pub(crate) fn run_on_transform(&self, view: View, offset: &[f32; FEATURES], scratch: &mut Scratch) {
        let origin = view.turned_origin();
        let Scratch { frame_major, spare, feature_major, temporal, packed, turned } = scratch;
        if *turned != view.heading {
            // From the window's axes (a heading other than the one it holds comes back to them first).
            if let Some(held) = turned.take() {
                frame_major.iter_mut().for_each(|row| held.turn_row_to_world(row));
            }
            if let Some(heading) = view.heading {
                frame_major.iter_mut().for_each(|row| heading.turn_row_to_body(row));
            }
            *turned = view.heading;
        }
        self.fc_in.apply(frame_major, spare);
        if origin.map(f32::to_bits) != [0; 3]
            && let (Some(&dc), Some(row0)) = (frame_major.first(), spare.first_mut())
        {
            let shift = origin.map(|o| o * DC_ROW_SUM);
            let mut dc = dc;
            for joint in dc.chunks_exact_mut(3) {
                for (value, s) in joint.iter_mut().zip(shift) {
                    *value -= s;
                }
            }
            let mut out = [[0.0; FEATURES]; 1];
            self.fc_in.apply(&[dc], &mut out);
            let [out] = out;
            *row0 = out;
        }
        transpose(spare, feature_major, coefficient_of_row);
        for (row, &o) in feature_major.iter_mut().zip(offset) {
            for z in row.iter_mut() {
                *z += o;
            }
        }
        for block in self.used_blocks() {
            block.apply_temporal(feature_major, temporal, packed);
            add_layer_norm(feature_major, temporal, &block.alpha, &block.beta);
        }
    }

    /// The `H` predicted frames from the `z` left in `scratch` by [`Backbone::forward`]: rows
    /// 0..H of IDCT(fc_out(z)) (turned back from `heading`, if any), plus the last frame of
    /// `frames`. `idct_cols` and `row_sums` are `dct::IDCT_COLS` and
    /// `dct::IDCT_ROW_SUMS` (H = 10) or their one-shot twins (H = 25). Its buffers
    /// (2 × H × 108 bytes) live on the stack.
    pub(crate) fn motion<const H: usize>(
        &self,
        frames: &[Frame; FRAMES_IN],
        heading: Option<Heading>,
        scratch: &Scratch,
        idct_cols: &[[f32; H]; FRAMES_IN],
        row_sums: &[f32; H],
    ) -> [Frame; H] {
        let mut idct_features = [[0.0f32; H]; FEATURES];
        matmul(&scratch.feature_major, idct_cols, &mut idct_features);
        let mut idct_frames = [[0.0f32; FEATURES]; H];
        transpose(&idct_features, &mut idct_frames, |row| row);
        let mut out = [[0.0; FEATURES]; H];
        self.fc_out.matrix.apply(&idct_frames, &mut out);
        let last = frames.last().unwrap_or(&[0.0; FEATURES]);
        for (row, &bias_weight) in out.iter_mut().zip(row_sums) {
            // The unturned rows stay one fused loop: the turned branch's three loops on every row
            // cost a predictor forward 5.7 k estimated cycles (the same bits).
            match heading {
                None => {
                    for ((value, &bias), &offset) in row.iter_mut().zip(&self.fc_out.bias).zip(last) {
                        *value = (*value + bias_weight * bias) + offset;
                    }
                }
                Some(heading) => {
                    for (value, &bias) in row.iter_mut().zip(&self.fc_out.bias) {
                        *value += bias_weight * bias;
                    }
                    heading.turn_row_to_world(row);
                    for (value, &offset) in row.iter_mut().zip(last) {
                        *value += offset;
                    }
                }
            }
        }
        out
    }

    /// The mean of DCT rows 0..10 of fc_out(z), from the `z` left in `scratch` by
    /// [`Backbone::forward`]: fc_out applied to the mean of `z`'s rows 0..10.
    pub(crate) fn pooled(&self, scratch: &Scratch) -> [f32; FEATURES] {
        let mut mean = [0.0f32; FEATURES];
        for (m, row) in mean.iter_mut().zip(&scratch.feature_major) {
            *m = row.iter().take(FRAMES_OUT).fold(0.0, |sum, &x| sum + x) / FRAMES_OUT as f32;
        }
        let mut pooled = [[0.0; FEATURES]; 1];
        self.fc_out.apply(&[mean], &mut pooled);
        let [pooled] = pooled;
        pooled
    }
}

/// The first step of every forward pass: folds `window` (`path`, if any, in the 3 columns of
/// [`GRIPPER_PATH_COLUMNS`]: the same additions that folding a window holding the path in that slot
/// makes, so both give the same bits) and writes its DCT into `scratch` (`[50][27]`, rows in the
/// order of [`coefficient_of_row`], in the window's axes) for [`Backbone::run_on_transform`].
pub(crate) fn transform(window: &[Frame; FRAMES_IN], path: Option<&[[f32; 3]; FRAMES_IN]>, scratch: &mut Scratch) {
    let Scratch { frame_major, spare, turned, .. } = scratch;
    fold_into(window, spare, 0);
    if let Some(path) = path {
        fold_into(path, spare, GRIPPER_PATH_COLUMNS.start);
    }
    dct_of_folded(spare, frame_major);
    *turned = None;
}

/// The end effector's path in `end_effector`, checked.
fn checked_path<'a>(end_effector: EndEffector<'a>) -> Result<&'a [[f32; 3]; FRAMES_IN], EndEffectorError> {
    let path = end_effector.path.ok_or(EndEffectorError::NoEndEffectorPath)?;
    check_values(path.as_flattened())
        .map_err(|(index, value)| EndEffectorError::BadEndEffector { axis: index % 3, value })?;
    Ok(path)
}

/// `dst[c][column_of(r)] = src[r][c]`.
fn transpose<const R: usize, const C: usize>(
    src: &[[f32; C]; R],
    dst: &mut [[f32; R]; C],
    column_of: impl Fn(usize) -> usize,
) {
    for (r, src_row) in src.iter().enumerate() {
        let column = column_of(r);
        for (dst_row, &x) in dst.iter_mut().zip(src_row) {
            if let Some(d) = dst_row.get_mut(column) {
                *d = x;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dct::{IDCT_COLS, IDCT_ROW_SUMS};
    use core::array::from_fn;

    /// A backbone whose fc_out (weights and bias) is non-zero, and scratch holding a residual
    /// stream `z` (`[27][50]`) of known values.
    fn with_z() -> (Box<Backbone<f32>>, Box<Scratch>) {
        let mut b = Box::new(Backbone::<f32>::zeroed());
        b.fc_out.matrix.weight = from_fn(|i| from_fn(|o| ((i * 7 + o * 3) % 11) as f32 * 0.02 - 0.1));
        b.fc_out.bias = from_fn(|o| (o % 5) as f32 * 0.03 - 0.06);
        let mut s = Box::new(Scratch::new());
        s.feature_major = from_fn(|f| from_fn(|k| ((f * 13 + k * 5) % 17) as f32 * 0.05 - 0.4));
        (b, s)
    }

    /// `pooled` is fc_out of the mean of `z`'s DCT rows 0..10: checked against f64 to 1e-5.
    #[test]
    fn pooled_is_fc_out_of_the_mean_of_the_first_ten_rows() {
        let (b, s) = with_z();
        let mean: [f64; FEATURES] = from_fn(|f| {
            s.feature_major[f].iter().take(FRAMES_OUT).map(|&x| f64::from(x)).sum::<f64>() / FRAMES_OUT as f64
        });
        let want: [f64; FEATURES] = from_fn(|o| {
            f64::from(b.fc_out.bias[o])
                + mean.iter().zip(&b.fc_out.matrix.weight).map(|(m, w)| m * f64::from(w[o])).sum::<f64>()
        });
        let got = b.pooled(&s);
        for (g, w) in got.iter().zip(&want) {
            assert!((f64::from(*g) - w).abs() < 1e-5, "{got:?} vs {want:?}");
        }
    }

    /// Turned to a heading, `motion` is fc_out's output with its bias, turned back to the
    /// window's axes, plus the last frame: the unturned motion less the last frame, turned, plus
    /// the last frame (to 1e-5).
    #[test]
    fn a_turned_motion_turns_fc_outs_output_and_its_bias() {
        let (b, s) = with_z();
        let frames: [Frame; FRAMES_IN] = from_fn(|t| from_fn(|k| 0.01 * t as f32 + 0.1 * k as f32));
        let mut facing = [0.0f32; FEATURES];
        facing[6..9].copy_from_slice(&[0.6, 0.8, 0.0]); // right shoulder; the left one at 0
        let heading = Heading::of(&[facing]);
        assert_ne!(heading, Heading::NONE);
        let last = frames[FRAMES_IN - 1];
        let plain = b.motion(&frames, None, &s, &IDCT_COLS, &IDCT_ROW_SUMS);
        let turned = b.motion(&frames, Some(heading), &s, &IDCT_COLS, &IDCT_ROW_SUMS);
        for (p, t) in plain.iter().zip(&turned) {
            let mut want: Frame = from_fn(|k| p[k] - last[k]);
            heading.turn_row_to_world(&mut want);
            for k in 0..FEATURES {
                assert!((want[k] + last[k] - t[k]).abs() < 1e-5, "feature {k}: {} vs {}", want[k] + last[k], t[k]);
            }
        }
        assert_ne!(plain, turned, "the turn counts");
    }
}

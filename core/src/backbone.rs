//! The siMLPe backbone's forward pass: DCT → fc_in → (+ offset) → 48 blocks → fc_out.
//!
//! ```text
//! window      [50 frames][27]        oldest first
//! DCT · window            [50 coeffs][27]      frame_major
//! fc_in (each row)        [50][27]             spare
//! transpose + offset      [27][50]             feature_major   (offset: intention embedding or 0)
//! 48 × z += LN(temporal z)  [27][50] → [27][50]  temporal holds temporal(z)
//! transpose               [50][27]             frame_major
//! fc_out (each row)       [50][27]             coefficients    (DCT domain)
//! ```

use crate::dct::DCT;
use crate::dims::{FEATURES, FRAMES_IN, Frame};
use crate::element::Element;
use crate::linear::matmul;
use crate::norm::add_layer_norm;
use crate::weights::Backbone;

/// Caller-owned working memory of one forward pass (21.6 KB; reused, never initialised per call).
#[derive(Clone, Debug)]
pub struct Scratch {
    /// `[50][27]`: DCT of the window, later the blocks' output transposed back.
    frame_major: [[f32; FEATURES]; FRAMES_IN],
    /// `[50][27]`: fc_in's output.
    spare: [[f32; FEATURES]; FRAMES_IN],
    /// `[27][50]`: the residual stream `z` of the blocks.
    feature_major: [[f32; FRAMES_IN]; FEATURES],
    /// `[27][50]`: one temporal layer's output.
    temporal: [[f32; FRAMES_IN]; FEATURES],
    /// `[50][27]`: fc_out's output, in the DCT domain.
    pub(crate) coefficients: [[f32; FEATURES]; FRAMES_IN],
}

impl Scratch {
    /// Zeroed scratch; any contents are fine, every forward overwrites what it reads.
    pub const fn new() -> Self {
        Self {
            frame_major: [[0.0; FEATURES]; FRAMES_IN],
            spare: [[0.0; FEATURES]; FRAMES_IN],
            feature_major: [[0.0; FRAMES_IN]; FEATURES],
            temporal: [[0.0; FRAMES_IN]; FEATURES],
            coefficients: [[0.0; FEATURES]; FRAMES_IN],
        }
    }
}

impl Default for Scratch {
    fn default() -> Self {
        Self::new()
    }
}

impl<E: Element> Backbone<E> {
    /// Runs the backbone on `window`, adding `offset` to every DCT row after fc_in; leaves
    /// fc_out's output (`[50][27]`, DCT domain) in `scratch.coefficients`.
    pub(crate) fn forward(&self, window: &[Frame; FRAMES_IN], offset: &[f32; FEATURES], scratch: &mut Scratch) {
        let Scratch { frame_major, spare, feature_major, temporal, coefficients } = scratch;
        matmul(&DCT, window, frame_major);
        self.fc_in.apply(frame_major, spare);
        transpose(spare, feature_major);
        for (row, &o) in feature_major.iter_mut().zip(offset) {
            for z in row.iter_mut() {
                *z += o;
            }
        }
        for block in &self.blocks {
            block.temporal.apply(feature_major, temporal);
            add_layer_norm(feature_major, temporal, &block.alpha, &block.beta);
        }
        transpose(feature_major, frame_major);
        self.fc_out.apply(frame_major, coefficients);
    }
}

/// `dst[c][r] = src[r][c]`.
fn transpose<const R: usize, const C: usize>(src: &[[f32; C]; R], dst: &mut [[f32; R]; C]) {
    for (r, src_row) in src.iter().enumerate() {
        for (dst_row, &x) in dst.iter_mut().zip(src_row) {
            if let Some(d) = dst_row.get_mut(r) {
                *d = x;
            }
        }
    }
}

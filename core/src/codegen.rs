//! Weight structs as Rust source, for the root crate's `build.rs` (feature `codegen`).
//!
//! The struct shells are written field by field here, next to nothing else, so a field added to
//! [`crate::weights`] without being added here fails to compile the generated tables. Leaf arrays
//! use `Debug`, whose f32 output is the shortest string that parses back to the same bits.

use core::fmt::{self, Write};

use crate::element::Element;
use crate::linear::{Linear, Matrix};
use crate::weights::{Backbone, Block, ClassifierWeights, Head, PredictorWeights};

/// Writes `weights` as a Rust expression; `krate` is the path of this crate in the generated code.
///
/// # Errors
/// The writer's.
pub fn write_predictor<E: Element>(out: &mut impl Write, krate: &str, weights: &PredictorWeights<E>) -> fmt::Result {
    let PredictorWeights { backbone, embedding, conditioned, horizon } = weights;
    write!(out, "{krate}::PredictorWeights {{ backbone: ")?;
    write_backbone(out, krate, backbone)?;
    write!(out, ", embedding: {embedding:?}, conditioned: {conditioned}, horizon: {krate}::Horizon::{horizon:?} }}")
}

/// Writes `weights` as a Rust expression; `krate` is the path of this crate in the generated code.
///
/// # Errors
/// The writer's.
pub fn write_classifier<E: Element>(out: &mut impl Write, krate: &str, weights: &ClassifierWeights<E>) -> fmt::Result {
    let ClassifierWeights { backbone, head: Head { hidden1, hidden2, logits } } = weights;
    write!(out, "{krate}::ClassifierWeights {{ backbone: ")?;
    write_backbone(out, krate, backbone)?;
    write!(out, ", head: {krate}::Head {{ hidden1: ")?;
    write_linear(out, krate, hidden1)?;
    out.write_str(", hidden2: ")?;
    write_linear(out, krate, hidden2)?;
    out.write_str(", logits: ")?;
    write_linear(out, krate, logits)?;
    out.write_str(" } }")
}

fn write_backbone<E: Element>(out: &mut impl Write, krate: &str, backbone: &Backbone<E>) -> fmt::Result {
    let Backbone { fc_in, blocks, depth, fc_out, input } = backbone;
    write!(out, "{krate}::Backbone {{ fc_in: ")?;
    write_linear(out, krate, fc_in)?;
    out.write_str(", blocks: [")?;
    for Block { temporal, dc_fine, row_shift, alpha, beta } in blocks {
        write!(out, "{krate}::Block {{ temporal: ")?;
        write_matrix(out, krate, temporal)?;
        writeln!(out, ", dc_fine: {dc_fine:?}, row_shift: {row_shift:?}, alpha: {alpha:?}, beta: {beta:?} }},")?;
    }
    write!(out, "], depth: {depth}, fc_out: ")?;
    write_linear(out, krate, fc_out)?;
    write!(out, ", input: {krate}::InputFrame::{input:?} }}")
}

fn write_linear<E: Element, const IN: usize, const OUT: usize>(
    out: &mut impl Write,
    krate: &str,
    linear: &Linear<E, IN, OUT>,
) -> fmt::Result {
    let Linear { matrix, bias } = linear;
    write!(out, "{krate}::Linear {{ matrix: ")?;
    write_matrix(out, krate, matrix)?;
    write!(out, ", bias: {bias:?} }}")
}

fn write_matrix<E: Element, const IN: usize, const OUT: usize>(
    out: &mut impl Write,
    krate: &str,
    matrix: &Matrix<E, IN, OUT>,
) -> fmt::Result {
    let Matrix { weight, scales } = matrix;
    write!(out, "{krate}::Matrix {{ weight: {weight:?}, scales: {scales:?} }}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_are_written_in_round_trip_form() {
        let m = Matrix::<f32, 1, 3> { weight: [[1e-8, -0.1, 3.0]], scales: () };
        let mut s = String::new();
        write_matrix(&mut s, "k", &m).unwrap();
        assert_eq!(s, "k::Matrix { weight: [[1e-8, -0.1, 3.0]], scales: () }");
    }
}

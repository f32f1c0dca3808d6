//! PyTorch state dict → `core` weight structs (the authors' checkpoints and siMLPe's).
//!
//! PyTorch stores a Linear's weight as `[out][in]`; `core` stores it input-major `[in][out]`, so
//! every matrix is transposed here. The 48 temporal biases are checked for shape and dropped:
//! LayerNorm over the features cancels them (see `intentmotion_core::weights`).

use intentmotion_core::{
    BLOCKS, Backbone, ClassifierWeights, FEATURES, FRAMES_IN, INTENTIONS, Linear, Matrix, PredictorWeights,
};

use crate::pth::{CheckpointKind, PthError, StateDict, detect_kind};

/// A model read from a checkpoint.
pub enum ImportedModel {
    /// A predictor (IntentMotion with embedding, or siMLPe without).
    Predictor(Box<PredictorWeights<f32>>),
    /// An intention classifier.
    Classifier(Box<ClassifierWeights<f32>>),
}

/// Converts a state dict, checking every name and shape and that nothing is left over.
///
/// # Errors
/// The kind cannot be detected, a tensor is missing or misshapen, or an unexpected one remains.
pub fn import(mut sd: StateDict) -> Result<ImportedModel, PthError> {
    let kind = detect_kind(&sd)?;
    let model = match kind {
        CheckpointKind::Predictor | CheckpointKind::PredictorNoIntention => {
            let conditioned = matches!(kind, CheckpointKind::Predictor);
            let mut w = Box::new(PredictorWeights::zeroed(conditioned));
            take_backbone(&mut sd, &mut w.backbone)?;
            if conditioned {
                let values = sd.take("motion_int.weight", &[INTENTIONS, FEATURES])?;
                w.embedding.as_flattened_mut().copy_from_slice(&values);
            }
            ImportedModel::Predictor(w)
        }
        CheckpointKind::Classifier => {
            let mut w = Box::new(ClassifierWeights::zeroed());
            take_backbone(&mut sd, &mut w.backbone)?;
            take_linear(&mut sd, "int_classifier.0", &mut w.head.hidden1)?;
            take_linear(&mut sd, "int_classifier.2", &mut w.head.hidden2)?;
            take_linear(&mut sd, "int_classifier.4", &mut w.head.logits)?;
            ImportedModel::Classifier(w)
        }
    };
    if let Some(name) = sd.remaining().next() {
        return Err(PthError::UnexpectedParameter(name.to_string()));
    }
    Ok(model)
}

fn take_backbone(sd: &mut StateDict, backbone: &mut Backbone<f32>) -> Result<(), PthError> {
    take_linear(sd, "motion_fc_in", &mut backbone.fc_in)?;
    take_linear(sd, "motion_fc_out", &mut backbone.fc_out)?;
    for (i, block) in backbone.blocks.iter_mut().enumerate().take(BLOCKS) {
        let prefix = format!("motion_mlp.mlps.{i}");
        take_matrix(sd, &format!("{prefix}.fc0.fc.weight"), &mut block.temporal)?;
        sd.take(&format!("{prefix}.fc0.fc.bias"), &[FRAMES_IN])?;
        let alpha = sd.take(&format!("{prefix}.norm0.alpha"), &[1, FEATURES, 1])?;
        block.alpha.copy_from_slice(&alpha);
        let beta = sd.take(&format!("{prefix}.norm0.beta"), &[1, FEATURES, 1])?;
        block.beta.copy_from_slice(&beta);
    }
    Ok(())
}

fn take_linear<const IN: usize, const OUT: usize>(
    sd: &mut StateDict,
    prefix: &str,
    linear: &mut Linear<f32, IN, OUT>,
) -> Result<(), PthError> {
    take_matrix(sd, &format!("{prefix}.weight"), &mut linear.matrix)?;
    linear.bias.copy_from_slice(&sd.take(&format!("{prefix}.bias"), &[OUT])?);
    Ok(())
}

/// Reads a PyTorch `[OUT][IN]` weight into the input-major matrix.
fn take_matrix<const IN: usize, const OUT: usize>(
    sd: &mut StateDict,
    name: &str,
    matrix: &mut Matrix<f32, IN, OUT>,
) -> Result<(), PthError> {
    let values = sd.take(name, &[OUT, IN])?;
    for (o, row) in values.chunks_exact(IN).enumerate() {
        for (i, &v) in row.iter().enumerate() {
            matrix.weight[i][o] = v;
        }
    }
    Ok(())
}

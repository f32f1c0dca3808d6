//! The paper's ablation: each row adds one ingredient to the previous one, is trained on the
//! training folds and evaluated (25-frame rollout, true intention) on the test fold.
//!
//! | row | embedding | losses | start |
//! |---|---|---|---|
//! | siMLPe | no | L_re + L_v | the pretrained model as it is (with `pretrained`), else trained from scratch |
//! | + fine-tune | no | L_re + L_v | fine-tuned from `pretrained` (row skipped without one) |
//! | + intention | yes | L_re + L_v | `pretrained` if given, else scratch |
//! | + L_c | yes | + L_c | 〃 |
//! | + L_vr | yes | + L_vr | 〃 |
//! | + L_rer | yes | + L_rer (= IntentMotion's full recipe) | 〃 |
//!
//! Every trained row predicts `cfg.horizon` frames per forward pass (10, the paper's, or 25,
//! one-shot); a `pretrained` model it starts from must have that horizon.
//!
//! In the paper, "siMLPe" is the model pretrained on Human3.6M and "+ fine-tune" the same model
//! trained further on the handover data; without such a checkpoint the first row is siMLPe's
//! recipe trained on the handover data alone.

use intentmotion_core::PredictorWeights;

use crate::data::Trial;
use crate::eval::{EvalConfig, EvalError, FoldReport, Models, evaluate};
use crate::loss::LossConfig;
use crate::train::{BatchOrder, History, TrainConfig, TrainError, train_predictor};

/// One row's recipe.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    /// The row's name in the table.
    pub name: &'static str,
    /// With the intention embedding.
    pub conditioned: bool,
    /// The loss terms.
    pub losses: LossConfig,
    /// Whether the row is trained at all (the "siMLPe" row with a pretrained model is not).
    pub train: bool,
}

/// The rows, given whether a pretrained siMLPe model is available.
pub fn rows(pretrained: bool, hand: usize) -> Vec<Row> {
    let base = LossConfig { hand, ..LossConfig::SIMLPE };
    let with_c = LossConfig { c: true, ..base };
    let with_vr = LossConfig { vr: true, ..with_c };
    let full = LossConfig { rer: true, ..with_vr };
    let mut rows = vec![Row { name: "siMLPe", conditioned: false, losses: base, train: !pretrained }];
    if pretrained {
        rows.push(Row { name: "+ fine-tune", conditioned: false, losses: base, train: true });
    }
    rows.extend([
        Row { name: "+ intention", conditioned: true, losses: base, train: true },
        Row { name: "+ L_c", conditioned: true, losses: with_c, train: true },
        Row { name: "+ L_vr", conditioned: true, losses: with_vr, train: true },
        Row { name: "+ L_rer", conditioned: true, losses: full, train: true },
    ]);
    rows
}

/// A row's outcome.
#[derive(Clone, Debug)]
pub struct RowResult {
    /// The recipe.
    pub row: Row,
    /// The weights evaluated.
    pub weights: Box<PredictorWeights<f32>>,
    /// The training history (empty for an untrained row).
    pub history: History,
    /// The evaluation of the test trials.
    pub folds: Vec<FoldReport>,
}

/// Why the ablation stopped.
#[derive(Debug)]
pub enum AblationError {
    /// Training a row failed.
    Train(&'static str, TrainError),
    /// Evaluating a row failed.
    Eval(&'static str, EvalError),
}

impl std::fmt::Display for AblationError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Train(row, e) => write!(f, "ablation row {row:?}: {e}"),
            Self::Eval(row, e) => write!(f, "ablation row {row:?}: {e}"),
        }
    }
}

impl std::error::Error for AblationError {}

/// What the ablation runs on.
#[derive(Clone, Copy)]
pub struct Setup<'a> {
    /// Training trials.
    pub train: &'a [Trial],
    /// Test trials.
    pub test: &'a [Trial],
    /// A pretrained siMLPe model, if any.
    pub pretrained: Option<&'a PredictorWeights<f32>>,
    /// The training settings shared by every row (the rows set the losses).
    pub cfg: &'a TrainConfig,
    /// Frames between training windows.
    pub stride: usize,
    /// Evaluation settings.
    pub eval: &'a EvalConfig,
    /// No progress bars.
    pub quiet: bool,
}

/// Trains and evaluates every row; `progress` is told each row before it starts.
///
/// # Errors
/// The first row that fails.
pub fn run(setup: &Setup<'_>, mut progress: impl FnMut(&Row)) -> Result<Vec<RowResult>, AblationError> {
    let Setup { train, test, pretrained, cfg, stride, eval, quiet } = *setup;
    let mut results = Vec::new();
    for row in rows(pretrained.is_some(), cfg.losses.hand) {
        progress(&row);
        let (weights, history) = match (row.train, pretrained) {
            (false, Some(p)) => (Box::new(p.clone()), History::default()),
            _ => {
                let row_cfg = TrainConfig { losses: row.losses, ..*cfg };
                let t =
                    train_predictor(train, stride, row.conditioned, pretrained, &row_cfg, BatchOrder::Seeded, quiet)
                        .map_err(|e| AblationError::Train(row.name, e))?;
                (t.weights, t.history)
            }
        };
        let models = Models { predictor: Some(&weights), classifier: None };
        let folds = evaluate(test, models, eval).map_err(|e| AblationError::Eval(row.name, e))?;
        results.push(RowResult { row, weights, history, folds });
    }
    Ok(results)
}

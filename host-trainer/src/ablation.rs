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
//!
//! **Runs.** A study is every row × every seed ([`runs`]); each [`Run`] is independent
//! ([`run_one`]), so [`run_parallel`] runs `jobs` of them at once on this machine and a scheduler
//! can run them anywhere (the CLI prints one command line per run). Each run's outcome is a
//! small report file, and the table is built from the reports ([`Spread`], [`claims`]), so
//! results merge by reading them, whoever produced them.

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

impl Row {
    /// The row's name as a file-name and command-line word: `simlpe`, `finetune`, `intention`,
    /// `lc`, `lvr`, `lrer`.
    pub fn slug(&self) -> String {
        self.name.chars().filter(char::is_ascii_alphanumeric).collect::<String>().to_lowercase()
    }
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
    /// The row's training settings (those of a row that is not trained, too).
    pub config: TrainConfig,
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

/// One training run of the study: a row's recipe with one seed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Run {
    /// The recipe.
    pub row: Row,
    /// The seed of the initial weights and the batch order.
    pub seed: u64,
}

impl Run {
    /// The run's file stem: `<row slug>-s<seed>`.
    pub fn stem(&self) -> String {
        format!("{}-s{}", self.row.slug(), self.seed)
    }
}

/// Every row × every seed, row-major (a row's seeds together).
pub fn runs(rows: &[Row], seeds: &[u64]) -> Vec<Run> {
    rows.iter().flat_map(|&row| seeds.iter().map(move |&seed| Run { row, seed })).collect()
}

/// Trains (unless the row is the pretrained model as it is) and evaluates one run.
///
/// # Errors
/// Training or evaluation failed.
pub fn run_one(setup: &Setup<'_>, run: Run) -> Result<RowResult, AblationError> {
    let Setup { train, test, pretrained, cfg, stride, eval, quiet } = *setup;
    let Run { row, seed } = run;
    let config = TrainConfig { losses: row.losses, seed, ..*cfg };
    let (weights, history) = match (row.train, pretrained) {
        (false, Some(p)) => (Box::new(p.clone()), History::default()),
        _ => {
            let t = train_predictor(train, stride, row.conditioned, pretrained, &config, BatchOrder::Seeded, quiet)
                .map_err(|e| AblationError::Train(row.name, e))?;
            (t.weights, t.history)
        }
    };
    let models = Models { predictor: Some(&weights), classifier: None };
    let folds = evaluate(test, models, eval).map_err(|e| AblationError::Eval(row.name, e))?;
    Ok(RowResult { row, config, weights, history, folds })
}

/// The stack of each run's thread.
const RUN_STACK: usize = 64 << 20;

/// Runs `runs` with up to `jobs` of them at once (each one's training uses the trainer's threads
/// as usual), handing every outcome to `done` as soon as it is finished, in completion order.
pub fn run_parallel(
    setup: &Setup<'_>,
    runs: &[Run],
    jobs: usize,
    done: impl Fn(Run, Result<RowResult, AblationError>) + Sync,
) {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let work = || {
        while let Some(&run) = runs.get(next.fetch_add(1, std::sync::atomic::Ordering::Relaxed)) {
            done(run, run_one(setup, run));
        }
    };
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, runs.len().max(1)) {
            // Training builds the ~0.5 MB weight structs on the stack (unoptimised builds copy them
            // too): a run gets the stack a main thread would have, not a spawned thread's 2 MB.
            let worker = std::thread::Builder::new().stack_size(RUN_STACK).spawn_scoped(scope, work);
            if worker.is_err() {
                // No thread to be had: run in this one.
                work();
            }
        }
    });
}

/// Mean and sample standard deviation of one metric over a row's seeds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spread {
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (n − 1 in the denominator); 0 for one seed.
    pub std: f64,
    /// Seeds.
    pub n: usize,
}

impl Spread {
    /// The spread of `values` (`None` if empty).
    pub fn of(values: &[f64]) -> Option<Self> {
        let n = values.len();
        if n == 0 {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let var = if n > 1 { values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64 } else { 0.0 };
        Some(Self { mean, std: var.sqrt(), n })
    }
}

impl std::fmt::Display for Spread {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.n > 1 { write!(f, "{:.4} ± {:.4}", self.mean, self.std) } else { write!(f, "{:.4}", self.mean) }
    }
}

/// Whether adding a row's ingredient lowered an error, judged against the spread over seeds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Lower by more than the larger of the two rows' standard deviations.
    Holds,
    /// Lower, but by no more than that spread (or one seed each: no spread to judge by).
    WithinSpread,
    /// Not lower.
    DoesNotHold,
}

impl Verdict {
    /// `after` against `before` (lower is better).
    pub fn of(before: Spread, after: Spread) -> Self {
        let gain = before.mean - after.mean;
        if gain <= 0.0 {
            Self::DoesNotHold
        } else if before.n > 1 && after.n > 1 && gain > before.std.max(after.std) {
            Self::Holds
        } else {
            Self::WithinSpread
        }
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Holds => "holds",
            Self::WithinSpread => "lower, within the spread",
            Self::DoesNotHold => "does not hold",
        })
    }
}

/// The paper's claims, one per row after the first: "adding `row` lowers the body and the
/// right-hand error of the row before it". `rows` are `(name, body, hand)` in table order; the
/// result is `(claim, body verdict, hand verdict)`.
pub fn claims(rows: &[(&str, Spread, Spread)]) -> Vec<(String, Verdict, Verdict)> {
    rows.windows(2)
        .filter_map(|pair| match pair {
            [(before, body0, hand0), (after, body1, hand1)] => Some((
                format!("{} lowers the error of {}", after.trim_start_matches("+ "), before),
                Verdict::of(*body0, *body1),
                Verdict::of(*hand0, *hand1),
            )),
            _ => None,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slugs_runs_and_spreads() {
        let rows = rows(true, intentmotion_core::RIGHT_WRIST);
        let slugs: Vec<String> = rows.iter().map(Row::slug).collect();
        assert_eq!(slugs, ["simlpe", "finetune", "intention", "lc", "lvr", "lrer"]);
        let runs = runs(&rows[..2], &[888, 1]);
        assert_eq!(
            runs.iter().map(Run::stem).collect::<Vec<_>>(),
            ["simlpe-s888", "simlpe-s1", "finetune-s888", "finetune-s1"]
        );
        let s = Spread::of(&[1.0, 2.0, 3.0]).unwrap();
        assert_eq!((s.mean, s.std, s.n), (2.0, 1.0, 3));
        assert_eq!(s.to_string(), "2.0000 ± 1.0000");
        assert_eq!(Spread::of(&[0.5]).unwrap().to_string(), "0.5000");
        assert!(Spread::of(&[]).is_none());
    }

    #[test]
    fn verdicts_weigh_the_gain_against_the_spread() {
        let s = |mean, std, n| Spread { mean, std, n };
        assert_eq!(Verdict::of(s(0.05, 0.001, 3), s(0.045, 0.002, 3)), Verdict::Holds);
        assert_eq!(Verdict::of(s(0.05, 0.004, 3), s(0.048, 0.002, 3)), Verdict::WithinSpread);
        assert_eq!(Verdict::of(s(0.05, 0.0, 1), s(0.04, 0.0, 1)), Verdict::WithinSpread);
        assert_eq!(Verdict::of(s(0.05, 0.001, 3), s(0.05, 0.001, 3)), Verdict::DoesNotHold);
        let c =
            claims(&[("siMLPe", s(0.05, 0.001, 3), s(0.1, 0.001, 3)), ("+ L_c", s(0.04, 0.001, 3), s(0.11, 0.001, 3))]);
        assert_eq!(c, [("L_c lowers the error of siMLPe".to_string(), Verdict::Holds, Verdict::DoesNotHold)]);
    }
}

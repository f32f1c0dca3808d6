//! The trials of `--data` / `--synthetic`, split by `--test-fold`.

use intentmotion_trainer::data::{
    Dataset, SyntheticConfig, Trial, csv::default_folds_file, generate, read_csv_dir, read_iri_dir,
};

use super::args::{DataArgs, Format};

/// The dataset of `args` without its `--exclude-folds`, and a line describing it for stderr.
pub fn load_data(args: &DataArgs) -> Result<(Dataset, String), Box<dyn std::error::Error>> {
    let (mut dataset, mut line) = read_data(args)?;
    if !args.exclude_folds.is_empty() {
        let before = dataset.trials.len();
        dataset.trials.retain(|t| !args.exclude_folds.contains(&t.fold));
        let folds: Vec<String> = args.exclude_folds.iter().map(usize::to_string).collect();
        line.push_str(&format!("; folds {} left out ({} trials)", folds.join(","), before - dataset.trials.len()));
    }
    Ok((dataset, line))
}

fn read_data(args: &DataArgs) -> Result<(Dataset, String), Box<dyn std::error::Error>> {
    let Some(dir) = &args.data else {
        let cfg = SyntheticConfig { trials: args.synthetic_trials, ..SyntheticConfig::default() };
        return Ok((generate(cfg), format!("synthetic: {} trials in {} folds", cfg.trials, cfg.folds)));
    };
    match args.format {
        Format::Iri => {
            let (dataset, report) = read_iri_dir(dir)?;
            let line = format!(
                "{}: {} trials of {} subjects (folds 0..{}), {} lines of another length skipped",
                dir.display(),
                report.files,
                report.subjects.len(),
                report.subjects.len(),
                report.skipped_lines
            );
            Ok((dataset, line))
        }
        Format::Csv => {
            let folds = args.folds.clone().or_else(|| default_folds_file(dir));
            let dataset = read_csv_dir(dir, folds.as_deref())?;
            let folds_note =
                folds.map_or_else(|| "no folds file: all fold 0".to_string(), |f| format!("folds {}", f.display()));
            let line = format!("{}: {} trials, {}", dir.display(), dataset.trials.len(), folds_note);
            Ok((dataset, line))
        }
    }
}

/// The training trials: all but `--test-fold` (or all).
pub fn training_trials(args: &DataArgs) -> Result<(Vec<Trial>, String), Box<dyn std::error::Error>> {
    let (dataset, line) = load_data(args)?;
    match args.test_fold {
        Some(fold) => {
            let (train, _) = dataset.split(fold)?;
            Ok((train.trials, format!("{line}; training on all folds but {fold}")))
        }
        None => Ok((dataset.trials, format!("{line}; training on every trial"))),
    }
}

/// The evaluation trials: `--test-fold` only (or all).
pub fn evaluation_trials(args: &DataArgs) -> Result<(Vec<Trial>, String), Box<dyn std::error::Error>> {
    let (dataset, line) = load_data(args)?;
    match args.test_fold {
        Some(fold) => {
            let (_, test) = dataset.split(fold)?;
            Ok((test.trials, format!("{line}; evaluating fold {fold}")))
        }
        None => Ok((dataset.trials, format!("{line}; evaluating every trial"))),
    }
}

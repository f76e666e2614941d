//! Sizing an experiment to a time budget: one training step timed per distinct network
//! (`train::timing`), then the epochs (and the input, unless given) that fit.

use super::Layout;
use super::cells::{Cell, EpochPairs, PaperTable, Protocol, all};
use crate::train::spec::{head_text, pool_text, size_text};
use crate::{Error, Result};
use serde::Serialize;

/// How a budget sized the experiment (printed before it starts, and in experiment.json).
#[derive(Debug, Clone, Serialize)]
pub struct Sizing {
    /// The budget, minutes.
    pub budget_minutes: f64,
    /// The training step measured for each distinct network (arch, input, batch): seconds.
    pub step_seconds: Vec<(String, f64)>,
    /// The training the cells are estimated to take at the chosen size, minutes.
    pub estimated_minutes: f64,
    /// The chosen epochs.
    pub epochs: usize,
    /// The chosen input.
    pub input: String,
    /// The sentence printed.
    pub line: String,
}

/// Sizes `recipe` to `minutes`: the epochs (unless given) and the input (unless given: the larger of
/// 64×256 and 32×128 that allows 8 epochs, or the given epochs), from one measured training step per
/// distinct network.
///
/// # Errors
/// A budget too small for one epoch of every cell at the smallest input, or for the epochs given.
pub fn fit_budget(
    recipe: &mut Protocol,
    tables: &[PaperTable],
    l: &Layout,
    epoch: EpochPairs,
    minutes: f64,
    epochs_given: bool,
    input_given: bool,
) -> Result<Sizing> {
    let inputs = if input_given {
        vec![recipe.input]
    } else {
        vec![[64, 256], [32, 128]]
    };
    let budget_s = minutes * 60.0 * 0.85; // the rest: preparation, evaluation, localization
    let mut last = None;
    for input in inputs {
        let mut r = recipe.clone();
        r.input = input;
        r.epochs = 1;
        let cells = all(tables, &r, l, epoch);
        let (per_epoch_s, fixed_s, steps) = epoch_seconds(&cells)?;
        let fit = ((budget_s - fixed_s).max(0.0) / per_epoch_s).floor() as usize;
        let epochs = if epochs_given {
            recipe.epochs
        } else {
            fit.clamp(1, 60)
        };
        let est = (fixed_s + per_epoch_s * epochs as f64) / 60.0;
        last = Some((input, epochs, est, steps, fit, per_epoch_s / 60.0));
        // Given epochs must fit; chosen ones need 8. (Stopping at the larger input because 8 fit
        // there refused given epochs that the smaller input holds: a test met it on a faster run.)
        let enough = if epochs_given {
            fit >= recipe.epochs
        } else {
            fit >= 8
        };
        if enough {
            break;
        }
    }
    let (input, epochs, est, steps, fit, epoch_min) = last.expect("at least one input");
    let input_text = size_text(input);
    if fit == 0 {
        return Err(Error::invalid(format!(
            "⟨budget⟩ {minutes} min: one epoch of every cell takes about {epoch_min:.1} min at {input_text} (after the room classifiers' {:.1} min); give a larger budget, fewer tables or ⟨init⟩ scratch",
            est - epochs as f64 * epoch_min
        )));
    }
    if epochs_given && fit < epochs {
        return Err(Error::invalid(format!(
            "⟨epochs⟩ {epochs} at {input_text} takes about {est:.1} min of training, more than ⟨budget⟩ {minutes} min allows (about {fit} epochs); give fewer epochs, a larger budget, or leave ⟨epochs⟩ out to let the budget choose"
        )));
    }
    recipe.input = input;
    recipe.epochs = epochs;
    Ok(Sizing {
        budget_minutes: minutes,
        step_seconds: steps,
        estimated_minutes: est,
        epochs,
        input: input_text.clone(),
        line: format!(
            "{minutes} min → input {input_text}, {epochs} epochs per cell (training estimated at {est:.1} min from one timed step per network)"
        ),
    })
}

/// What each distinct network's timed step took: (arch input batch pool head, seconds).
type Steps = Vec<(String, f64)>;

/// Seconds one epoch of every Siamese cell takes, and the seconds of the classifiers (whose epochs the
/// budget does not change), from one timed step per distinct network; and those steps.
fn epoch_seconds(cells: &[Cell]) -> Result<(f64, f64, Steps)> {
    let mut steps: Steps = Vec::new();
    let (mut per_epoch, mut fixed) = (0.0, 0.0);
    for c in cells {
        let key = format!(
            "{} {} batch {} pool {} head {}",
            c.spec.arch.name(),
            size_text(c.spec.input),
            c.batch,
            pool_text(c.spec.pool),
            head_text(&c.spec.head)
        );
        let step_s = match steps.iter().find(|(k, _)| *k == key) {
            Some((_, s)) => *s,
            None => {
                let s = crate::train::timing::time_step(
                    &c.spec,
                    c.batch,
                    1,
                    crate::train::backend::Compute::Cpu,
                )?
                .step_s;
                steps.push((key, s));
                s
            }
        };
        // The loader and the bookkeeping add about a tenth to the model's step.
        let epoch_s = 1.1 * step_s * c.pairs_per_epoch.div_ceil(c.batch) as f64;
        if c.classifier {
            // One image per sample where a pair step has two.
            fixed += 0.55 * epoch_s * c.epochs as f64;
        } else {
            per_epoch += epoch_s;
        }
    }
    Ok((per_epoch.max(1e-9), fixed, steps))
}

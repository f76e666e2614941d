//! `coldforge experiment`: the paper's experiments on a building, each cell an ordinary `train` +
//! `evaluate` run folder (and one `localize` over every localization cell and the HOG and gist
//! baselines), every command run through [`crate::stages`] so reruns reuse finished cells and a killed
//! experiment resumes. Then `experiment.json`, `tables.md` and `report.html` hold the paper's tables with
//! our figures beside the paper's own ([`paper`]).

pub mod budget;
pub mod cells;
pub mod paper;
pub mod prepare;
pub mod report;

pub use cells::{Cell, Init, PaperTable, Protocol, Training};
pub use prepare::Layout;
pub use report::ExperimentReport;

use crate::pipeline::Step;
use crate::stages::{Describe, Runner, Stage, StepRunner};
use crate::{Error, Result};
use std::path::PathBuf;
use std::time::Instant;

/// What `coldforge experiment` runs (`coldforge experiment --help` says what each does).
#[derive(Debug, Clone)]
pub struct Options {
    /// Where the building is and where everything goes.
    pub layout: Layout,
    /// The tables to run.
    pub tables: Vec<PaperTable>,
    /// How every cell trains (cells change one or two settings of it).
    pub recipe: Protocol,
    /// Minutes the whole experiment may take: sizes epochs (and the input, when not given).
    pub budget_minutes: Option<f64>,
    /// Whether `recipe.epochs` was given (a budget does not override it).
    pub epochs_given: bool,
    /// Whether `recipe.input` was given.
    pub input_given: bool,
    /// The plan training set 2 is materialized with.
    pub plan: String,
    /// Start over.
    pub fresh: bool,
}

/// Runs the experiment: the preparation stages, then every cell, then the localization, then the
/// report files.
///
/// # Errors
/// A stage fails; a budget too small for one epoch of every cell; an output cannot be read back.
pub fn run(
    o: &Options,
    run_step: &mut StepRunner<'_, Step>,
    describe: &Describe<'_, Step>,
    say: &dyn Fn(&str),
) -> Result<ExperimentReport> {
    crate::files::create_dir(&o.layout.out)?;
    let mut runner = Runner::new(run_step, describe, say, o.fresh, o.layout.at("stages.json"));
    run_with(o, &mut runner, say)
}

/// [`run`] through a runner the caller holds (the demo's, which runs its own stages around these).
///
/// # Errors
/// As [`run`].
pub fn run_with(
    o: &Options,
    runner: &mut Runner<'_, '_, Step>,
    say: &dyn Fn(&str),
) -> Result<ExperimentReport> {
    o.recipe.check()?;
    let started = Instant::now();
    let l = &o.layout;
    prepare::run(l, &o.plan, runner)?;
    let epoch = cells::EpochPairs {
        set1_images: crate::manifest::Table::read(
            &l.at("panoramas/training1/panoramas.csv"),
            &["key"],
        )?
        .len(),
        set2_samples: crate::dataset::read_index(&l.at("shards"))?.total,
    };
    let mut recipe = o.recipe.clone();
    let sizing = match o.budget_minutes {
        Some(minutes) => Some(budget::fit_budget(
            &mut recipe,
            &o.tables,
            l,
            epoch,
            minutes,
            o.epochs_given,
            o.input_given,
        )?),
        None => None,
    };
    if let Some(s) = &sizing {
        say(&format!("budget: {}", s.line));
    }
    let cells = cells::all(&o.tables, &recipe, l, epoch);
    for cell in &cells {
        runner.stage(cell_stage(l, cell))?;
    }
    let localized: Vec<&Cell> = cells.iter().filter(|c| c.localize).collect();
    runner.stage(localize_stage(l, &localized))?;
    let report =
        report::ExperimentReport::gather(o, &recipe, sizing, &cells, started, runner.log.clone())?;
    report.write(&l.out)?;
    Ok(report)
}

/// A cell's stage: train, then evaluate room discrimination on the test-4 pairs (a classifier: its
/// room accuracy on the three test sets).
fn cell_stage(l: &Layout, cell: &Cell) -> Stage<Step> {
    let run = run_dir(l, &cell.name);
    let train = Step::Train {
        out: run.clone(),
        options: Box::new(cell.train.clone()),
    };
    let (evaluate, marker) = if cell.classifier {
        let data = prepare::TESTS
            .iter()
            .map(|t| l.at(&format!("panoramas/{t}/panoramas.csv")))
            .collect();
        (
            Step::EvaluateClassifier {
                model: run.clone(),
                data,
            },
            run.join("classify-eval.json"),
        )
    } else {
        (
            Step::EvaluatePairs {
                model: run.clone(),
                pairs: l.at(prepare::EVAL_PAIRS),
                data: l.at("panoramas/test4/panoramas.csv"),
            },
            run.join("eval.json"),
        )
    };
    Stage {
        name: format!("cell {}", cell.name),
        what: cell.what.clone(),
        marker,
        clean: vec![run.clone()],
        steps: vec![train, evaluate],
    }
}

/// One `localize` of the test sets against the map: every localization cell's model, HOG and gist.
fn localize_stage(l: &Layout, cells: &[&Cell]) -> Stage<Step> {
    let cnn = cells.iter().any(|c| c.classifier);
    let descriptors = if cnn { "cnn,hog,gist" } else { "hog,gist" };
    let synth = l.building.join("synth.json");
    let step = Step::Localize {
        models: cells.iter().map(|c| run_dir(l, &c.name)).collect(),
        descriptors: descriptors.split(',').map(String::from).collect(),
        map: l.at("panoramas/map/panoramas.csv"),
        tests: prepare::TESTS
            .iter()
            .map(|t| l.at(&format!("panoramas/{t}/panoramas.csv")))
            .collect(),
        building: synth.is_file().then_some(synth),
        out: l.at("localize"),
    };
    Stage {
        name: "localize".into(),
        what: "global localization of the cloudy, night and sunny test sets: every model, HOG and gist"
            .into(),
        marker: l.at("localize/localize.json"),
        clean: vec![l.at("localize")],
        steps: vec![step],
    }
}

/// Parses `--table` names (`all` is every table).
///
/// # Errors
/// An unknown name.
pub fn parse_tables(names: &[String]) -> Result<Vec<PaperTable>> {
    let mut out = Vec::new();
    for n in names {
        if n == "all" {
            out.extend(PaperTable::ALL);
            continue;
        }
        let t = PaperTable::ALL
            .into_iter()
            .find(|t| t.name() == n)
            .ok_or_else(|| {
                Error::invalid(format!(
                    "⟨table⟩ {n}: known tables are {}, all",
                    PaperTable::ALL.map(PaperTable::name).join(", ")
                ))
            })?;
        out.push(t);
    }
    out.dedup();
    Ok(out)
}

/// Where a cell's run folder is.
pub fn run_dir(l: &Layout, cell: &str) -> PathBuf {
    l.at(&format!("runs/{cell}"))
}

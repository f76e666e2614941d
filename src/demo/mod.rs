//! The demo: the whole pipeline on a small synthetic building, every stage a list of typed steps
//! ([`crate::pipeline::Step`]), then `report.html` and `commands.sh`. The library holds the stages,
//! their reuse and the report; the caller gives the way to run a step and the command line that does
//! the same (the binary's, since command lines are the binary's), which the report and commands.sh
//! list.

pub mod report;

use crate::evaluate::PairEval;
use crate::experiment::{self, Layout, PaperTable, Protocol};
use crate::localize::run::LocalizeReport;
use crate::sets::Summary as SetsSummary;
use crate::train::config::TrainConfig;
use crate::train::rundir::RunDir;
use crate::{Error, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::pipeline::Step;
pub use crate::stages::{Describe, StageLog, StepRunner, shell_line};
use crate::stages::{Runner, Stage};

/// The demo's settings (`coldforge demo --help` says what each does).
#[derive(Debug, Clone)]
pub struct Options {
    /// Output folder.
    pub out: PathBuf,
    /// Share of the paper's sequence sizes for the demo building.
    pub scale: f64,
    /// Seed of the building and of every later stage.
    pub seed: u64,
    /// How the comparison table's networks train.
    pub recipe: Protocol,
    /// Start over instead of reusing finished stages.
    pub fresh: bool,
}

/// What the summary and the report show; also `coldforge demo --json`.
#[derive(Debug, Clone, Serialize)]
pub struct Facts {
    /// The Siamese network on training set 1: its eval.json.
    pub eval: PairEval,
    /// The comparison table (experiment.json of the demo folder).
    pub experiment: experiment::ExperimentReport,
    /// localize/localize.json.
    pub localize: LocalizeReport,
    /// The demo folder.
    pub out: PathBuf,
    /// Seconds in all.
    #[serde(rename = "seconds")]
    pub total_s: f64,
    /// sets/sets.json.
    pub sets: SetsSummary,
    /// The stages.
    pub stages: Vec<StageLog>,
    /// The building's scale.
    #[serde(skip)]
    pub scale: f64,
    /// The seed.
    #[serde(skip)]
    pub seed: u64,
    /// The Siamese network on training set 1: its config.json.
    #[serde(skip)]
    pub config: TrainConfig,
    /// Calibration error against the truth: centre, inner and outer radius (px).
    #[serde(skip)]
    pub calib_error: [f64; 3],
}

fn at(o: &Options, rel: &str) -> PathBuf {
    o.out.join(rel)
}

fn synth_stage(o: &Options) -> Stage<Step> {
    Stage {
        name: "synth".into(),
        what: format!("rendering a synthetic COLD building at scale {}", o.scale),
        marker: at(o, "building/synth.json"),
        clean: vec![],
        steps: vec![Step::Synth {
            out: at(o, "building"),
            scale: o.scale,
            seed: o.seed,
        }],
    }
}

fn effects_stage(o: &Options, first_map_key: &str) -> Stage<Step> {
    Stage {
        name: "effects".into(),
        what: "a contact sheet of every augmentation on one map panorama".into(),
        marker: at(o, "effects-sheet.png"),
        clean: vec![],
        steps: vec![Step::Preview {
            image: at(o, &format!("panoramas/map/{first_map_key}.png")),
            out: at(o, "effects-sheet.png"),
            seed: o.seed,
        }],
    }
}

/// Runs the demo: every stage's steps through `run_step` (reusing finished stages), each step told to
/// `say` as `describe` writes it; then writes `report.html` and `commands.sh`.
///
/// # Errors
/// A stage's step fails; an output a later stage needs is missing or unreadable.
pub fn run(
    o: &Options,
    run_step: &mut StepRunner<'_, Step>,
    describe: &Describe<'_, Step>,
    say: &dyn Fn(&str),
) -> Result<Facts> {
    let total = Instant::now();
    crate::files::create_dir(&o.out)?;
    let mut r = Runner::new(run_step, describe, say, o.fresh, at(o, "demo-stages.json"));
    r.stage(synth_stage(o))?;
    let options = experiment::Options {
        layout: Layout {
            out: o.out.clone(),
            building: at(o, "building"),
            seed: o.seed,
        },
        tables: vec![PaperTable::Comparison],
        recipe: o.recipe.clone(),
        budget_minutes: None,
        epochs_given: true,
        input_given: true,
        plan: "small".into(),
        fresh: o.fresh,
    };
    let report = experiment::run_with(&options, &mut r, say)?;
    let calib_error = calibration_error(&o.out)?;
    say(&format!(
        "  calibration against the synthetic truth: centre {:.2} px, radii {:.2} / {:.2} px",
        calib_error[0], calib_error[1], calib_error[2]
    ));
    r.stage(effects_stage(o, &first_key(&at(o, "sets/map.csv"))?))?;
    // The figures under the table are the Siamese network of training set 1 (the comparison's first row).
    let siamese = report
        .cells
        .iter()
        .find(|c| !c.classifier && c.training == experiment::Training::Set1)
        .ok_or_else(|| {
            Error::invalid("the comparison table trained no Siamese network on training set 1")
        })?;
    let main = experiment::run_dir(&options.layout, &siamese.name);
    let facts = Facts {
        eval: PairEval::read(&main.join("eval.json"))?,
        localize: LocalizeReport::read(&at(o, "localize/localize.json"))?,
        experiment: report,
        out: o.out.clone(),
        total_s: total.elapsed().as_secs_f64(),
        sets: crate::files::read_json(&at(o, "sets/sets.json"))?,
        stages: r.log,
        scale: o.scale,
        seed: o.seed,
        config: RunDir { dir: main }.read_config()?,
        calib_error,
    };
    write_commands(&facts)?;
    report::write(&facts, &at(o, "report.html"))?;
    Ok(facts)
}

fn calibration_error(out: &Path) -> Result<[f64; 3]> {
    let truth = crate::omni::Calibration::load(&out.join("building/synth.json"))?;
    let got = crate::omni::Calibration::load(&out.join("calib.json"))?;
    Ok([
        (got.cx - truth.cx).hypot(got.cy - truth.cy),
        (got.r_inner - truth.r_inner).abs(),
        (got.r_outer - truth.r_outer).abs(),
    ])
}

fn first_key(set: &Path) -> Result<String> {
    let table = crate::manifest::Table::read(set, &["key"])?;
    if table.is_empty() {
        return Err(Error::invalid(format!(
            "{} is empty: the demo building is too small (raise ⟨scale⟩)",
            set.display()
        )));
    }
    Ok(table.text(0, "key").to_string())
}

/// DIR/commands.sh: every stage's commands, to rerun by hand from the folder the demo ran in.
fn write_commands(f: &Facts) -> Result<()> {
    let mut text = String::from(
        "#!/bin/sh\n# The commands `coldforge demo` ran, stage by stage. Run from the folder the demo was run in\n# (paths are relative to it); demo-sets.json is written by the demo and is the sets stage's input.\nset -e\n",
    );
    for s in &f.stages {
        text.push_str(&format!("\n# {}: {}\n", s.name, s.what));
        for c in &s.commands {
            text.push_str(&shell_line(c));
            text.push('\n');
        }
    }
    crate::files::write_atomic(&f.out.join("commands.sh"), text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn command_lines_quote_what_a_shell_would_split() {
        let strings = |args: &[&str]| args.iter().map(|a| a.to_string()).collect::<Vec<_>>();
        let line = shell_line(&strings(&[
            "apply",
            "--recipe",
            "brightness(-50); rotate(1)",
            "a b.png",
        ]));
        assert_eq!(
            line,
            "coldforge apply --recipe 'brightness(-50); rotate(1)' 'a b.png'"
        );
        assert_eq!(
            shell_line(&strings(&["x", "it's"])),
            r"coldforge x 'it'\''s'"
        );
    }

    #[test]
    fn the_demo_sets_parse_as_a_definition() {
        let def = crate::sets::Definition::parse(
            crate::experiment::prepare::SETS,
            Path::new("sets-definition.json"),
        )
        .unwrap();
        assert_eq!(def.sets.len(), 7);
    }
}

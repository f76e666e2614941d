//! The experiment's results: `experiment.json` (`schemas/experiment.schema.json`), `tables.md` (the
//! paper's tables, ours beside the paper's figures) and `report.html` (the tables, each cell's loss curve,
//! the error CDF of each method).

use super::budget::Sizing;
use super::cells::{Cell, PaperTable, Protocol, Training};
use super::{Options, paper};
use crate::Result;
use crate::evaluate::PairEval;
use crate::localize::run::LocalizeReport;
use crate::stages::{StageLog, shell_line};
use crate::train::config::Objective;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// One row of a table: ours beside the paper's.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// The row's label (the paper's where it has the row).
    pub label: String,
    /// The method: a cell's run folder name, `hog` or `gist`; None when the row was not run.
    pub method: Option<String>,
    /// Ours: localization error (m) cloudy / night / sunny, or room discrimination (%) global
    /// (balanced) / same / different. None when not run.
    pub ours: Option<[f64; 3]>,
    /// The paper's figures for the row (COLD), where it has them.
    pub paper: Option<[f64; 3]>,
    /// Why a row was not run.
    pub note: Option<String>,
}

/// One table.
#[derive(Debug, Clone, Serialize)]
pub struct TableReport {
    /// Which.
    pub table: PaperTable,
    /// `localization` (mean error, m) or `room` (accuracy at the 0.5 threshold, %).
    pub figures: &'static str,
    /// Its rows.
    pub rows: Vec<Row>,
}

/// One cell's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct CellResult {
    /// Its run folder's name.
    pub name: String,
    /// What it trained on.
    pub training: Training,
    /// Epochs.
    pub epochs: usize,
    /// Pairs per epoch.
    pub pairs_per_epoch: usize,
    /// The last epoch's mean loss.
    pub final_loss: f64,
    /// Whether it is a classifier, of rooms or places (its descriptor: the head's penultimate layer).
    pub classifier: bool,
    /// Room discrimination at the 0.5 threshold: balanced, same, different (fractions), and ROC AUC; None
    /// for a classifier.
    pub room: Option<[f64; 4]>,
    /// A classifier's room accuracy over the three test sets (fraction); None for a Siamese cell.
    pub room_accuracy: Option<f64>,
    /// Mean localization error (m) cloudy / night / sunny, for localized cells.
    pub localization: Option<[f64; 3]>,
    /// The `coldforge train` command.
    pub command: String,
}

/// experiment.json.
#[derive(Debug, Clone, Serialize)]
pub struct ExperimentReport {
    /// Format tag.
    pub format: &'static str,
    /// The building.
    pub building: PathBuf,
    /// Whether it is coldforge's synthetic building (a synth.json beside it): then no figure is a COLD
    /// result.
    pub synthetic: bool,
    /// Images per set.
    pub sets: Vec<(String, usize)>,
    /// How every cell trained.
    pub recipe: Protocol,
    /// How the budget sized it, when one was given.
    pub sizing: Option<Sizing>,
    /// The tables.
    pub tables: Vec<TableReport>,
    /// Every cell.
    pub cells: Vec<CellResult>,
    /// Seconds in all.
    pub seconds: f64,
    /// Every stage, its commands and seconds (None: reused).
    pub stages: Vec<StageLog>,
}

const CONDITIONS: [&str; 3] = ["cloudy", "night", "sunny"];

impl ExperimentReport {
    /// Reads every cell's results back and lays out the tables.
    ///
    /// # Errors
    /// A cell's eval.json or metrics, or localize.json, cannot be read.
    pub fn gather(
        o: &Options,
        recipe: &Protocol,
        sizing: Option<Sizing>,
        cells: &[Cell],
        started: Instant,
        stages: Vec<StageLog>,
    ) -> Result<ExperimentReport> {
        let l = &o.layout;
        let localize = LocalizeReport::read(&l.at("localize/localize.json"))?;
        let errors = |method: &str| -> Option<[f64; 3]> {
            let m = localize.methods.iter().find(|m| m.name == method)?;
            Some(CONDITIONS.map(|c| m.conditions.get(c).map_or(f64::NAN, |s| s.mean_error_m)))
        };
        let mut results = Vec::new();
        for c in cells {
            let run = super::run_dir(l, &c.name);
            let (room, room_accuracy) = if c.classifier {
                let path = run.join("classify-eval.json");
                let e: crate::evaluate::ClassifyEval = crate::files::read_json(&path)?;
                crate::formats::check(&path, &e.format, crate::formats::CLASSIFY_EVAL)?;
                (None, Some(e.overall.accuracy))
            } else {
                let eval = PairEval::read(&run.join("eval.json"))?.result;
                (
                    Some([
                        eval.at_threshold.balanced,
                        eval.at_threshold.same_room,
                        eval.at_threshold.different_room,
                        eval.roc_auc,
                    ]),
                    None,
                )
            };
            let losses = crate::train::rundir::RunDir { dir: run.clone() }.read_losses()?;
            // The cell's train step as its stage wrote it (the stage's first step).
            let stage = format!("cell {}", c.name);
            let train = stages
                .iter()
                .find(|s| s.name == stage)
                .and_then(|s| s.commands.first())
                .ok_or_else(|| crate::Error::invalid(format!("no stage ran `{stage}`")))?;
            results.push(CellResult {
                name: c.name.clone(),
                training: c.training,
                epochs: c.epochs,
                pairs_per_epoch: c.pairs_per_epoch,
                final_loss: losses.last().map_or(f64::NAN, |(_, l)| *l),
                classifier: c.classifier,
                room,
                room_accuracy,
                localization: if c.localize { errors(&c.name) } else { None },
                command: shell_line(train),
            });
        }
        let mut tables = Vec::new();
        for &t in &o.tables {
            let mut rows = Vec::new();
            for (i, (label, _, _)) in super::cells::rows(t, recipe).into_iter().enumerate() {
                let cell = cells
                    .iter()
                    .position(|c| c.rows.iter().any(|(ct, cl)| *ct == t && *cl == label));
                let ours = cell.and_then(|k| {
                    let r = &results[k];
                    if t.localizes() {
                        r.localization
                    } else {
                        r.room
                            .map(|room| [room[0], room[1], room[2]].map(|v| 100.0 * v))
                    }
                });
                let paper = if t.localizes() {
                    paper::localization(t, i, &label)
                } else {
                    paper::room(t, &label)
                };
                rows.push(Row {
                    method: cell.map(|k| results[k].name.clone()),
                    note: cell.is_none().then(|| {
                        format!(
                            "not run: input {} is too small for it",
                            super::cells::size_text(recipe.input)
                        )
                    }),
                    label,
                    ours,
                    paper,
                });
            }
            if t == PaperTable::Comparison {
                for b in ["hog", "gist"] {
                    rows.push(Row {
                        label: b.into(),
                        method: Some(b.into()),
                        ours: errors(b),
                        paper: paper::localization(t, 0, b),
                        note: None,
                    });
                }
            }
            tables.push(TableReport {
                table: t,
                figures: if t.localizes() {
                    "localization"
                } else {
                    "room"
                },
                rows,
            });
        }
        let sets: crate::sets::Summary = crate::files::read_json(&l.at("sets/sets.json"))?;
        Ok(ExperimentReport {
            format: crate::formats::EXPERIMENT,
            building: l.building.clone(),
            synthetic: l.building.join("synth.json").is_file(),
            sets: sets
                .sets
                .iter()
                .map(|s| (s.name.clone(), s.count))
                .collect(),
            recipe: recipe.clone(),
            sizing,
            tables,
            cells: results,
            seconds: started.elapsed().as_secs_f64(),
            stages,
        })
    }

    /// Writes experiment.json, tables.md and report.html into `out`.
    ///
    /// # Errors
    /// A write failure.
    pub fn write(&self, out: &Path) -> Result<()> {
        crate::files::write_json(&out.join("experiment.json"), self)?;
        crate::files::write_atomic(&out.join("tables.md"), self.markdown().as_bytes())?;
        crate::files::write_atomic(&out.join("report.html"), self.html(out)?.as_bytes())
    }

    /// What every table states first: the building, the sizes, the budget.
    pub fn preamble(&self) -> Vec<String> {
        let r = &self.recipe;
        let mut lines = vec![
            format!(
                "Building: {}{}.",
                self.building.display(),
                if self.synthetic {
                    " (coldforge's synthetic building: no figure here is a COLD result; the paper's column is COLD's)"
                } else {
                    ""
                }
            ),
            format!(
                "Sets: {}.",
                self.sets
                    .iter()
                    .map(|(n, c)| format!("{n} {c}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            format!(
                "Every cell: {} at {}, {} epochs, batch {}, lr {}, α {}, pool {}, head {}, seed {} (cells change what their row names).",
                r.arch.name(),
                super::cells::size_text(r.input),
                r.epochs,
                r.batch,
                r.lr,
                r.margin,
                super::cells::pool_text(r.pool),
                super::cells::head_text(&r.head),
                r.seed
            ),
            match r.init {
                super::Init::Rooms => format!(
                    "Every Siamese cell starts from a room classifier of the same network trained first on the same training set ({} epochs, `--init`): our stand-in for the paper's ImageNet weights, made from the cell's own training images and room labels.",
                    r.classifier_epochs
                ),
                super::Init::Places => format!(
                    "Every Siamese cell starts from a place classifier of the same network trained first on the same training set ({} epochs, `--init`; its classes the squares of the place-classifier row below): our stand-in for the paper's ImageNet weights, made from the cell's own training images, rooms and positions.",
                    r.classifier_epochs
                ),
                super::Init::Scratch => format!(
                    "Every Siamese cell starts from random weights; the CNN row is a room classifier trained {} epochs.",
                    r.classifier_epochs
                ),
            },
        ];
        if let Some(m) = r.place_cell {
            lines.push(format!(
                "The place-classifier row (ours, not the paper's): a classifier of the same network whose classes are the {m} m × {m} m squares of each room that hold a training image (`coldforge train --place-cell {m}`), {} epochs, described by its head's penultimate layer.",
                r.classifier_epochs
            ));
        }
        if let Some(s) = &self.sizing {
            lines.push(format!("Budget: {}.", s.line));
        }
        lines.push(format!(
            "{:.1} minutes in all (reused stages not counted again).",
            self.seconds / 60.0
        ));
        lines
    }

    /// The rows of table `t` for printing: header, separator, body.
    pub fn table_rows(&self, t: &TableReport) -> Vec<Vec<String>> {
        let (unit, heads) = if t.figures == "localization" {
            ("m", ["Cloudy", "Night", "Sunny"])
        } else {
            ("%", ["Global", "Same room", "Different room"])
        };
        let mut head = vec!["Row".to_string()];
        head.extend(heads.iter().map(|h| format!("{h} (ours, {unit})")));
        head.extend(heads.iter().map(|h| format!("{h} (paper, {unit})")));
        let fmt = |v: Option<[f64; 3]>, digits: usize| -> Vec<String> {
            match v {
                Some(v) => v.iter().map(|x| format!("{x:.digits$}")).collect(),
                None => vec!["—".into(); 3],
            }
        };
        let digits = if t.figures == "localization" { 3 } else { 2 };
        let mut rows = vec![head.clone(), head.iter().map(|_| "---".into()).collect()];
        for r in &t.rows {
            let mut row = vec![match &r.note {
                Some(n) => format!("{} ({n})", r.label),
                None => r.label.clone(),
            }];
            row.extend(fmt(r.ours, digits));
            row.extend(fmt(r.paper, digits));
            rows.push(row);
        }
        rows
    }

    /// Where each learned row of the comparison table stands against HOG and gist, condition by
    /// condition: one sentence per row, saying plainly where it is not ahead (empty without that table).
    pub fn standing(&self) -> Vec<String> {
        let Some(t) = self
            .tables
            .iter()
            .find(|t| t.table == PaperTable::Comparison)
        else {
            return Vec::new();
        };
        let baseline = |name: &str| t.rows.iter().find(|r| r.label == name).and_then(|r| r.ours);
        let (Some(hog), Some(gist)) = (baseline("hog"), baseline("gist")) else {
            return Vec::new();
        };
        let mut lines = Vec::new();
        for row in t
            .rows
            .iter()
            .filter(|r| r.label != "hog" && r.label != "gist")
        {
            let Some(ours) = row.ours else { continue };
            let (mut ahead, mut behind) = (Vec::new(), Vec::new());
            for (i, c) in CONDITIONS.iter().enumerate() {
                let losers: Vec<&str> = [("HOG", hog[i]), ("gist", gist[i])]
                    .into_iter()
                    .filter(|(_, b)| ours[i] >= *b)
                    .map(|(n, _)| n)
                    .collect();
                if losers.is_empty() {
                    ahead.push(c.to_string());
                } else {
                    behind.push(format!(
                        "{c} ({:.2} m; {})",
                        ours[i],
                        losers
                            .iter()
                            .map(|n| {
                                let v = if *n == "HOG" { hog[i] } else { gist[i] };
                                format!("{n} {v:.2} m")
                            })
                            .collect::<Vec<_>>()
                            .join(", ")
                    ));
                }
            }
            lines.push(if behind.is_empty() {
                format!("{}: ahead of HOG and gist in every condition.", row.label)
            } else {
                format!(
                    "{}: ahead of HOG and gist {}; not ahead {}.",
                    row.label,
                    if ahead.is_empty() {
                        "in no condition".to_string()
                    } else {
                        format!("under {} light", ahead.join(", "))
                    },
                    behind
                        .iter()
                        .map(|b| format!("under {b}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            });
        }
        lines
    }

    fn markdown(&self) -> String {
        let mut s = String::from("# Experiment tables\n\n");
        for l in self.preamble() {
            s.push_str(&l);
            s.push('\n');
        }
        for t in &self.tables {
            s.push_str(&format!(
                "\n## {}\n\n{}\n\n",
                t.table.name(),
                if t.figures == "localization" {
                    "Mean localization error against the visual map."
                } else {
                    "Room discrimination on the test-4 pairs at the 0.5 threshold; global = (same + different) / 2, as the paper's."
                }
            ));
            for row in self.table_rows(t) {
                s.push_str(&format!("| {} |\n", row.join(" | ")));
            }
            if t.table == PaperTable::Comparison {
                s.push('\n');
                for line in self.standing() {
                    s.push_str(&format!("- {line}\n"));
                }
            }
        }
        s.push_str("\n## Commands\n\n```sh\n");
        for st in &self.stages {
            for c in &st.commands {
                s.push_str(&shell_line(c));
                s.push('\n');
            }
        }
        s.push_str("```\n");
        s
    }

    fn html(&self, out: &Path) -> Result<String> {
        let esc = crate::report::escape_html;
        let mut h = String::from(
            "<!doctype html><meta charset=\"utf-8\"><title>coldforge experiment</title>\n<style>body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}table{border-collapse:collapse;margin:0.6em 0 1.2em}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}td:first-child,th:first-child{text-align:left}img{max-width:100%}figure.chart svg{max-width:100%;height:auto}</style>\n<h1>coldforge experiment</h1>\n",
        );
        for l in self.preamble() {
            h.push_str(&format!("<p>{}</p>\n", esc(&l)));
        }
        for t in &self.tables {
            h.push_str(&format!("<h2>{}</h2>\n<table>\n", t.table.name()));
            for (i, row) in self.table_rows(t).iter().enumerate() {
                if i == 1 {
                    continue;
                }
                let tag = if i == 0 { "th" } else { "td" };
                h.push_str("<tr>");
                for c in row {
                    h.push_str(&format!("<{tag}>{}</{tag}>", esc(c)));
                }
                h.push_str("</tr>\n");
            }
            h.push_str("</table>\n");
            if t.table == PaperTable::Comparison {
                for line in self.standing() {
                    h.push_str(&format!("<p>{}</p>\n", esc(&line)));
                }
            }
        }
        h.push_str("<h2>Training loss</h2>\n");
        h.push_str(&loss_figures(&self.cells, out)?);
        h.push_str("<h2>Localization error</h2>\n");
        h.push_str(&error_figures(&self.cells, out)?);
        Ok(h)
    }
}

/// A cell's name in a chart's legend: what it is and what it trained on (its run folder's name is too
/// long to read there), the network named where the cells use several.
fn legend(
    cell: &CellResult,
    config: &crate::train::config::TrainConfig,
    several_archs: bool,
) -> String {
    let kind = match (cell.classifier, config.place_cell) {
        (false, _) => "Siamese".to_string(),
        (true, Some(m)) => format!("{m} m place classifier"),
        (true, None) => "room classifier".to_string(),
    };
    let arch = if several_archs {
        format!("{} ", config.model.arch.name())
    } else {
        String::new()
    };
    format!("{arch}{kind}, {}", cell.training.label())
}

/// Each cell's run config and legend name, in the cells' order.
fn legends(
    cells: &[CellResult],
    out: &Path,
) -> Result<Vec<(String, crate::train::config::TrainConfig)>> {
    let configs = cells
        .iter()
        .map(|c| {
            crate::train::rundir::RunDir {
                dir: out.join("runs").join(&c.name),
            }
            .read_config()
        })
        .collect::<Result<Vec<_>>>()?;
    let several = configs
        .iter()
        .any(|c| c.model.arch != configs[0].model.arch);
    Ok(cells
        .iter()
        .zip(configs)
        .map(|(cell, config)| (legend(cell, &config, several), config))
        .collect())
}

/// The training loss of every cell in `out/runs`, one chart per loss (the Siamese networks'
/// contrastive, the classifiers' cross-entropy), as HTML figures.
///
/// # Errors
/// A run's unreadable config.json or metrics.csv.
pub fn loss_figures(cells: &[CellResult], out: &Path) -> Result<String> {
    let names = legends(cells, out)?;
    let mut h = String::new();
    for (classifier, caption) in [
        (
            false,
            "Every Siamese network of the table: the mean loss of each epoch",
        ),
        (
            true,
            "Every classifier of the table (place and room classifiers): the mean loss of each epoch",
        ),
    ] {
        let runs = cells
            .iter()
            .zip(&names)
            .filter(|(c, _)| c.classifier == classifier)
            .map(|(c, (name, _))| {
                let run = crate::train::rundir::RunDir {
                    dir: out.join("runs").join(&c.name),
                };
                Ok((name.clone(), run.read_losses()?))
            })
            .collect::<Result<Vec<_>>>()?;
        if !runs.is_empty() {
            let objective = if classifier {
                Objective::Classify
            } else {
                Objective::Siamese
            };
            h.push_str(
                &crate::chart::loss_chart(&runs, objective.loss_name()).html_figure(caption)?,
            );
        }
    }
    Ok(h)
}

/// Every descriptor's error CDF, one chart per lighting condition, from `out/localize/queries.csv`, as
/// HTML figures (none when there is no localization); a cell's descriptor named as in
/// [`loss_figures`].
///
/// # Errors
/// An unreadable queries.csv or run config.
pub fn error_figures(cells: &[CellResult], out: &Path) -> Result<String> {
    let queries = out.join("localize/queries.csv");
    if !queries.is_file() {
        return Ok(String::new());
    }
    let names = legends(cells, out)?;
    let named = |method: String| {
        cells
            .iter()
            .zip(&names)
            .find(|(c, _)| c.name == method)
            .map_or(method.clone(), |(_, (name, _))| name.clone())
    };
    let mut h = String::new();
    for (condition, methods) in crate::localize::run::errors_by_condition(&queries)? {
        let methods: Vec<(String, Vec<f64>)> =
            methods.into_iter().map(|(m, e)| (named(m), e)).collect();
        let chart = crate::chart::error_cdf(
            &format!("Position error under {condition} light, every descriptor"),
            &methods,
        );
        h.push_str(&chart.html_figure(&format!(
            "{condition}: the share of test images localized within each error, per descriptor"
        ))?);
    }
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(label: &str, ours: [f64; 3]) -> Row {
        Row {
            label: label.into(),
            method: Some(label.into()),
            ours: Some(ours),
            paper: None,
            note: None,
        }
    }

    #[test]
    fn the_standing_names_every_condition_a_network_is_not_ahead_in() {
        let report = ExperimentReport {
            format: crate::formats::EXPERIMENT,
            building: "b".into(),
            synthetic: true,
            sets: Vec::new(),
            recipe: Protocol {
                arch: crate::train::arch::Arch::Simple1,
                input: [32, 128],
                epochs: 1,
                pairs_per_epoch: None,
                lr: 0.01,
                batch: 16,
                same: 0.4,
                margin: 1.0,
                pool: None,
                head: vec![500, 500, 5],
                init: crate::experiment::Init::Rooms,
                classifier_epochs: 10,
                place_cell: None,
                seed: 1,
            },
            sizing: None,
            tables: vec![TableReport {
                table: PaperTable::Comparison,
                figures: "localization",
                rows: vec![
                    row("Siamese", [1.0, 5.0, 2.0]),
                    row("Siamese + augmentation", [0.5, 1.0, 1.0]),
                    row("hog", [2.6, 2.8, 2.5]),
                    row("gist", [1.5, 3.8, 1.5]),
                ],
            }],
            cells: Vec::new(),
            seconds: 0.0,
            stages: Vec::new(),
        };
        assert_eq!(
            report.standing(),
            [
                "Siamese: ahead of HOG and gist under cloudy light; not ahead under night (5.00 m; HOG 2.80 m, gist 3.80 m), under sunny (2.00 m; gist 1.50 m).",
                "Siamese + augmentation: ahead of HOG and gist in every condition.",
            ]
        );
    }
}

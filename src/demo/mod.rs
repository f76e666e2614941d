//! The demo: the whole pipeline on a small synthetic building, every stage an ordinary coldforge command
//! (so the commands the report lists are exactly the ones that ran), then `report.html` and
//! `commands.sh`. The library holds the stages, their reuse and the report; the binary gives the way to
//! run one command ([`CommandRunner`]), since parsing a command line is the binary's.

pub mod report;

use crate::localize::run::Report as LocalizeReport;
use crate::sets::Summary as SetsSummary;
use crate::train::evaluate::PairEval;
use crate::train::run::{RunDir, TrainConfig};
use crate::{Error, Result};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The demo's settings (`coldforge demo --help` says what each does).
#[derive(Debug, Clone)]
pub struct Options {
    /// Output folder.
    pub out: PathBuf,
    /// Share of the paper's sequence sizes for the demo building.
    pub scale: f64,
    /// Seed of the building and of every later stage.
    pub seed: u64,
    /// Architecture of the trained network.
    pub arch: String,
    /// Network input size, `HxW`.
    pub input: String,
    /// Training epochs.
    pub epochs: usize,
    /// Training pairs per epoch (None: one per training sample).
    pub pairs_per_epoch: Option<usize>,
    /// Learning rate.
    pub lr: f64,
    /// Start over instead of reusing finished stages.
    pub fresh: bool,
}

/// Runs one coldforge command (its arguments, without the program name), as the command line would.
pub type CommandRunner<'a> = dyn FnMut(&[String]) -> Result<()> + 'a;

/// One stage as it ran (or was reused), for the summary and the report.
#[derive(Debug, Clone, Serialize)]
pub struct StageLog {
    /// Its name.
    pub name: &'static str,
    /// What it does, in a sentence.
    #[serde(skip)]
    pub what: String,
    /// The commands, each as its arguments (without the program name).
    #[serde(serialize_with = "shell_lines")]
    pub commands: Vec<Vec<String>>,
    /// Seconds, or None when reused.
    pub seconds: Option<f64>,
}

fn shell_lines<S: serde::Serializer>(
    commands: &[Vec<String>],
    s: S,
) -> std::result::Result<S::Ok, S::Error> {
    s.collect_seq(commands.iter().map(|c| shell_line(c)))
}

/// What the summary and the report show; also `coldforge demo --json`.
#[derive(Debug, Clone, Serialize)]
pub struct Facts {
    /// siamese/eval.json.
    pub eval: PairEval,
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
    /// siamese/config.json.
    #[serde(skip)]
    pub config: TrainConfig,
    /// Training set 2's samples.
    #[serde(skip)]
    pub samples: usize,
    /// Calibration error against the truth: centre, inner and outer radius (px).
    #[serde(skip)]
    pub calib_error: [f64; 3],
}

/// A stage: what it runs, the file whose presence says it finished (written last), what to remove
/// before running it.
struct Stage {
    name: &'static str,
    what: String,
    marker: PathBuf,
    clean: Vec<PathBuf>,
    commands: Vec<Vec<String>>,
}

/// Runs stages, reusing finished ones: a stage is finished when its marker exists and it ran with the
/// same commands; once a stage runs, every later one runs too.
struct Runner<'a, 'b> {
    run_command: &'a mut CommandRunner<'b>,
    say: &'a dyn Fn(&str),
    fresh: bool,
    log: Vec<StageLog>,
    /// DIR/demo-stages.json: each finished stage's commands, so a stage whose commands changed (another
    /// --scale, --epochs …) runs again instead of being reused.
    record_path: PathBuf,
    record: BTreeMap<String, Vec<Vec<String>>>,
}

impl Runner<'_, '_> {
    /// Runs `stage` unless it is finished; whether it ran.
    fn stage(&mut self, stage: Stage) -> Result<bool> {
        let Stage {
            name,
            what,
            marker,
            clean,
            commands,
        } = stage;
        let same = self.record.get(name) == Some(&commands);
        let ran = if !self.fresh && same && marker.exists() {
            (self.say)(&format!(
                "stage {name}: reusing {} (pass --fresh to run it again)",
                marker.display()
            ));
            None
        } else {
            (self.say)(&format!("stage {name}: {what}"));
            let t = Instant::now();
            for p in &clean {
                remove(p)?;
            }
            for c in &commands {
                (self.say)(&format!("  $ {}", shell_line(c)));
                (self.run_command)(c)
                    .map_err(|e| e.context(format!("`{}` failed", shell_line(c))))?;
            }
            let s = t.elapsed().as_secs_f64();
            (self.say)(&format!("stage {name}: {s:.1} s"));
            self.fresh = true;
            self.record.insert(name.to_string(), commands.clone());
            crate::files::write_json(&self.record_path, &self.record)?;
            Some(s)
        };
        self.log.push(StageLog {
            name,
            what,
            commands,
            seconds: ran,
        });
        Ok(ran.is_some())
    }
}

fn remove(p: &Path) -> Result<()> {
    let r = if p.is_dir() {
        std::fs::remove_dir_all(p)
    } else if p.exists() {
        std::fs::remove_file(p)
    } else {
        Ok(())
    };
    r.map_err(|e| Error::io(p, e))
}

/// A command line as a shell would take it (arguments quoted where needed).
pub fn shell_line(args: &[String]) -> String {
    let quote = |a: &String| {
        if !a.is_empty()
            && a.chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_./=,:@%+".contains(c))
        {
            a.clone()
        } else {
            format!("'{}'", a.replace('\'', r"'\''"))
        }
    };
    std::iter::once("coldforge".to_string())
        .chain(args.iter().map(quote))
        .collect::<Vec<_>>()
        .join(" ")
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|s| s.to_string()).collect()
}

fn p(path: &Path) -> String {
    path.display().to_string()
}

/// The sets the demo builds: the paper's, plus training set 2's source (seq2_cloudy3, which `materialize`
/// multiplies by the plan).
pub const DEMO_SETS: &str = r#"{
  "name": "demo",
  "description": "The paper's sets (Cabrera et al.: COLD-Freiburg part A, path 2), plus training2_source: the frames training set 2 is made from by augmentation.",
  "building": { "lab": "cold-freiburg", "part": "part_a" },
  "sets": [
    { "name": "training1", "sequences": ["seq2_cloudy3", "seq2_night1", "seq2_sunny3"] },
    { "name": "training2_source", "sequences": ["seq2_cloudy3"] },
    { "name": "map", "sequences": ["seq2_cloudy3"], "every": 5 },
    { "name": "test1_cloudy", "sequences": ["seq2_cloudy2"] },
    { "name": "test2_night", "sequences": ["seq2_night2"] },
    { "name": "test3_sunny", "sequences": ["seq2_sunny2"] },
    { "name": "test4", "union": ["test1_cloudy", "test2_night", "test3_sunny"] }
  ]
}
"#;

/// The sets unwrapped into panoramas, each into `panoramas/NAME/`.
const UNWRAPPED: [&str; 6] = [
    "training2_source",
    "map",
    "test1_cloudy",
    "test2_night",
    "test3_sunny",
    "test4",
];

/// The test sets localized against the map.
const TESTS: [&str; 3] = ["test1_cloudy", "test2_night", "test3_sunny"];

fn at(o: &Options, rel: &str) -> PathBuf {
    o.out.join(rel)
}

fn synth_stage(o: &Options) -> Stage {
    Stage {
        name: "synth",
        what: format!("rendering a synthetic COLD building at scale {}", o.scale),
        marker: at(o, "building/synth.json"),
        clean: vec![],
        commands: vec![strings(&[
            "synth",
            "--out",
            &p(&at(o, "building")),
            "--scale",
            &o.scale.to_string(),
            "--seed",
            &o.seed.to_string(),
            "--force",
        ])],
    }
}

fn ingest_stage(o: &Options) -> Stage {
    Stage {
        name: "ingest",
        what: "COLD tree → frames.csv, rooms.csv, rejects.csv".into(),
        marker: at(o, "manifests/rooms.csv"),
        clean: vec![at(o, "manifests")],
        commands: vec![strings(&[
            "ingest",
            &p(&at(o, "building")),
            "--out",
            &p(&at(o, "manifests")),
            "--strict",
        ])],
    }
}

fn sets_stage(o: &Options) -> Stage {
    Stage {
        name: "sets",
        what: "the paper's training, map and test sets (+ training set 2's source)".into(),
        marker: at(o, "sets/sets.json"),
        clean: vec![at(o, "sets")],
        commands: vec![strings(&[
            "sets",
            "--manifests",
            &p(&at(o, "manifests")),
            "--definition",
            &p(&at(o, "demo-sets.json")),
            "--out",
            &p(&at(o, "sets")),
        ])],
    }
}

fn calibrate_stage(o: &Options) -> Stage {
    Stage {
        name: "calibrate",
        what: "estimate the mirror from 40 frames of seq2_cloudy3".into(),
        marker: at(o, "calib.json"),
        clean: vec![],
        commands: vec![strings(&[
            "calibrate",
            &p(&at(o, "building/cold-freiburg/part_a/seq2_cloudy3")),
            "--out",
            &p(&at(o, "calib.json")),
            "--frames",
            "40",
        ])],
    }
}

fn unwrap_stage(o: &Options) -> Stage {
    let commands = UNWRAPPED
        .iter()
        .map(|set| {
            strings(&[
                "unwrap",
                "--manifest",
                &p(&at(o, &format!("sets/{set}.csv"))),
                "--calib",
                &p(&at(o, "calib.json")),
                "--out",
                &p(&at(o, &format!("panoramas/{set}"))),
                "--filter",
                "area",
            ])
        })
        .collect();
    Stage {
        name: "unwrap",
        what: "each set's omni frames → 128×512 panoramas (area filter)".into(),
        marker: at(o, "panoramas/test4/panoramas.csv"),
        clean: vec![at(o, "panoramas")],
        commands,
    }
}

fn effects_stage(o: &Options, first_map_key: &str) -> Stage {
    Stage {
        name: "effects",
        what: "a contact sheet of every augmentation on one map panorama".into(),
        marker: at(o, "effects-sheet.png"),
        clean: vec![],
        commands: vec![strings(&[
            "preview",
            &p(&at(o, &format!("panoramas/map/{first_map_key}.png"))),
            "--out",
            &p(&at(o, "effects-sheet.png")),
            "--seed",
            &o.seed.to_string(),
        ])],
    }
}

fn materialize_stage(o: &Options) -> Stage {
    Stage {
        name: "materialize",
        what: "training set 2: seq2_cloudy3 × the `small` plan (12 variants; the paper's has 352) → shards"
            .into(),
        marker: at(o, "shards-verified.json"),
        clean: vec![at(o, "shards"), at(o, "shards-verified.json")],
        commands: vec![
            strings(&[
                "materialize",
                "--plan",
                "small",
                "--set",
                &p(&at(o, "panoramas/training2_source/panoramas.csv")),
                "--out",
                &p(&at(o, "shards")),
                "--seed",
                &o.seed.to_string(),
                "--name",
                "train",
            ]),
            strings(&["verify", &p(&at(o, "shards"))]),
        ],
    }
}

fn pairs_stage(o: &Options) -> Stage {
    Stage {
        name: "pairs",
        what: "room-discrimination test pairs over test sets 1–3 (half same room)".into(),
        marker: at(o, "eval-pairs.csv"),
        clean: vec![],
        commands: vec![strings(&[
            "pairs",
            "--from",
            &p(&at(o, "panoramas/test4/panoramas.csv")),
            "--task",
            "room",
            "--same",
            "0.5",
            "--count",
            "2000",
            "--seed",
            &o.seed.to_string(),
            "--out",
            &p(&at(o, "eval-pairs.csv")),
        ])],
    }
}

fn train_stage(o: &Options, pairs: usize) -> Stage {
    Stage {
        name: "train",
        what: format!(
            "{} at {}, pose task, 40 % same-room pairs, {pairs} pairs × {} epochs on training set 2",
            o.arch, o.input, o.epochs
        ),
        marker: at(o, &format!("siamese/checkpoints/epoch-{:03}.bpk", o.epochs)),
        clean: vec![at(o, "siamese")],
        commands: vec![strings(&[
            "train",
            "--data",
            &p(&at(o, "shards")),
            "--arch",
            &o.arch,
            "--input",
            &o.input,
            "--task",
            "pose",
            "--same",
            "0.4",
            "--pairs-per-epoch",
            &pairs.to_string(),
            "--epochs",
            &o.epochs.to_string(),
            "--lr",
            &o.lr.to_string(),
            "--seed",
            &o.seed.to_string(),
            "--out",
            &p(&at(o, "siamese")),
        ])],
    }
}

fn evaluate_stage(o: &Options) -> Stage {
    Stage {
        name: "evaluate",
        what: "room discrimination on the test pairs".into(),
        marker: at(o, "siamese/eval.json"),
        clean: vec![],
        commands: vec![strings(&[
            "evaluate",
            "--model",
            &p(&at(o, "siamese")),
            "--pairs",
            &p(&at(o, "eval-pairs.csv")),
            "--data",
            &p(&at(o, "panoramas/test4/panoramas.csv")),
        ])],
    }
}

fn localize_stage(o: &Options) -> Stage {
    let mut localize = strings(&[
        "localize",
        "--model",
        &p(&at(o, "siamese")),
        "--descriptor",
        "hog,gist",
        "--map",
        &p(&at(o, "panoramas/map/panoramas.csv")),
        "--building",
        &p(&at(o, "building/synth.json")),
        "--out",
        &p(&at(o, "localize")),
        "--test",
    ]);
    localize.extend(
        TESTS
            .iter()
            .map(|t| p(&at(o, &format!("panoramas/{t}/panoramas.csv")))),
    );
    Stage {
        name: "localize",
        what:
            "global localization of the cloudy, night and sunny test sets: the model, HOG and gist"
                .into(),
        marker: at(o, "localize/localize.json"),
        clean: vec![at(o, "localize")],
        commands: vec![localize],
    }
}

/// Runs the demo: every stage through `run_command` (reusing finished ones), each step told to `say`;
/// then writes `report.html` and `commands.sh`.
///
/// # Errors
/// A stage's command fails; an output a later stage needs is missing or unreadable.
pub fn run(o: &Options, run_command: &mut CommandRunner<'_>, say: &dyn Fn(&str)) -> Result<Facts> {
    let total = Instant::now();
    crate::files::create_dir(&o.out)?;
    let record_path = at(o, "demo-stages.json");
    let record = match std::fs::read_to_string(&record_path) {
        Ok(text) if !o.fresh => serde_json::from_str(&text).unwrap_or_default(),
        _ => BTreeMap::new(),
    };
    let mut r = Runner {
        run_command,
        say,
        fresh: o.fresh,
        log: Vec::new(),
        record_path,
        record,
    };
    r.stage(synth_stage(o))?;
    r.stage(ingest_stage(o))?;
    // The definition is an input of the sets stage: written every time (the same bytes).
    crate::files::write_atomic(&at(o, "demo-sets.json"), DEMO_SETS.as_bytes())?;
    r.stage(sets_stage(o))?;
    let calibrated = r.stage(calibrate_stage(o))?;
    let calib_error = calibration_error(&o.out)?;
    if calibrated {
        say(&format!(
            "  against the synthetic truth: centre {:.2} px, radii {:.2} / {:.2} px",
            calib_error[0], calib_error[1], calib_error[2]
        ));
    }
    r.stage(unwrap_stage(o))?;
    r.stage(effects_stage(o, &first_key(&at(o, "sets/map.csv"))?))?;
    r.stage(materialize_stage(o))?;
    mark_verified(&o.out)?;
    r.stage(pairs_stage(o))?;
    let samples = crate::dataset::read_index(&at(o, "shards"))?.total;
    r.stage(train_stage(o, o.pairs_per_epoch.unwrap_or(samples).max(1)))?;
    r.stage(evaluate_stage(o))?;
    r.stage(localize_stage(o))?;

    let facts = Facts {
        eval: PairEval::read(&at(o, "siamese/eval.json"))?,
        localize: LocalizeReport::read(&at(o, "localize/localize.json"))?,
        out: o.out.clone(),
        total_s: total.elapsed().as_secs_f64(),
        sets: crate::files::read_json(&at(o, "sets/sets.json"))?,
        stages: r.log,
        scale: o.scale,
        seed: o.seed,
        config: RunDir {
            dir: at(o, "siamese"),
        }
        .read_config()?,
        samples,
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
            "{} is empty: the demo building is too small (raise --scale)",
            set.display()
        )));
    }
    Ok(table.text(0, "key").to_string())
}

/// The materialize stage's marker: written after `verify` passed (verify itself writes nothing), beside the
/// shard folder so that the folder holds only what materialize wrote.
fn mark_verified(out: &Path) -> Result<()> {
    let marker = out.join("shards-verified.json");
    if !marker.exists() {
        let path = out.join("shards/index.json");
        let index = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
        use sha2::Digest;
        let digest = format!("{:x}", sha2::Sha256::digest(&index));
        let text = format!(
            "{{\"verified\": true, \"index_sha256\": \"{digest}\", \"by\": \"coldforge verify\"}}\n"
        );
        crate::files::write_atomic(&marker, text.as_bytes())?;
    }
    Ok(())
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
        let def = crate::sets::Definition::parse(DEMO_SETS, Path::new("demo-sets.json")).unwrap();
        assert_eq!(def.sets.len(), 7);
    }
}

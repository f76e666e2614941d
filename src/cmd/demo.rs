//! `coldforge demo`: the whole pipeline on a small synthetic building, every stage an ordinary coldforge
//! command (so the commands the report lists are exactly the ones that ran), then the paper-style tables
//! and `report.html`.

use crate::cli::{Cli, GlobalArgs};
use anyhow::{Context, bail};
use clap::{Args, Parser};
use coldforge::synth;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Run the whole pipeline on a small synthetic building (10 % of the paper's sequence sizes by default):
/// synth → ingest → sets (the paper's, plus training set 2's source) → calibrate → unwrap → effects →
/// materialize (seq2_cloudy3 × the 12-variant `small` plan, verified) → pairs (room-discrimination test
/// pairs) → train (Simple 1 at 32×128, pose task, on the shards) → evaluate → localize (the model, HOG and
/// gist on the cloudy, night and sunny test sets) → report.html. Each stage prints its time; the run ends
/// with the paper-style tables. Results are synthetic, not COLD results.
#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  coldforge demo --out demo\n\nRerunning on the same folder reuses finished stages; --fresh starts over. DIR/commands.sh holds every stage's command."
)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = "coldforge-demo")]
    pub out: PathBuf,
    /// Share of the paper's sequence sizes for the demo building (0.1: 56 map and 742 test images).
    #[arg(long, default_value_t = 0.1, value_name = "F")]
    pub scale: f64,
    /// Seed of the demo building and of every later stage.
    #[arg(long, default_value_t = synth::DEFAULT_SEED, value_name = "S")]
    pub seed: u64,
    /// Architecture of the trained network.
    #[arg(long, default_value = "simple1", value_name = "ARCH")]
    pub arch: String,
    /// Network input size (the panoramas are 128×512; the paper trains at full size).
    #[arg(long, default_value = "32x128", value_name = "HxW")]
    pub input: String,
    /// Training epochs.
    #[arg(long, default_value_t = 4, value_name = "E")]
    pub epochs: usize,
    /// Training pairs per epoch (default: one per training sample, as the paper).
    #[arg(long, value_name = "N")]
    pub pairs_per_epoch: Option<usize>,
    /// Learning rate (the paper's is 0.001 over 30 epochs; the demo's few epochs need more).
    #[arg(long, default_value_t = 0.01, value_name = "LR")]
    pub lr: f64,
    /// Start over instead of reusing finished stages.
    #[arg(long)]
    pub fresh: bool,
}

/// One stage as it ran (or was reused), for the summary and the report.
pub struct StageLog {
    /// Its name.
    pub name: &'static str,
    /// What it does, in a sentence.
    pub what: String,
    /// The commands, each as its arguments (without the program name).
    pub commands: Vec<Vec<String>>,
    /// Seconds, or None when reused.
    pub seconds: Option<f64>,
}

/// Runs stages, reusing finished ones: a stage is finished when its marker (written last) exists and it
/// ran with the same commands; once a stage runs, every later one runs too.
struct Runner<'a> {
    global: &'a GlobalArgs,
    fresh: bool,
    log: Vec<StageLog>,
    /// DIR/demo-stages.json: each finished stage's commands, so a stage whose commands changed (another
    /// --scale, --epochs …) runs again instead of being reused.
    record_path: PathBuf,
    record: BTreeMap<String, Vec<Vec<String>>>,
}

impl Runner<'_> {
    fn say(&self, msg: &str) {
        if !self.global.quiet {
            println!("{msg}");
        }
    }

    /// Runs `commands` unless `marker` exists; removes `clean` first.
    fn stage(
        &mut self,
        name: &'static str,
        what: String,
        marker: &Path,
        clean: &[PathBuf],
        commands: Vec<Vec<String>>,
    ) -> anyhow::Result<bool> {
        let same = self.record.get(name) == Some(&commands);
        let ran = if !self.fresh && same && marker.exists() {
            self.say(&format!(
                "stage {name}: reusing {} (pass --fresh to run it again)",
                marker.display()
            ));
            None
        } else {
            self.say(&format!("stage {name}: {what}"));
            let t = Instant::now();
            for p in clean {
                remove(p)?;
            }
            for c in &commands {
                self.say(&format!("  $ {}", shell_line(c)));
                run_command(c, self.global)?;
            }
            let s = t.elapsed().as_secs_f64();
            self.say(&format!("stage {name}: {s:.1} s"));
            self.fresh = true;
            self.record.insert(name.to_string(), commands.clone());
            let text = serde_json::to_string_pretty(&self.record)?;
            coldforge::synth::write_atomic(&self.record_path, text.as_bytes())?;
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

fn remove(p: &Path) -> anyhow::Result<()> {
    let r = if p.is_dir() {
        std::fs::remove_dir_all(p)
    } else if p.exists() {
        std::fs::remove_file(p)
    } else {
        Ok(())
    };
    r.with_context(|| format!("cannot remove {}", p.display()))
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

/// Runs one coldforge command in this process, parsed exactly as the command line would be.
fn run_command(args: &[String], global: &GlobalArgs) -> anyhow::Result<()> {
    let mut argv = vec!["coldforge".to_string()];
    if global.quiet {
        argv.push("--quiet".into());
    }
    argv.extend(args.iter().cloned());
    let cli = Cli::try_parse_from(&argv)
        .with_context(|| format!("the demo built a bad command: {}", shell_line(args)))?;
    super::run(&cli).with_context(|| format!("`{}` failed", shell_line(args)))
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|s| s.to_string()).collect()
}

fn p(path: &Path) -> String {
    path.display().to_string()
}

/// The sets the demo builds: the paper's, plus training set 2's source (seq2_cloudy3, which `materialize`
/// multiplies by the plan).
const DEMO_SETS: &str = r#"{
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

fn read_json(path: &Path) -> anyhow::Result<Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))
}

/// Runs `demo`.
pub fn run(args: &DemoArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let total = Instant::now();
    let out = &args.out;
    let at = |rel: &str| out.join(rel);
    let seed = args.seed.to_string();
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let record_path = at("demo-stages.json");
    let record = match std::fs::read_to_string(&record_path) {
        Ok(text) if !args.fresh => serde_json::from_str(&text).unwrap_or_default(),
        _ => BTreeMap::new(),
    };
    let mut r = Runner {
        global,
        fresh: args.fresh,
        log: Vec::new(),
        record_path,
        record,
    };

    r.stage(
        "synth",
        format!(
            "rendering a synthetic COLD building at scale {}",
            args.scale
        ),
        &at("building/synth.json"),
        &[],
        vec![strings(&[
            "synth",
            "--out",
            &p(&at("building")),
            "--scale",
            &args.scale.to_string(),
            "--seed",
            &seed,
            "--force",
        ])],
    )?;
    r.stage(
        "ingest",
        "COLD tree → frames.csv, rooms.csv, rejects.csv".into(),
        &at("manifests/rooms.csv"),
        &[at("manifests")],
        vec![strings(&[
            "ingest",
            &p(&at("building")),
            "--out",
            &p(&at("manifests")),
            "--strict",
        ])],
    )?;
    // The definition is an input of the sets stage: written every time (the same bytes).
    coldforge::synth::write_atomic(&at("demo-sets.json"), DEMO_SETS.as_bytes())?;
    r.stage(
        "sets",
        "the paper's training, map and test sets (+ training set 2's source)".into(),
        &at("sets/sets.json"),
        &[at("sets")],
        vec![strings(&[
            "sets",
            "--manifests",
            &p(&at("manifests")),
            "--definition",
            &p(&at("demo-sets.json")),
            "--out",
            &p(&at("sets")),
        ])],
    )?;
    let ran = r.stage(
        "calibrate",
        "estimate the mirror from 40 frames of seq2_cloudy3".into(),
        &at("calib.json"),
        &[],
        vec![strings(&[
            "calibrate",
            &p(&at("building/cold-freiburg/part_a/seq2_cloudy3")),
            "--out",
            &p(&at("calib.json")),
            "--frames",
            "40",
        ])],
    )?;
    let calib_error = calibration_error(out)?;
    if ran {
        r.say(&format!(
            "  against the synthetic truth: centre {:.2} px, radii {:.2} / {:.2} px",
            calib_error[0], calib_error[1], calib_error[2]
        ));
    }
    let unwraps: Vec<Vec<String>> = UNWRAPPED
        .iter()
        .map(|set| {
            strings(&[
                "unwrap",
                "--manifest",
                &p(&at(&format!("sets/{set}.csv"))),
                "--calib",
                &p(&at("calib.json")),
                "--out",
                &p(&at(&format!("panoramas/{set}"))),
                "--filter",
                "area",
            ])
        })
        .collect();
    r.stage(
        "unwrap",
        "each set's omni frames → 128×512 panoramas (area filter)".into(),
        &at("panoramas/test4/panoramas.csv"),
        &[at("panoramas")],
        unwraps,
    )?;
    let first_map_key = first_key(&at("sets/map.csv"))?;
    r.stage(
        "effects",
        "a contact sheet of every augmentation on one map panorama".into(),
        &at("effects-sheet.png"),
        &[],
        vec![strings(&[
            "preview",
            &p(&at(&format!("panoramas/map/{first_map_key}.png"))),
            "--out",
            &p(&at("effects-sheet.png")),
            "--seed",
            &seed,
        ])],
    )?;
    r.stage(
        "materialize",
        "training set 2: seq2_cloudy3 × the `small` plan (12 variants; the paper's has 352) → shards"
            .into(),
        &at("shards-verified.json"),
        &[at("shards"), at("shards-verified.json")],
        vec![
            strings(&[
                "materialize",
                "--plan",
                "small",
                "--set",
                &p(&at("panoramas/training2_source/panoramas.csv")),
                "--out",
                &p(&at("shards")),
                "--seed",
                &seed,
                "--name",
                "train",
            ]),
            strings(&["verify", &p(&at("shards"))]),
        ],
    )?;
    mark_verified(out)?;
    r.stage(
        "pairs",
        "room-discrimination test pairs over test sets 1–3 (half same room)".into(),
        &at("eval-pairs.csv"),
        &[],
        vec![strings(&[
            "pairs",
            "--from",
            &p(&at("panoramas/test4/panoramas.csv")),
            "--task",
            "room",
            "--same",
            "0.5",
            "--count",
            "2000",
            "--seed",
            &seed,
            "--out",
            &p(&at("eval-pairs.csv")),
        ])],
    )?;
    let samples = read_json(&at("shards/index.json"))?["total"]
        .as_u64()
        .unwrap_or(0) as usize;
    let pairs = args.pairs_per_epoch.unwrap_or(samples).max(1);
    let last_checkpoint = format!("siamese/checkpoints/epoch-{:03}.bpk", args.epochs);
    r.stage(
        "train",
        format!(
            "{} at {}, pose task, 40 % same-room pairs, {pairs} pairs × {} epochs on training set 2",
            args.arch, args.input, args.epochs
        ),
        &at(&last_checkpoint),
        &[at("siamese")],
        vec![strings(&[
            "train",
            "--data",
            &p(&at("shards")),
            "--arch",
            &args.arch,
            "--input",
            &args.input,
            "--task",
            "pose",
            "--same",
            "0.4",
            "--pairs-per-epoch",
            &pairs.to_string(),
            "--epochs",
            &args.epochs.to_string(),
            "--lr",
            &args.lr.to_string(),
            "--seed",
            &seed,
            "--out",
            &p(&at("siamese")),
        ])],
    )?;
    r.stage(
        "evaluate",
        "room discrimination on the test pairs".into(),
        &at("siamese/eval.json"),
        &[],
        vec![strings(&[
            "evaluate",
            "--model",
            &p(&at("siamese")),
            "--pairs",
            &p(&at("eval-pairs.csv")),
            "--data",
            &p(&at("panoramas/test4/panoramas.csv")),
        ])],
    )?;
    let mut localize = strings(&[
        "localize",
        "--model",
        &p(&at("siamese")),
        "--descriptor",
        "hog,gist",
        "--map",
        &p(&at("panoramas/map/panoramas.csv")),
        "--building",
        &p(&at("building/synth.json")),
        "--out",
        &p(&at("localize")),
        "--test",
    ]);
    localize.extend(
        TESTS
            .iter()
            .map(|t| p(&at(&format!("panoramas/{t}/panoramas.csv")))),
    );
    r.stage(
        "localize",
        "global localization of the cloudy, night and sunny test sets: the model, HOG and gist"
            .into(),
        &at("localize/localize.json"),
        &[at("localize")],
        vec![localize],
    )?;

    let total_s = total.elapsed().as_secs_f64();
    let facts = Facts {
        out: out.clone(),
        scale: args.scale,
        seed: args.seed,
        sets: read_json(&at("sets/sets.json"))?,
        config: read_json(&at("siamese/config.json"))?,
        eval: read_json(&at("siamese/eval.json"))?,
        localize: read_json(&at("localize/localize.json"))?,
        samples,
        calib_error,
        stages: r.log,
        total_s,
    };
    write_commands(&facts)?;
    super::demo_report::write(&facts, &at("report.html"))?;
    if global.json {
        return super::print_json(&serde_json::json!({
            "out": out,
            "seconds": total_s,
            "stages": facts.stages.iter().map(|s| serde_json::json!({
                "name": s.name, "seconds": s.seconds,
                "commands": s.commands.iter().map(|c| shell_line(c)).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
            "sets": facts.sets, "eval": facts.eval, "localize": facts.localize,
        }));
    }
    if !global.quiet {
        print_summary(&facts);
    }
    Ok(())
}

/// What the summary and the report show.
pub struct Facts {
    /// The demo folder.
    pub out: PathBuf,
    /// The building's scale.
    pub scale: f64,
    /// The seed.
    pub seed: u64,
    /// sets/sets.json.
    pub sets: Value,
    /// siamese/config.json.
    pub config: Value,
    /// siamese/eval.json.
    pub eval: Value,
    /// localize/localize.json.
    pub localize: Value,
    /// Training set 2's samples.
    pub samples: usize,
    /// Calibration error against the truth: centre, inner and outer radius (px).
    pub calib_error: [f64; 3],
    /// The stages.
    pub stages: Vec<StageLog>,
    /// Seconds in all.
    pub total_s: f64,
}

fn calibration_error(out: &Path) -> anyhow::Result<[f64; 3]> {
    let truth = coldforge::omni::Calibration::load(&out.join("building/synth.json"))?;
    let got = coldforge::omni::Calibration::load(&out.join("calib.json"))?;
    Ok([
        (got.cx - truth.cx).hypot(got.cy - truth.cy),
        (got.r_inner - truth.r_inner).abs(),
        (got.r_outer - truth.r_outer).abs(),
    ])
}

fn first_key(set: &Path) -> anyhow::Result<String> {
    let table = coldforge::manifest::Table::read(set, &["key"])?;
    if table.is_empty() {
        bail!(
            "{} is empty: the demo building is too small (raise --scale)",
            set.display()
        );
    }
    Ok(table.text(0, "key").to_string())
}

/// The materialize stage's marker: written after `verify` passed (verify itself writes nothing), beside the
/// shard folder so that the folder holds only what materialize wrote.
fn mark_verified(out: &Path) -> anyhow::Result<()> {
    let marker = out.join("shards-verified.json");
    if !marker.exists() {
        let index = std::fs::read(out.join("shards/index.json"))?;
        use sha2::Digest;
        let digest = format!("{:x}", sha2::Sha256::digest(&index));
        let text = format!(
            "{{\"verified\": true, \"index_sha256\": \"{digest}\", \"by\": \"coldforge verify\"}}\n"
        );
        coldforge::synth::write_atomic(&marker, text.as_bytes())?;
    }
    Ok(())
}

/// DIR/commands.sh: every stage's commands, to rerun by hand from the folder the demo ran in.
fn write_commands(f: &Facts) -> anyhow::Result<()> {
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
    coldforge::synth::write_atomic(&f.out.join("commands.sh"), text.as_bytes())?;
    Ok(())
}

/// Prints rows as a Markdown table (the separator row as `|---|`).
fn print_rows(rows: &[Vec<String>]) {
    for row in rows {
        if row.iter().all(|c| c == "---") {
            println!("|{}", "---|".repeat(row.len()));
        } else {
            println!("| {} |", row.join(" | "));
        }
    }
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// The paper-style tables: the sets, room discrimination, localization error per lighting condition.
fn print_summary(f: &Facts) {
    println!(
        "\n=== summary (synthetic building, scale {}: not COLD results) ===",
        f.scale
    );
    println!("\nimages per set");
    print_rows(&super::demo_report::set_rows(&f.sets));
    let r = &f.eval["result"];
    let pct = |v: &Value| format!("{:.2} %", 100.0 * num(v));
    println!(
        "\nroom discrimination ({} same-room and {} different-room test pairs)",
        r["same_pairs"], r["different_pairs"]
    );
    println!(
        "| Network | Threshold | Global Test Accuracy | Same Room Accuracy | Different Room Accuracy |"
    );
    println!("|---|---|---|---|---|");
    for (what, a) in [("", &r["at_threshold"]), (" (best threshold)", &r["best"])] {
        println!(
            "| {}{what} | {:.4} | {} | {} | {} |",
            f.config["model"]["arch"].as_str().unwrap_or("?"),
            num(&a["threshold"]),
            pct(&a["overall"]),
            pct(&a["same_room"]),
            pct(&a["different_room"])
        );
    }
    println!("ROC AUC {:.4}", num(&r["roc_auc"]));
    println!("\nmean localization error (the paper's comparison table)");
    print_rows(&super::demo_report::localization_rows(&f.localize));
    println!("\nstage times");
    for s in &f.stages {
        println!(
            "  {:<12} {}",
            s.name,
            s.seconds
                .map_or("reused".to_string(), |t| format!("{t:.1} s"))
        );
    }
    println!(
        "\ndemo: {:.1} s in all; report: {} · commands: {}",
        f.total_s,
        f.out.join("report.html").display(),
        f.out.join("commands.sh").display()
    );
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
        let cli = Cli::try_parse_from(["coldforge", "demo", "--out", "d"]).unwrap();
        assert!(matches!(cli.command, crate::cli::Command::Demo(_)));
        let v: Value = serde_json::from_str(DEMO_SETS).unwrap();
        assert_eq!(v["sets"].as_array().unwrap().len(), 7);
    }
}

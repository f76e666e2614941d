//! The preparation every experiment shares: the building's frames ingested, the paper's sets (plus
//! training set 2's source), the mirror calibrated, every set unwrapped into panoramas, training set 2
//! materialized into shards, and the room-discrimination test pairs (7,000 over test set 4, as the
//! paper's).

use crate::dataset::write::Request;
use crate::omni::Filter;
use crate::pairs::Task;
use crate::pipeline::Step;
use crate::stages::{Runner, Stage};
use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// Where an experiment reads its building and writes everything.
#[derive(Debug, Clone)]
pub struct Layout {
    /// The output folder.
    pub out: PathBuf,
    /// The building: a COLD tree (`coldforge synth` writes one, with `synth.json` beside it).
    pub building: PathBuf,
    /// Seed of every stage.
    pub seed: u64,
}

impl Layout {
    /// A path inside the output folder.
    pub fn at(&self, rel: &str) -> PathBuf {
        self.out.join(rel)
    }
}

/// The room-discrimination test pairs (in the output folder).
pub const EVAL_PAIRS: &str = "eval-pairs.csv";

/// Test pairs drawn over test set 4 (the paper's 7,000).
pub const EVAL_PAIR_COUNT: usize = 7000;

/// The sets an experiment builds: the paper's, plus training set 2's source (seq2_cloudy3, which `materialize`
/// multiplies by the plan).
pub const SETS: &str = r#"{
  "name": "experiment",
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
pub const UNWRAPPED: [&str; 7] = [
    "training1",
    "training2_source",
    "map",
    "test1_cloudy",
    "test2_night",
    "test3_sunny",
    "test4",
];

/// The test sets localized against the map.
pub const TESTS: [&str; 3] = ["test1_cloudy", "test2_night", "test3_sunny"];

/// Runs the preparation stages (reusing finished ones); training set 2 is materialized with `plan`.
///
/// # Errors
/// A stage fails.
pub fn run(l: &Layout, plan: &str, runner: &mut Runner<'_, '_, Step>) -> Result<()> {
    runner.stage(ingest_stage(l))?;
    // The definition is an input of the sets stage: written every time (the same bytes).
    crate::files::write_atomic(&l.at("sets-definition.json"), SETS.as_bytes())?;
    runner.stage(sets_stage(l))?;
    runner.stage(calibrate_stage(l))?;
    runner.stage(unwrap_stage(l))?;
    runner.stage(materialize_stage(l, plan))?;
    mark_verified(&l.out)?;
    runner.stage(pairs_stage(l))?;
    Ok(())
}

fn ingest_stage(l: &Layout) -> Stage<Step> {
    Stage {
        name: "ingest".into(),
        what: "COLD tree → frames.csv, rooms.csv, rejects.csv".into(),
        marker: l.at("manifests/rooms.csv"),
        clean: vec![l.at("manifests")],
        steps: vec![Step::Ingest {
            root: l.building.clone(),
            out: l.at("manifests"),
        }],
    }
}

fn sets_stage(l: &Layout) -> Stage<Step> {
    Stage {
        name: "sets".into(),
        what: "the paper's training, map and test sets (+ training set 2's source)".into(),
        marker: l.at("sets/sets.json"),
        clean: vec![l.at("sets")],
        steps: vec![Step::Sets {
            manifests: l.at("manifests"),
            definition: l.at("sets-definition.json"),
            out: l.at("sets"),
        }],
    }
}

fn calibrate_stage(l: &Layout) -> Stage<Step> {
    Stage {
        name: "calibrate".into(),
        what: "estimate the mirror from 40 frames of seq2_cloudy3".into(),
        marker: l.at("calib.json"),
        clean: vec![],
        steps: vec![Step::Calibrate {
            sequence: l.building.join("cold-freiburg/part_a/seq2_cloudy3"),
            out: l.at("calib.json"),
            frames: 40,
        }],
    }
}

fn unwrap_stage(l: &Layout) -> Stage<Step> {
    let steps = UNWRAPPED
        .iter()
        .map(|set| Step::Unwrap {
            manifest: l.at(&format!("sets/{set}.csv")),
            calib: l.at("calib.json"),
            out: l.at(&format!("panoramas/{set}")),
            filter: Filter::Area,
        })
        .collect();
    Stage {
        name: "unwrap".into(),
        what: "each set's omni frames → 128×512 panoramas (area filter)".into(),
        marker: l.at("panoramas/test4/panoramas.csv"),
        clean: vec![l.at("panoramas")],
        steps,
    }
}

fn materialize_stage(l: &Layout, plan: &str) -> Stage<Step> {
    let request = Request {
        seed: l.seed,
        name: "train".into(),
        ..Request::new(
            plan,
            l.at("panoramas/training2_source/panoramas.csv"),
            l.at("shards"),
        )
    };
    Stage {
        name: "materialize".into(),
        what: format!("training set 2: seq2_cloudy3 × the `{plan}` plan → shards"),
        marker: l.at("shards-verified.json"),
        clean: vec![l.at("shards"), l.at("shards-verified.json")],
        steps: vec![
            Step::Materialize(request),
            Step::Verify {
                dir: l.at("shards"),
            },
        ],
    }
}

fn pairs_stage(l: &Layout) -> Stage<Step> {
    Stage {
        name: "pairs".into(),
        what: "room-discrimination test pairs over test set 4 (half same room)".into(),
        marker: l.at(EVAL_PAIRS),
        clean: vec![],
        steps: vec![Step::Pairs {
            from: l.at("panoramas/test4/panoramas.csv"),
            task: Task::Room,
            same: 0.5,
            count: EVAL_PAIR_COUNT,
            seed: l.seed,
            out: l.at(EVAL_PAIRS),
        }],
    }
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

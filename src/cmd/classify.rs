//! Room-classification accuracy of a room classifier (`coldforge train --objective classify`), per test set,
//! per lighting condition and per room, against the majority-room share of the same images.

use crate::cli::GlobalArgs;
use anyhow::bail;
use coldforge::localize::places::PlaceSet;
use coldforge::train::eval::{Layer, descriptors_of};
use coldforge::train::run::{self, RunDir};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Right and total.
#[derive(Debug, Default, Clone, Copy, Serialize)]
struct Count {
    images: usize,
    right: usize,
    accuracy: f64,
}

impl Count {
    fn add(&mut self, right: bool) {
        self.images += 1;
        self.right += usize::from(right);
        self.accuracy = self.right as f64 / self.images as f64;
    }
}

#[derive(Serialize)]
struct SetResult {
    name: String,
    path: PathBuf,
    all: Count,
    conditions: BTreeMap<String, Count>,
}

#[derive(Serialize)]
struct Report {
    format: &'static str,
    model: PathBuf,
    arch: String,
    rooms: Vec<String>,
    sets: Vec<SetResult>,
    conditions: BTreeMap<String, Count>,
    per_room: BTreeMap<String, Count>,
    overall: Count,
    majority_room: String,
    majority_share: f64,
}

/// Classifies every image of `data` (panorama manifests), reports and writes RUNDIR/classify-eval.json.
///
/// # Errors
/// A bad manifest, a room the classifier does not know, an image that cannot be loaded.
pub fn evaluate_and_report(
    rundir: &RunDir,
    data: &[PathBuf],
    global: &GlobalArgs,
) -> anyhow::Result<()> {
    let (config, model) = rundir.load_trained()?;
    let mut sets = Vec::new();
    let mut conditions: BTreeMap<String, Count> = BTreeMap::new();
    let mut per_room: BTreeMap<String, Count> = BTreeMap::new();
    let mut overall = Count::default();
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    for path in data {
        let set = PlaceSet::read(path, None)?;
        if set.is_empty() {
            bail!("{} has no images to classify", path.display());
        }
        let unknown: Vec<&str> = set
            .room_counts()
            .into_keys()
            .filter(|r| !config.rooms.iter().any(|k| k == r))
            .collect();
        if !unknown.is_empty() {
            bail!(
                "{} has rooms the classifier was not trained on: {} (it knows {})",
                path.display(),
                unknown.join(", "),
                config.rooms.join(", ")
            );
        }
        let bar = coldforge::progress::bar(set.len() as u64, &set.name, global.quiet);
        let scores = descriptors_of(
            &model,
            set.len(),
            |i| set.load(i),
            config.input(),
            32,
            Layer::Output,
            |n| bar.inc(n as u64),
        )?;
        bar.finish_and_clear();
        let mut result = SetResult {
            name: set.name.clone(),
            path: path.clone(),
            all: Count::default(),
            conditions: BTreeMap::new(),
        };
        for (place, s) in set.places.iter().zip(&scores) {
            let best = (0..s.len())
                .max_by(|&a, &b| s[a].total_cmp(&s[b]).then(b.cmp(&a)))
                .expect("one score per room");
            let right = config.rooms[best] == place.room;
            result.all.add(right);
            result
                .conditions
                .entry(place.condition.clone())
                .or_default()
                .add(right);
            conditions
                .entry(place.condition.clone())
                .or_default()
                .add(right);
            per_room.entry(place.room.clone()).or_default().add(right);
            overall.add(right);
            *seen.entry(place.room.clone()).or_insert(0) += 1;
        }
        sets.push(result);
    }
    let (majority_room, majority) = seen
        .iter()
        .max_by_key(|(_, n)| **n)
        .map(|(r, n)| (r.clone(), *n))
        .unwrap_or_default();
    let report = Report {
        format: "coldforge-classify-eval/1",
        model: rundir.dir.clone(),
        arch: config.model.arch.name().to_string(),
        rooms: config.rooms.clone(),
        sets,
        conditions,
        per_room,
        overall,
        majority_room,
        majority_share: majority as f64 / overall.images.max(1) as f64,
    };
    let out = rundir.dir.join("classify-eval.json");
    run::write_json(&out, &report)?;
    if global.json {
        return super::print_json(&report);
    }
    print_report(&report, &out);
    Ok(())
}

fn print_report(r: &Report, out: &Path) {
    let pct = |c: &Count| format!("{:.2} %", 100.0 * c.accuracy);
    println!(
        "room classification: {} images of {} set(s), {} rooms",
        r.overall.images,
        r.sets.len(),
        r.rooms.len()
    );
    println!("| set | images | accuracy |");
    println!("|---|---|---|");
    for s in &r.sets {
        println!("| {} | {} | {} |", s.name, s.all.images, pct(&s.all));
    }
    println!("| all | {} | {} |", r.overall.images, pct(&r.overall));
    let heads: Vec<String> = r
        .conditions
        .keys()
        .map(|c| format!("{c} accuracy"))
        .collect();
    println!("| Network | {} | all |", heads.join(" | "));
    println!("|---|{}---|", "---|".repeat(heads.len()));
    let cells: Vec<String> = r.conditions.values().map(pct).collect();
    println!(
        "| {} | {} | {} |",
        r.arch,
        cells.join(" | "),
        pct(&r.overall)
    );
    println!(
        "always answering the most frequent room ({}) would score {:.2} %",
        r.majority_room,
        100.0 * r.majority_share
    );
    println!("  written: {}", out.display());
}

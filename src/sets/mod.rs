//! `sets`: the paper's experimental sets (training, visual map, tests per lighting condition) — or any
//! sets a definition file describes — selected from a frames manifest.

pub mod kb;

use crate::manifest::{self, FrameRecord};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The built-in `paper` preset (`src/sets/paper.json`).
pub const PAPER: &str = include_str!("paper.json");

/// A set definition file (`schemas/setdef.schema.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Definition {
    /// Name of the definition (`paper`).
    pub name: String,
    /// What it is for.
    #[serde(default)]
    pub description: String,
    /// The building the sets come from; a frame whose lab or part is empty (a renamed folder) matches.
    #[serde(default)]
    pub building: Building,
    /// The sets, in order; a union may only name sets defined before it.
    pub sets: Vec<SetDef>,
}

/// Lab and part of the building.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Building {
    /// Lab folder name (`cold-freiburg`); empty matches any.
    #[serde(default)]
    pub lab: String,
    /// Part folder name (`part_a`); empty matches any.
    #[serde(default)]
    pub part: String,
}

/// One set: frames of some sequences (optionally every n-th, optionally some rooms), or a union.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetDef {
    /// The set's name: `[a-z0-9_-]`, used as the file name `NAME.csv`.
    pub name: String,
    /// Sequences whose frames it takes (`seq2_cloudy3`), in this order.
    #[serde(default)]
    pub sequences: Vec<String>,
    /// Take every n-th frame of each sequence in time order, starting with the first (`every: 5`).
    #[serde(default)]
    pub every: Option<usize>,
    /// Only these rooms.
    #[serde(default)]
    pub rooms: Option<Vec<String>>,
    /// Instead: the union of earlier sets, in order.
    #[serde(default)]
    pub union: Vec<String>,
}

/// A built set.
#[derive(Debug, Clone)]
pub struct Set {
    /// Its name.
    pub name: String,
    /// Its frames.
    pub frames: Vec<FrameRecord>,
}

/// `sets.json`: what was built (`schemas/sets.schema.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The definition used.
    pub definition: String,
    /// The frames manifest the sets were taken from.
    pub manifest: String,
    /// Largest distance between two frames of the building (every frame of its lab and part in the
    /// manifest), metres: the paper's K_b.
    pub k_b: f64,
    /// How many frames K_b was computed over.
    pub k_b_frames: usize,
    /// Per set: file, count, frames per room, the sequences it draws on.
    pub sets: Vec<SetSummary>,
}

/// One set in `sets.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetSummary {
    /// Name.
    pub name: String,
    /// File, relative to `sets.json`.
    pub file: String,
    /// Frames.
    pub count: usize,
    /// Frames per room.
    pub rooms: BTreeMap<String, usize>,
    /// Sequences drawn on.
    pub sequences: Vec<String>,
}

impl Definition {
    /// Parses and checks a definition; `origin` names it in errors.
    ///
    /// # Errors
    /// Bad JSON or unknown fields (with line and column), bad names, a union of unknown sets, a set with
    /// neither sequences nor a union.
    pub fn parse(text: &str, origin: &Path) -> Result<Definition> {
        let def: Definition = serde_json::from_str(text).map_err(|e| {
            Error::format(
                origin,
                Some(e.line() as u64),
                format!("not a set definition: {e}"),
            )
        })?;
        let mut known: Vec<&str> = Vec::new();
        for s in &def.sets {
            let bad = |msg: String| Error::format(origin, None, format!("set `{}`: {msg}", s.name));
            if !crate::manifest::is_valid_key(&s.name) {
                return Err(bad("a set name may use only a-z, 0-9, `_` and `-`".into()));
            }
            if known.contains(&s.name.as_str()) {
                return Err(bad("defined twice".into()));
            }
            match (s.sequences.is_empty(), s.union.is_empty()) {
                (true, true) => return Err(bad("give `sequences` or `union`".into())),
                (false, false) => return Err(bad("give `sequences` or `union`, not both".into())),
                _ => {}
            }
            if s.every == Some(0) {
                return Err(bad("`every` must be at least 1".into()));
            }
            if let Some(u) = s.union.iter().find(|u| !known.contains(&u.as_str())) {
                return Err(bad(format!(
                    "`union` names `{u}`, which is not a set defined before it"
                )));
            }
            known.push(&s.name);
        }
        if def.sets.is_empty() {
            return Err(Error::format(origin, None, "no sets defined"));
        }
        Ok(def)
    }

    /// The built-in preset of that name.
    ///
    /// # Errors
    /// An unknown preset name.
    pub fn preset(name: &str) -> Result<Definition> {
        match name {
            "paper" => Definition::parse(PAPER, Path::new("<preset paper>")),
            other => Err(Error::invalid(format!(
                "unknown preset `{other}`; the built-in preset is `paper` (or give ⟨definition⟩ FILE)"
            ))),
        }
    }

    fn in_building(&self, f: &FrameRecord) -> bool {
        let m = |want: &str, have: &str| want.is_empty() || have.is_empty() || want == have;
        m(&self.building.lab, &f.lab) && m(&self.building.part, &f.part)
    }

    /// Builds the sets from `frames`.
    ///
    /// # Errors
    /// A sequence the manifest does not hold (naming it and what the manifest has), or one found under
    /// two labs or parts (ambiguous).
    pub fn build(&self, frames: &[FrameRecord]) -> Result<Vec<Set>> {
        let mut built: Vec<Set> = Vec::new();
        for s in &self.sets {
            let mut picked: Vec<FrameRecord> = Vec::new();
            if !s.union.is_empty() {
                for u in &s.union {
                    let part = built
                        .iter()
                        .find(|b| &b.name == u)
                        .expect("checked at parse");
                    picked.extend(part.frames.iter().cloned());
                }
            }
            for seq in &s.sequences {
                let mut of_seq: Vec<&FrameRecord> = frames
                    .iter()
                    .filter(|f| &f.seq == seq && self.in_building(f))
                    .collect();
                if of_seq.is_empty() {
                    return Err(self.missing(seq, frames));
                }
                let places: std::collections::BTreeSet<(&str, &str)> = of_seq
                    .iter()
                    .map(|f| (f.lab.as_str(), f.part.as_str()))
                    .collect();
                if places.len() > 1 {
                    return Err(Error::invalid(format!(
                        "set `{}`: sequence {seq} is in the manifest more than once ({places:?}); set `building` to choose one",
                        s.name
                    )));
                }
                of_seq.sort_by_key(|f| (f.time_us, f.key.clone()));
                let step = s.every.unwrap_or(1);
                picked.extend(of_seq.into_iter().step_by(step).cloned());
            }
            if let Some(rooms) = &s.rooms {
                picked.retain(|f| rooms.contains(&f.room));
            }
            built.push(Set {
                name: s.name.clone(),
                frames: picked,
            });
        }
        Ok(built)
    }

    fn missing(&self, seq: &str, frames: &[FrameRecord]) -> Error {
        let mut have: Vec<String> = frames
            .iter()
            .map(|f| {
                [f.lab.as_str(), f.part.as_str(), f.seq.as_str()]
                    .iter()
                    .filter(|s| !s.is_empty())
                    .cloned()
                    .collect::<Vec<_>>()
                    .join("/")
            })
            .collect();
        have.sort();
        have.dedup();
        let want = [self.building.lab.as_str(), self.building.part.as_str(), seq]
            .iter()
            .filter(|s| !s.is_empty())
            .cloned()
            .collect::<Vec<_>>()
            .join("/");
        Error::invalid(format!(
            "definition `{}` needs sequence {want}, which the manifest does not hold (it has: {}); ingest it, or use a set definition without it",
            self.name,
            if have.is_empty() {
                "nothing".to_string()
            } else {
                have.join(", ")
            }
        ))
    }

    /// K_b over every frame of the building in `frames`: (distance, number of frames).
    pub fn k_b(&self, frames: &[FrameRecord]) -> (f64, usize) {
        let pts: Vec<[f64; 2]> = frames
            .iter()
            .filter(|f| self.in_building(f))
            .map(|f| [f.x, f.y])
            .collect();
        (crate::geom::max_distance(&pts), pts.len())
    }
}

/// Frames per room of a set.
pub fn rooms_of(frames: &[FrameRecord]) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for f in frames {
        *m.entry(f.room.clone()).or_insert(0) += 1;
    }
    m
}

impl Definition {
    /// Reads and checks a definition file.
    ///
    /// # Errors
    /// An unreadable file, or as [`Definition::parse`].
    pub fn load(path: &Path) -> Result<Definition> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Definition::parse(&text, path)
    }
}

/// Builds the sets of `def` from `manifests/frames.csv` and writes each as `out/NAME.csv` (the frames
/// columns plus `set`, image paths relative to `out`) and `out/sets.json`.
///
/// # Errors
/// A missing or bad frames manifest, a definition that does not fit it, a write failure.
pub fn write_sets(def: &Definition, manifests: &Path, out: &Path) -> Result<Summary> {
    let manifest_file = manifests.join("frames.csv");
    let frames = manifest::read_frames(&manifest_file).map_err(|e| {
        e.context(format!(
            "cannot read the frames manifest (run `coldforge ingest … --out {}` first)",
            manifests.display()
        ))
    })?;
    let built = def.build(&frames)?;
    crate::files::create_dir(out)?;
    // A rerun into the folder with another definition: the set files the last run wrote and this one
    // does not are removed, so the folder holds exactly the sets its sets.json lists.
    if let Ok(old) = crate::files::read_json::<serde_json::Value>(&out.join("sets.json")) {
        let now: Vec<String> = built.iter().map(|s| format!("{}.csv", s.name)).collect();
        for file in old["sets"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|s| s["file"].as_str())
        {
            let stale = out.join(file);
            let plain = std::path::Path::new(file).file_name() == Some(std::ffi::OsStr::new(file));
            if plain && file.ends_with(".csv") && !now.iter().any(|n| n == file) && stale.is_file()
            {
                std::fs::remove_file(&stale).map_err(|e| Error::io(&stale, e))?;
            }
        }
    }
    // The set manifests' image paths are relative to their own folder.
    let rebase = |f: &FrameRecord| manifest::rebase(f, manifests, out);
    let mut summaries = Vec::new();
    for set in &built {
        let file = format!("{}.csv", set.name);
        let rows: Vec<FrameRecord> = set.frames.iter().map(rebase).collect();
        manifest::write_frames(&out.join(&file), &rows, Some(&set.name))?;
        let mut sequences: Vec<String> = Vec::new();
        for f in &set.frames {
            if !sequences.contains(&f.seq) {
                sequences.push(f.seq.clone());
            }
        }
        summaries.push(SetSummary {
            name: set.name.clone(),
            file,
            count: set.frames.len(),
            rooms: rooms_of(&set.frames),
            sequences,
        });
    }
    let (k_b, k_b_frames) = def.k_b(&frames);
    let summary = Summary {
        definition: def.name.clone(),
        manifest: crate::ingest::manifest_path(&manifest_file, out),
        k_b,
        k_b_frames,
        sets: summaries,
    };
    crate::files::write_json(&out.join("sets.json"), &summary)?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cold::Condition;

    fn frames(seq: &str, n: usize) -> Vec<FrameRecord> {
        (0..n)
            .map(|i| FrameRecord {
                key: format!("{seq}-{i:05}").replace('_', "-"),
                lab: "cold-freiburg".into(),
                part: "part_a".into(),
                seq: seq.into(),
                condition: Condition::Cloudy,
                repeat: 1,
                file: format!("{seq}/{i}.jpeg"),
                time_us: (n - i) as i64, // reverse time order, to test sorting
                x: i as f64,
                y: 0.0,
                yaw: 0.0,
                room: if i % 2 == 0 { "CR-A" } else { "KT-A" }.into(),
                width: 640,
                height: 480,
            })
            .collect()
    }

    #[test]
    fn paper_preset_selects_and_samples_in_time_order() {
        let mut all = Vec::new();
        for (s, n) in [
            ("seq2_cloudy3", 12),
            ("seq2_night1", 3),
            ("seq2_sunny3", 4),
            ("seq2_cloudy2", 5),
            ("seq2_night2", 6),
            ("seq2_sunny2", 7),
        ] {
            all.extend(frames(s, n));
        }
        let def = Definition::preset("paper").unwrap();
        let sets = def.build(&all).unwrap();
        let counts: Vec<(&str, usize)> = sets
            .iter()
            .map(|s| (s.name.as_str(), s.frames.len()))
            .collect();
        assert_eq!(
            counts,
            [
                ("training1", 19),
                ("map", 3),
                ("test1_cloudy", 5),
                ("test2_night", 6),
                ("test3_sunny", 7),
                ("test4", 18)
            ]
        );
        // The map: every 5th in time order = the 1st, 6th and 11th earliest (time runs backwards in i).
        let xs: Vec<f64> = sets[1].frames.iter().map(|f| f.x).collect();
        assert_eq!(xs, [11.0, 6.0, 1.0]);
        assert_eq!(def.k_b(&all), (11.0, 37));
    }

    #[test]
    fn a_missing_sequence_is_named() {
        let err = Definition::preset("paper")
            .unwrap()
            .build(&frames("seq2_cloudy3", 3))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("cold-freiburg/part_a/seq2_night1")
                && err.contains("it has: cold-freiburg/part_a/seq2_cloudy3"),
            "{err}"
        );
    }

    #[test]
    fn definition_errors_point_at_the_problem() {
        let p = Path::new("d.json");
        let e = |t: &str| Definition::parse(t, p).unwrap_err().to_string();
        assert!(
            e(r#"{"name":"x","sets":[{"name":"a","sequences":["s"],"evry":2}]}"#)
                .contains("unknown field `evry`")
        );
        assert!(
            e(r#"{"name":"x","sets":[{"name":"A b","sequences":["s"]}]}"#).contains("set `A b`")
        );
        assert!(e(r#"{"name":"x","sets":[{"name":"a","union":["b"]}]}"#).contains("`b`"));
        assert!(e(r#"{"name":"x","sets":[{"name":"a"}]}"#).contains("`sequences` or `union`"));
        assert!(
            e(r#"{"name":"x","sets":[{"name":"a","sequences":["s"],"every":0}]}"#)
                .contains("at least 1")
        );
        assert!(e("{\n\"name\": 3}").starts_with("d.json:2:"));
        assert!(Definition::preset("nope").is_err());
    }

    #[test]
    fn renamed_folders_without_lab_match_the_building() {
        let mut f = frames("seq2_cloudy3", 2);
        for x in &mut f {
            x.lab.clear();
            x.part.clear();
        }
        let def = Definition::parse(r#"{"name":"x","building":{"lab":"cold-freiburg","part":"part_a"},"sets":[{"name":"a","sequences":["seq2_cloudy3"],"rooms":["KT-A"]}]}"#, Path::new("d")).unwrap();
        let sets = def.build(&f).unwrap();
        assert_eq!(sets[0].frames.len(), 1);
    }
}

//! `ingest`: COLD sequence folders → a frames manifest, a rooms manifest and a list of rejects.
//!
//! Every file under a sequence's `omni_cam/` ends up either as a frame or as a reject with its reason;
//! problems in `places.lst` and unreadable folders are rejects too. Nothing is dropped silently.

pub mod discover;
pub mod places;

use crate::cold::{FrameName, SequenceId};
use crate::manifest::FrameRecord;
use crate::progress::Progress;
use crate::{Error, Result};
use discover::FoundSequence;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// Something left out, and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Reject {
    /// The file or folder concerned (as written in the manifests: relative to their folder).
    pub file: String,
    /// What is wrong, and what to do.
    pub reason: String,
    /// Whether `file` is a file found in an `omni_cam/` folder (these, plus the frames, are every file found).
    #[serde(skip)]
    pub is_image_file: bool,
    /// Whether it is a file an operating system leaves in folders (`.DS_Store`, `Thumbs.db`): listed,
    /// and ignored — it does not fail `--strict`.
    #[serde(skip)]
    pub ignored: bool,
}

/// What ingest found in one sequence.
#[derive(Debug, Clone, Serialize)]
pub struct SequenceSummary {
    /// Lab, or empty.
    pub lab: String,
    /// Part, or empty.
    pub part: String,
    /// `seq2_cloudy3`.
    pub seq: String,
    /// The folder, as written in the manifests.
    pub dir: String,
    /// Frames written.
    pub frames: usize,
    /// Files of `omni_cam/` rejected.
    pub rejected: usize,
    /// Frames per room.
    pub rooms: BTreeMap<String, usize>,
}

/// The result of an ingest.
#[derive(Debug, Clone)]
pub struct Ingest {
    /// Frames, sorted by lab, part, sequence and time.
    pub frames: Vec<FrameRecord>,
    /// Everything left out.
    pub rejects: Vec<Reject>,
    /// Files found in `omni_cam/` folders (= frames + image-file rejects).
    pub files_found: usize,
    /// Per sequence.
    pub sequences: Vec<SequenceSummary>,
}

impl Ingest {
    /// What to warn of: each sequence that gave no frame (its rejects are in `out`'s rejects.csv).
    pub fn warnings(&self, out: &Path) -> Vec<String> {
        self.sequences
            .iter()
            .filter(|s| s.frames == 0)
            .map(|s| {
                format!(
                    "{} at {}: 0 frames ({} file(s) rejected; see {})",
                    s.seq,
                    s.dir,
                    s.rejected,
                    out.join("rejects.csv").display()
                )
            })
            .collect()
    }
}

/// The short lab and part names used in keys (`fr-a-…`).
pub fn key_prefix(lab: &str, part: &str) -> String {
    let lab = match lab {
        "cold-freiburg" => "fr",
        "cold-saarbruecken" => "sa",
        "cold-ljubljana" => "lj",
        _ => "",
    };
    let part = part.strip_prefix("part_").unwrap_or("");
    [lab, part]
        .iter()
        .filter(|s| !s.is_empty())
        .map(|s| format!("{s}-"))
        .collect()
}

/// The key of frame `index` (time order) of a sequence: `fr-a-seq2-cloudy3-01234`.
pub fn frame_key(lab: &str, part: &str, id: &SequenceId, index: usize) -> String {
    format!(
        "{}seq{}-{}{}-{index:05}",
        key_prefix(lab, part),
        id.path,
        id.condition,
        id.repeat
    )
}

/// Files that operating systems leave in folders; reported, never read as images.
fn is_junk(name: &str) -> bool {
    name.starts_with('.')
        || name.eq_ignore_ascii_case("thumbs.db")
        || name.eq_ignore_ascii_case("desktop.ini")
}

/// Reads a JPEG's size from its header without decoding it, and checks that its end-of-image marker
/// is there (a truncated file loses it).
///
/// # Errors
/// A reason, for the rejects list.
pub fn check_jpeg(path: &Path) -> std::result::Result<(u32, u32), crate::error::Reason> {
    let len = std::fs::metadata(path)
        .map_err(|e| format!("cannot read: {e}"))?
        .len();
    if len == 0 {
        return Err("zero-byte file".into());
    }
    let mut reader = image::ImageReader::open(path).map_err(|e| format!("cannot read: {e}"))?;
    reader.set_format(image::ImageFormat::Jpeg);
    let (w, h) = reader
        .into_dimensions()
        .map_err(|e| format!("not a readable JPEG: {e}"))?;
    let mut file = std::fs::File::open(path).map_err(|e| format!("cannot read: {e}"))?;
    let tail_len = len.min(64);
    file.seek(SeekFrom::End(-(tail_len as i64)))
        .map_err(|e| format!("cannot read: {e}"))?;
    let mut tail = vec![0u8; tail_len as usize];
    file.read_exact(&mut tail)
        .map_err(|e| format!("cannot read: {e}"))?;
    if !tail.windows(2).any(|w| w == [0xFF, 0xD9]) {
        return Err(
            "truncated JPEG: no end-of-image marker (FF D9) at its end; re-copy or re-extract it"
                .into(),
        );
    }
    Ok((w, h))
}

pub use crate::manifest::manifest_path;

struct Candidate<'a> {
    seq: &'a FoundSequence,
    path: PathBuf,
    name: String,
    parsed: FrameName,
}

/// Ingests every sequence under `roots` and writes the manifests into `out`: `rejects.csv` always, then
/// (unless `strict` and something was rejected) `frames.csv` and `rooms.csv`.
///
/// # Errors
/// A missing root, no sequence found, a reject under `strict` (naming the first five), a write failure.
pub fn ingest_into(
    roots: &[PathBuf],
    out: &Path,
    strict: bool,
    progress: &dyn Progress,
) -> Result<Ingest> {
    crate::files::create_dir(out)?;
    let result = ingest(roots, out, progress)?;
    crate::manifest::write_csv(
        &out.join("rejects.csv"),
        &["file", "reason"],
        result
            .rejects
            .iter()
            .map(|r| [r.file.as_str(), r.reason.as_str()]),
    )?;
    if result.sequences.is_empty() {
        return Err(Error::invalid(format!(
            "no COLD sequence found under {}: expected folders named like seq2_cloudy3 holding omni_cam/ (see rejects.csv for what was found)",
            roots
                .iter()
                .map(|r| r.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let failing: Vec<&Reject> = result.rejects.iter().filter(|r| !r.ignored).collect();
    if strict && !failing.is_empty() {
        let first: Vec<String> = failing
            .iter()
            .take(5)
            .map(|r| format!("  {}: {}", r.file, r.reason))
            .collect();
        return Err(Error::invalid(format!(
            "⟨strict⟩: {} reject(s), the first:\n{}\nall are in {}; no frames.csv was written",
            failing.len(),
            first.join("\n"),
            out.join("rejects.csv").display()
        )));
    }
    crate::manifest::write_frames(&out.join("frames.csv"), &result.frames, None)?;
    crate::manifest::write_csv(
        &out.join("rooms.csv"),
        &ROOM_COLUMNS,
        room_rows(&result.frames),
    )?;
    Ok(result)
}

/// The rejects found so far, with paths written relative to the manifests' folder.
struct Rejects<'a> {
    list: Vec<Reject>,
    manifest_dir: &'a Path,
}

impl Rejects<'_> {
    fn rel(&self, p: &Path) -> String {
        manifest_path(p, self.manifest_dir)
    }

    fn push(&mut self, file: &Path, reason: String, is_image_file: bool) {
        self.list.push(Reject {
            file: self.rel(file),
            reason,
            is_image_file,
            ignored: false,
        });
    }
}

fn omni_dir(seq: &FoundSequence) -> PathBuf {
    seq.dir.join("omni_cam")
}

/// Ingests every sequence under `roots`. Paths in the result are relative to `manifest_dir`.
///
/// # Errors
/// Only for a root that does not exist; everything else becomes a reject.
pub fn ingest(roots: &[PathBuf], manifest_dir: &Path, progress: &dyn Progress) -> Result<Ingest> {
    let mut rejects = Rejects {
        list: Vec::new(),
        manifest_dir,
    };
    let sequences = find_all_sequences(roots, &mut rejects)?;
    let (candidates, listed) = list_candidates(&sequences, &mut rejects);
    let files_found = candidates.len() + rejects.list.iter().filter(|r| r.is_image_file).count();

    // Headers, in parallel.
    progress.start("ingest", candidates.len() as u64);
    let headers: Vec<std::result::Result<(u32, u32), crate::error::Reason>> = candidates
        .par_iter()
        .map(|c| {
            let r = check_jpeg(&c.path);
            progress.advance(1);
            r
        })
        .collect();
    progress.finish();

    let mut frames = Vec::with_capacity(candidates.len());
    let mut summaries = Vec::new();
    for (seq, names) in sequences.iter().zip(&listed) {
        let summary = sequence_frames(seq, names, &candidates, &headers, &mut frames, &mut rejects);
        summaries.push(summary);
    }
    Ok(Ingest {
        frames,
        rejects: rejects.list,
        files_found,
        sequences: summaries,
    })
}

/// The sequences under every root, sorted by lab, part and sequence. Copies of one sequence — the same
/// sequence id under the same lab and part, or under any layout when their `omni_cam/` folders share an
/// image name (a name is a time to the microsecond and a pose) — are ingested once: the most complete copy
/// (a readable places.lst first, then the most images) is taken, and every other copy's files are
/// rejected naming the one taken.
fn find_all_sequences(roots: &[PathBuf], rejects: &mut Rejects) -> Result<Vec<FoundSequence>> {
    let mut found_all: Vec<FoundSequence> = Vec::new();
    for root in roots {
        if !root.exists() {
            return Err(Error::file_not_found(
                root,
                format!(
                    "{}: no such folder; give the folder that holds the COLD sequences",
                    root.display()
                ),
            ));
        }
        let (found, problems) = discover::find_sequences(root);
        for p in problems {
            rejects.push(&p.path, p.reason, false);
        }
        found_all.extend(found);
    }
    let names: Vec<std::collections::HashSet<std::ffi::OsString>> = found_all
        .iter()
        .map(|f| {
            list_dir(&omni_dir(f))
                .unwrap_or_default()
                .into_iter()
                .filter_map(|p| p.file_name().map(|n| n.to_os_string()))
                .filter(|n| FrameName::parse(&n.to_string_lossy()).is_ok())
                .collect()
        })
        .collect();
    let copies = |a: usize, b: usize| {
        let (x, y) = (&found_all[a], &found_all[b]);
        x.id == y.id && ((x.lab == y.lab && x.part == y.part) || !names[a].is_disjoint(&names[b]))
    };
    // How complete a copy is: a readable places.lst, then its images.
    let completeness = |i: usize| {
        let places = found_all[i].dir.join("localization").join("places.lst");
        (std::fs::read(places).is_ok(), names[i].len())
    };
    let mut taken = vec![true; found_all.len()];
    for a in 0..found_all.len() {
        for b in a + 1..found_all.len() {
            if !(taken[a] && taken[b] && copies(a, b)) {
                continue;
            }
            // The earlier one wins a tie, so the choice follows the order of the roots given.
            let (keep, drop) = if completeness(b) > completeness(a) {
                (b, a)
            } else {
                (a, b)
            };
            taken[drop] = false;
            let (has_places, images) = completeness(keep);
            let reason = format!(
                "a copy of the sequence at {} ({}, {images} images), which is ingested instead of this copy ({})",
                rejects.rel(&found_all[keep].dir),
                if has_places {
                    "with places.lst"
                } else {
                    "without places.lst"
                },
                match completeness(drop) {
                    (true, n) => format!("with places.lst, {n} images"),
                    (false, n) => format!("without places.lst, {n} images"),
                }
            );
            rejects.push(&found_all[drop].dir, reason.clone(), false);
            for file in list_dir(&omni_dir(&found_all[drop])).unwrap_or_default() {
                rejects.push(&file, reason.clone(), true);
            }
        }
    }
    let mut sequences: Vec<FoundSequence> = found_all
        .into_iter()
        .zip(taken)
        .filter_map(|(f, t)| t.then_some(f))
        .collect();
    sequences.sort_by(|a, b| (&a.lab, &a.part, a.id).cmp(&(&b.lab, &b.part, b.id)));
    Ok(sequences)
}

/// Every file of every `omni_cam/` whose name parses (the rest are rejects), and per sequence the names
/// of every file its `omni_cam/` lists.
fn list_candidates<'a>(
    sequences: &'a [FoundSequence],
    rejects: &mut Rejects,
) -> (Vec<Candidate<'a>>, Vec<Vec<String>>) {
    let mut candidates: Vec<Candidate> = Vec::new();
    let mut listed = Vec::with_capacity(sequences.len());
    for seq in sequences {
        let omni = omni_dir(seq);
        let files = match list_dir(&omni) {
            Ok(f) => f,
            Err(e) => {
                rejects.push(&omni, format!("cannot read: {e}"), false);
                listed.push(Vec::new());
                continue;
            }
        };
        let name_of = |p: &Path| {
            p.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default()
        };
        listed.push(files.iter().map(|p| name_of(p)).collect());
        for path in files {
            let name = name_of(&path);
            if !path.is_dir() && is_junk(&name) {
                rejects.push(
                    &path,
                    "junk file left by the operating system; ignored".into(),
                    true,
                );
                if let Some(last) = rejects.list.last_mut() {
                    last.ignored = true;
                }
                continue;
            }
            let reason = if path.is_dir() {
                Some("a folder inside omni_cam/ (expected only images)".to_string())
            } else {
                None
            };
            if let Some(reason) = reason {
                rejects.push(&path, reason, true);
                continue;
            }
            match FrameName::parse(&name) {
                Ok(parsed) => candidates.push(Candidate {
                    seq,
                    path,
                    name,
                    parsed,
                }),
                Err(_) if name.to_ascii_lowercase().ends_with(".jpg") => rejects.push(
                    &path,
                    "a `.jpg` name: COLD names its frames `.jpeg`, and places.lst names them so; rename it back to `.jpeg` (calibrate and unwrap read any JPEG given by path)".into(),
                    true,
                ),
                Err(e) => rejects.push(&path, format!("file name does not parse: {e}"), true),
            }
        }
    }
    (candidates, listed)
}

/// A sequence's `localization/places.lst`, or None (a reject says why) when it cannot be read as text.
fn read_places(seq: &FoundSequence, rejects: &mut Rejects) -> (PathBuf, Option<places::Places>) {
    let path = seq.dir.join("localization").join("places.lst");
    let places = match std::fs::read(&path) {
        Ok(bytes) => match String::from_utf8(bytes) {
            Ok(text) => Some(places::parse(&text)),
            Err(e) => {
                rejects.push(
                    &path,
                    format!(
                        "not UTF-8 text (byte {}); re-export it as text",
                        e.utf8_error().valid_up_to()
                    ),
                    false,
                );
                None
            }
        },
        Err(e) => {
            rejects.push(&path, format!("cannot read the room labels: {e}"), false);
            None
        }
    };
    (path, places)
}

/// The room label places.lst gives a frame, or why there is none.
fn label_of(
    places: Option<&places::Places>,
    name: &str,
) -> std::result::Result<String, crate::error::Reason> {
    let Some(p) = places else {
        return Err("no usable localization/places.lst, so no room label".into());
    };
    match (p.labels.get(name), p.conflicting.get(name)) {
        (Some((label, _)), _) => Ok(label.clone()),
        (None, Some(lines)) => Err(format!(
            "places.lst gives it different labels on lines {lines:?}; fix the file"
        )
        .into()),
        (None, None) => Err(
            match p.problems.iter().find(|x| x.file.as_deref() == Some(name)) {
                Some(x) => format!("its places.lst line is unusable (line {})", x.line).into(),
                None => "not listed in localization/places.lst, so no room label".into(),
            },
        ),
    }
}

/// One sequence's frames, indexed by time and labelled from its places.lst (into `frames`); its problems
/// into `rejects`. `names` are the files its `omni_cam/` lists.
fn sequence_frames(
    seq: &FoundSequence,
    names: &[String],
    candidates: &[Candidate],
    headers: &[std::result::Result<(u32, u32), crate::error::Reason>],
    frames: &mut Vec<FrameRecord>,
    rejects: &mut Rejects,
) -> SequenceSummary {
    let mut idx: Vec<usize> = (0..candidates.len())
        .filter(|&i| std::ptr::eq(candidates[i].seq, seq))
        .collect();
    idx.sort_by_key(|&i| (candidates[i].parsed.time_us, candidates[i].name.clone()));
    let (places_path, places) = read_places(seq, rejects);
    let mut summary = SequenceSummary {
        lab: seq.lab.clone(),
        part: seq.part.clone(),
        seq: seq.id.to_string(),
        dir: rejects.rel(&seq.dir),
        frames: 0,
        rejected: 0,
        rooms: BTreeMap::new(),
    };
    if let Some(p) = &places {
        for problem in &p.problems {
            rejects.push(&places_path, problem.reason.clone(), false);
        }
        let present: HashMap<&str, ()> = idx
            .iter()
            .map(|&i| (candidates[i].name.as_str(), ()))
            .collect();
        let mut listed: Vec<(&String, &(String, usize))> = p.labels.iter().collect();
        listed.sort_by_key(|(_, (_, line))| *line);
        for (file, (_, line)) in listed {
            if !present.contains_key(file.as_str()) && !names.contains(file) {
                rejects.push(
                    &places_path,
                    format!("places.lst line {line} names {file}, but omni_cam/ has no such image"),
                    false,
                );
            }
        }
    }
    for (index, &i) in idx.iter().enumerate() {
        let c = &candidates[i];
        let room = match headers[i]
            .clone()
            .and_then(|d| label_of(places.as_ref(), &c.name).map(|room| (d, room)))
        {
            Ok(found) => found,
            Err(reason) => {
                rejects.push(&c.path, reason.into(), true);
                summary.rejected += 1;
                continue;
            }
        };
        let ((width, height), room) = room;
        *summary.rooms.entry(room.clone()).or_insert(0) += 1;
        summary.frames += 1;
        frames.push(FrameRecord {
            key: frame_key(&seq.lab, &seq.part, &seq.id, index),
            lab: seq.lab.clone(),
            part: seq.part.clone(),
            seq: seq.id.to_string(),
            condition: seq.id.condition,
            repeat: seq.id.repeat,
            file: rejects.rel(&c.path),
            time_us: c.parsed.time_us,
            x: c.parsed.x,
            y: c.parsed.y,
            yaw: c.parsed.yaw,
            room,
            width,
            height,
        });
    }
    summary
}

fn list_dir(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)?
        .map(|e| e.map(|e| e.path()))
        .collect::<std::io::Result<_>>()?;
    v.sort();
    Ok(v)
}

/// The columns of the rooms manifest.
pub const ROOM_COLUMNS: [&str; 12] = [
    "lab",
    "part",
    "seq",
    "room",
    "count",
    "x_min",
    "x_max",
    "y_min",
    "y_max",
    "x_centroid",
    "y_centroid",
    "max_distance_m",
];

/// Per (lab, part, sequence, room): the count, the bounds, the centroid and the largest distance
/// between two of its frames — rows of `rooms.csv`, in [`ROOM_COLUMNS`] order.
pub fn room_rows(frames: &[FrameRecord]) -> Vec<[String; 12]> {
    let mut groups: BTreeMap<(&str, &str, &str, &str), Vec<[f64; 2]>> = BTreeMap::new();
    for f in frames {
        groups
            .entry((&f.lab, &f.part, &f.seq, &f.room))
            .or_default()
            .push([f.x, f.y]);
    }
    groups
        .into_iter()
        .map(|((lab, part, seq, room), pts)| {
            let n = pts.len() as f64;
            let fold = |k: usize, init: f64, f: fn(f64, f64) -> f64| {
                pts.iter().map(|p| p[k]).fold(init, f)
            };
            let (cx, cy) = (
                pts.iter().map(|p| p[0]).sum::<f64>() / n,
                pts.iter().map(|p| p[1]).sum::<f64>() / n,
            );
            [
                lab.to_string(),
                part.to_string(),
                seq.to_string(),
                room.to_string(),
                pts.len().to_string(),
                fold(0, f64::INFINITY, f64::min).to_string(),
                fold(0, f64::NEG_INFINITY, f64::max).to_string(),
                fold(1, f64::INFINITY, f64::min).to_string(),
                fold(1, f64::NEG_INFINITY, f64::max).to_string(),
                format!("{cx:.6}"),
                format!("{cy:.6}"),
                format!("{:.6}", crate::geom::max_distance(&pts)),
            ]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cold::Condition;

    #[test]
    fn a_sequence_without_frames_is_warned_of_naming_its_rejects() {
        let summary = |seq: &str, frames| SequenceSummary {
            lab: "cold-freiburg".into(),
            part: "part_a".into(),
            seq: seq.into(),
            dir: format!("b/{seq}"),
            frames,
            rejected: 3,
            rooms: BTreeMap::new(),
        };
        let result = Ingest {
            frames: Vec::new(),
            rejects: Vec::new(),
            files_found: 3,
            sequences: vec![summary("seq2_cloudy3", 5), summary("seq2_night1", 0)],
        };
        let warnings = result.warnings(Path::new("m"));
        assert_eq!(
            warnings,
            ["seq2_night1 at b/seq2_night1: 0 frames (3 file(s) rejected; see m/rejects.csv)"]
        );
    }

    #[test]
    fn keys_follow_the_format() {
        let id = SequenceId::new(2, Condition::Cloudy, 3);
        assert_eq!(
            frame_key("cold-freiburg", "part_a", &id, 1234),
            "fr-a-seq2-cloudy3-01234"
        );
        assert_eq!(frame_key("", "", &id, 7), "seq2-cloudy3-00007");
        assert_eq!(
            frame_key("cold-ljubljana", "", &id, 123_456),
            "lj-seq2-cloudy3-123456"
        );
        assert!(crate::manifest::is_valid_key(&frame_key(
            "cold-saarbruecken",
            "part_b",
            &id,
            0
        )));
    }

    #[test]
    fn jpeg_checks() {
        let d = tempfile::tempdir().unwrap();
        let good = d.path().join("g.jpeg");
        let img = image::RgbImage::from_fn(200, 150, |x, y| {
            image::Rgb([
                (x * 7 % 256) as u8,
                (y * 13 % 256) as u8,
                ((x ^ y) % 256) as u8,
            ])
        });
        std::fs::write(
            &good,
            crate::image_io::encode_jpeg_portable(&img, 90).unwrap(),
        )
        .unwrap();
        assert_eq!(check_jpeg(&good), Ok((200, 150)));
        let bytes = std::fs::read(&good).unwrap();
        let cut = d.path().join("c.jpeg");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        assert!(check_jpeg(&cut).unwrap_err().contains("truncated"));
        let empty = d.path().join("e.jpeg");
        std::fs::write(&empty, b"").unwrap();
        assert_eq!(check_jpeg(&empty), Err("zero-byte file".into()));
        let text = d.path().join("t.jpeg");
        std::fs::write(&text, b"hello, not a jpeg").unwrap();
        assert!(
            check_jpeg(&text)
                .unwrap_err()
                .contains("not a readable JPEG")
        );
    }
}

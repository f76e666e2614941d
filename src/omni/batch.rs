//! Unwrapping many omni images into panorama files (`coldforge unwrap`): from a frames or set manifest
//! (writing `panoramas.csv`, the manifest's rows with a `panorama` column) or from image paths. The
//! sampling map is built once and applied to every image in parallel; images that fail are listed in
//! `rejects.csv`.

use super::calibration::Calibration;
use super::frames::FrameUnwrapper;
use super::unwrap::{Filter, apply_masks, unwrap};
use crate::manifest::{self, FrameRecord};
use crate::progress::Progress;
use crate::{Error, Result};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// What to unwrap.
#[derive(Debug, Clone)]
pub enum Inputs {
    /// The frames of a frames or set manifest, written as `KEY.png`, with `panoramas.csv`.
    Manifest(PathBuf),
    /// Image files, each written as `STEM.png`.
    Images(Vec<PathBuf>),
}

/// How to unwrap, and where to.
#[derive(Debug, Clone)]
pub struct Options {
    /// The images.
    pub inputs: Inputs,
    /// The calibration, at the panorama size wanted.
    pub calib: Calibration,
    /// Where the calibration came from (for errors).
    pub calib_path: PathBuf,
    /// The sampling filter.
    pub filter: Filter,
    /// Paint the calibration's mask rectangles black.
    pub apply_masks: bool,
    /// Rewrite panoramas that exist.
    pub force: bool,
    /// Output folder.
    pub out: PathBuf,
}

/// What a run did.
#[derive(Debug, Clone, Serialize)]
pub struct UnwrapReport {
    /// Panoramas written now.
    pub written: usize,
    /// Panoramas already there (kept).
    pub skipped: usize,
    /// Images that could not be unwrapped (listed in `rejects.csv`).
    pub failed: usize,
    /// The first failure: the image and why.
    #[serde(skip)]
    pub first_failure: Option<(PathBuf, String)>,
}

struct Job {
    source: PathBuf,
    target: PathBuf,
}

/// What a panorama's pixels depend on besides its omni image: recorded in `unwrap.json` and in a shard
/// folder's `materialize.json` ([`crate::dataset::Config`]), and checked whenever a run reuses either.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Unwrapping {
    /// [`Calibration::digest`] of the calibration as used (at the panorama size).
    pub calibration_sha256: String,
    /// The sampling filter.
    pub filter: Filter,
    /// Panorama height, width.
    pub size: [u32; 2],
    /// Whether the calibration's mask rectangles were painted black.
    pub masks: bool,
}

impl Unwrapping {
    /// The unwrapping of `calib` (at its panorama size) with `filter`, masks painted or not.
    pub fn of(calib: &Calibration, filter: Filter, masks: bool) -> Unwrapping {
        Unwrapping {
            calibration_sha256: calib.digest(masks),
            filter,
            size: [calib.height, calib.width],
            masks,
        }
    }

    /// What differs between `self` (recorded) and `other` (this run's), a phrase per setting.
    pub fn differences(&self, other: &Unwrapping) -> Vec<String> {
        let mut out = Vec::new();
        if self.calibration_sha256 != other.calibration_sha256 {
            out.push(format!(
                "calibration: sha256 {} there, {} in this run (another calibration, or another panorama size)",
                short(&self.calibration_sha256),
                short(&other.calibration_sha256)
            ));
        }
        if self.filter != other.filter {
            out.push(format!(
                "filter: {:?} there, {:?} in this run",
                self.filter, other.filter
            ));
        }
        if self.size != other.size {
            out.push(format!(
                "size: {}×{} there, {}×{} in this run",
                self.size[0], self.size[1], other.size[0], other.size[1]
            ));
        }
        if self.masks != other.masks {
            out.push(format!(
                "masks painted: {} there, {} in this run",
                self.masks, other.masks
            ));
        }
        out
    }
}

/// The first 12 hex digits of a digest, for messages.
pub fn short(digest: &str) -> &str {
    digest.get(..12).unwrap_or(digest)
}

/// `unwrap.json` (`schemas/unwrap.schema.json`): what a panorama folder was made from and how.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// [`crate::formats::UNWRAP`].
    pub format: String,
    /// The frames or set manifest that was unwrapped, as given (None: image paths were given).
    pub manifest: Option<PathBuf>,
    /// The calibration file, as given.
    pub calibration: PathBuf,
    /// [`Unwrapping::calibration_sha256`].
    pub calibration_sha256: String,
    /// The sampling filter.
    pub filter: Filter,
    /// Panorama height, width.
    pub size: [u32; 2],
    /// Whether the calibration's mask rectangles were painted black.
    pub masks: bool,
    /// The building's K_b (m) from the sets.json beside the manifest.
    pub k_b: Option<f64>,
    /// Where K_b came from.
    pub k_b_origin: Option<String>,
}

impl Provenance {
    /// How the panoramas were made.
    pub fn unwrapping(&self) -> Unwrapping {
        Unwrapping {
            calibration_sha256: self.calibration_sha256.clone(),
            filter: self.filter,
            size: self.size,
            masks: self.masks,
        }
    }
}

/// The provenance `unwrap.json` of the panorama folder beside `manifest`, when there is one.
///
/// # Errors
/// An unreadable `unwrap.json`, or one of an older format (which recorded no calibration checksum).
pub fn provenance_beside(manifest: &Path) -> Result<Option<Provenance>> {
    let path = manifest
        .parent()
        .unwrap_or(Path::new("."))
        .join("unwrap.json");
    if !path.is_file() {
        return Ok(None);
    }
    read_provenance(&path).map(Some)
}

fn read_provenance(path: &Path) -> Result<Provenance> {
    let v: serde_json::Value = crate::files::read_json(path)?;
    let found = v["format"].as_str().unwrap_or("(none)");
    if found != crate::formats::UNWRAP {
        return Err(Error::unsupported(
            Some(path),
            format!(
                "format `{found}`, but this coldforge reads `{}`: written by an older coldforge, it records no calibration checksum; rewrite the panoramas with `coldforge unwrap --force`",
                crate::formats::UNWRAP
            ),
        ));
    }
    serde_json::from_value(v).map_err(|e| Error::format(path, None, e.to_string()))
}

/// Refuses to reuse `out` when its panoramas were made otherwise than this run would make them: the
/// recorded unwrapping must be this run's, and every panorama kept must have this run's size. Two inputs
/// that would be written to one file are refused too.
fn check_reuse(o: &Options, jobs: &[Job], wanted: &Unwrapping) -> Result<()> {
    let mut targets: std::collections::HashMap<&Path, &Path> = std::collections::HashMap::new();
    for job in jobs {
        if let Some(first) = targets.insert(&job.target, &job.source) {
            return Err(Error::invalid(format!(
                "{} and {} would both be written to {}: unwrap them into separate folders (or rename one)",
                first.display(),
                job.source.display(),
                job.target.display()
            )));
        }
    }
    if o.force {
        return Ok(());
    }
    let recorded = o.out.join("unwrap.json");
    if recorded.is_file() {
        let there = read_provenance(&recorded)?;
        let differences = there.unwrapping().differences(wanted);
        if !differences.is_empty() {
            return Err(Error::invalid(format!(
                "{} holds panoramas made otherwise: {}; use another ⟨out⟩, or ⟨force⟩ to rewrite them",
                o.out.display(),
                differences.join("; ")
            )));
        }
    }
    // Without a record (an older folder, files put there by hand) each kept file is checked by size.
    for job in jobs.iter().filter(|j| j.target.exists()) {
        let (w, h) = image::image_dimensions(&job.target).map_err(|e| {
            Error::image(
                &job.target,
                format!("cannot be read to be kept ({e}); remove it, or give ⟨force⟩"),
            )
        })?;
        if [h, w] != wanted.size {
            return Err(Error::image(
                &job.target,
                format!(
                    "is {h}×{w}, but this run makes {}×{} panoramas: use another ⟨out⟩, or ⟨force⟩ to rewrite them",
                    wanted.size[0], wanted.size[1]
                ),
            ));
        }
    }
    Ok(())
}

/// Unwraps the images and writes `panoramas.csv` (for a manifest) and `rejects.csv` (when some failed).
/// A failed image does not stop the others: the report says how many failed and the first.
///
/// # Errors
/// No images, an unreadable manifest or first image, a calibration that does not fit the images, a write
/// failure of a manifest.
pub fn unwrap_all(o: &Options, progress: &dyn Progress) -> Result<UnwrapReport> {
    crate::files::create_dir(&o.out)?;
    let (frames, jobs) = match &o.inputs {
        Inputs::Manifest(csv) => {
            let dir = csv.parent().unwrap_or(Path::new("."));
            let (frames, extra) = manifest::read_frames_with(csv, &["set"])?;
            let jobs = frames
                .iter()
                .map(|f| Job {
                    source: manifest::resolve(&f.file, dir),
                    target: o.out.join(format!("{}.png", f.key)),
                })
                .collect::<Vec<_>>();
            let rebased: Vec<FrameRecord> = frames
                .iter()
                .map(|f| manifest::rebase(f, dir, &o.out))
                .collect();
            (Some((rebased, extra)), jobs)
        }
        Inputs::Images(images) => {
            let jobs = images
                .iter()
                .map(|p| {
                    let stem = p
                        .file_stem()
                        .map(|s| s.to_string_lossy().into_owned())
                        .unwrap_or_else(|| "image".into());
                    Job {
                        source: p.clone(),
                        target: o.out.join(format!("{stem}.png")),
                    }
                })
                .collect();
            (None, jobs)
        }
    };
    if jobs.is_empty() {
        return Err(Error::invalid(
            "nothing to unwrap: the manifest has no rows",
        ));
    }
    let wanted = Unwrapping::of(&o.calib, o.filter, o.apply_masks);
    check_reuse(o, &jobs, &wanted)?;
    // The map is built for the first image's size; every image must share it.
    let unwrapper = FrameUnwrapper::new(o.calib.clone(), o.filter);
    unwrapper
        .prepare(&jobs[0].source)
        .map_err(|e| e.context(format!("calibration {}", o.calib_path.display())))?;

    progress.start("unwrap", jobs.len() as u64);
    let outcomes: Vec<std::result::Result<bool, crate::error::Reason>> = jobs
        .par_iter()
        .map(|job| {
            let r = unwrap_one(job, &unwrapper, o);
            progress.advance(1);
            r
        })
        .collect();
    progress.finish();

    let failures: Vec<(usize, &crate::error::Reason)> = outcomes
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.as_ref().err().map(|e| (i, e)))
        .collect();
    let skipped = outcomes.iter().filter(|r| matches!(r, Ok(false))).count();
    if let Some((rows, extra)) = &frames {
        write_panorama_manifest(&o.out, rows, extra, &outcomes)?;
    }
    let manifest = match &o.inputs {
        Inputs::Manifest(csv) => Some(csv.as_path()),
        Inputs::Images(_) => None,
    };
    write_provenance(o, manifest, wanted)?;
    if !failures.is_empty() {
        manifest::write_csv(
            &o.out.join("rejects.csv"),
            &["file", "reason"],
            failures
                .iter()
                // Relative to rejects.csv's folder, as ingest writes its rejects.
                .map(|(i, e)| {
                    [
                        manifest::manifest_path(&jobs[*i].source, &o.out),
                        e.to_string(),
                    ]
                }),
        )?;
    }
    Ok(UnwrapReport {
        written: jobs.len() - skipped - failures.len(),
        skipped,
        failed: failures.len(),
        first_failure: failures
            .first()
            .map(|(i, e)| (jobs[*i].source.clone(), e.to_string())),
    })
}

/// `panoramas.csv`: the rows whose image was unwrapped (now or before), with their `set` where the
/// manifest had one, and `panorama`.
fn write_panorama_manifest(
    out: &Path,
    rows: &[FrameRecord],
    extra: &[Vec<String>],
    outcomes: &[std::result::Result<bool, crate::error::Reason>],
) -> Result<()> {
    let ok: Vec<usize> = (0..rows.len()).filter(|&i| outcomes[i].is_ok()).collect();
    let kept: Vec<FrameRecord> = ok.iter().map(|&i| rows[i].clone()).collect();
    let has_set = extra.iter().any(|e| !e[0].is_empty());
    let columns: &[&str] = if has_set {
        &["set", "panorama"]
    } else {
        &["panorama"]
    };
    manifest::write_frames_extra(&out.join("panoramas.csv"), &kept, columns, |k| {
        let i = ok[k];
        let pano = format!("{}.png", rows[i].key);
        if has_set {
            vec![extra[i][0].clone(), pano]
        } else {
            vec![pano]
        }
    })
}

/// `unwrap.json` (`schemas/unwrap.schema.json`): how the panoramas were made, and (from a manifest) the
/// building's K_b carried from the sets.json beside it, so that `pairs` and `train` given `panoramas.csv`
/// use the building's K_b ([`crate::sets::kb`]).
fn write_provenance(o: &Options, manifest: Option<&Path>, unwrapping: Unwrapping) -> Result<()> {
    let kb = match manifest {
        Some(m) => crate::sets::kb::recorded(m)?,
        None => None,
    };
    crate::files::write_json(
        &o.out.join("unwrap.json"),
        &Provenance {
            format: crate::formats::UNWRAP.into(),
            manifest: manifest.map(Path::to_path_buf),
            calibration: o.calib_path.clone(),
            calibration_sha256: unwrapping.calibration_sha256,
            filter: unwrapping.filter,
            size: unwrapping.size,
            masks: unwrapping.masks,
            k_b: kb.as_ref().map(|k| k.metres),
            k_b_origin: kb.map(|k| k.origin),
        },
    )
}

/// Unwraps one image; Ok(false) when it was already there. The error is the reason rejects.csv gives.
fn unwrap_one(
    job: &Job,
    unwrapper: &FrameUnwrapper,
    o: &Options,
) -> std::result::Result<bool, crate::error::Reason> {
    if !o.force && job.target.exists() {
        return Ok(false);
    }
    let src = crate::image_io::open_rgb(&job.source)?;
    // The map was built for the first image (`unwrap_all`), so the only failure left is another size.
    let map = unwrapper
        .map_for(src.width(), src.height(), &job.source)
        .map_err(|_| {
            let (w, h) = unwrapper.source_dimensions().unwrap_or_default();
            format!(
                "is {}×{}, but the others (and the map) are {w}×{h}",
                src.width(),
                src.height()
            )
        })?;
    let mut pano = unwrap(&src, map);
    if o.apply_masks {
        apply_masks(&mut pano, &o.calib);
    }
    crate::image_io::save_by_extension(&pano, &job.target).map_err(|e| e.to_string())?;
    Ok(true)
}

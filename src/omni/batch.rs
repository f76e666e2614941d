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
pub struct Report {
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

/// Unwraps the images and writes `panoramas.csv` (for a manifest) and `rejects.csv` (when some failed).
/// A failed image does not stop the others: the report says how many failed and the first.
///
/// # Errors
/// No images, an unreadable manifest or first image, a calibration that does not fit the images, a write
/// failure of a manifest.
pub fn unwrap_all(o: &Options, progress: &dyn Progress) -> Result<Report> {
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
    // The map is built for the first image's size; every image must share it.
    let unwrapper = FrameUnwrapper::new(o.calib.clone(), o.filter);
    unwrapper
        .prepare(&jobs[0].source)
        .map_err(|e| e.context(format!("calibration {}", o.calib_path.display())))?;

    progress.start("unwrap", jobs.len() as u64);
    let outcomes: Vec<std::result::Result<bool, String>> = jobs
        .par_iter()
        .map(|job| {
            let r = unwrap_one(job, &unwrapper, o);
            progress.advance(1);
            r
        })
        .collect();
    progress.finish();

    let failures: Vec<(usize, &String)> = outcomes
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.as_ref().err().map(|e| (i, e)))
        .collect();
    let skipped = outcomes.iter().filter(|r| matches!(r, Ok(false))).count();
    if let (Some((rows, extra)), Inputs::Manifest(csv)) = (&frames, &o.inputs) {
        write_panorama_manifest(&o.out, rows, extra, &outcomes)?;
        write_provenance(o, csv)?;
    }
    if !failures.is_empty() {
        manifest::write_csv(
            &o.out.join("rejects.csv"),
            &["file", "reason"],
            failures
                .iter()
                .map(|(i, e)| [jobs[*i].source.display().to_string(), e.to_string()]),
        )?;
    }
    Ok(Report {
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
    outcomes: &[std::result::Result<bool, String>],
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

/// `unwrap.json` beside `panoramas.csv` (`schemas/unwrap.schema.json`): where the panoramas came from, and
/// the building's K_b carried from the sets.json beside the manifest, so that `pairs` and `train` given
/// `panoramas.csv` use the building's K_b ([`crate::sets::kb`]).
fn write_provenance(o: &Options, manifest: &Path) -> Result<()> {
    let kb = crate::sets::kb::recorded(manifest)?;
    crate::files::write_json(
        &o.out.join("unwrap.json"),
        &serde_json::json!({
            "format": crate::formats::UNWRAP,
            "manifest": manifest,
            "calibration": o.calib_path,
            "filter": o.filter,
            "size": [o.calib.height, o.calib.width],
            "k_b": kb.as_ref().map(|k| k.metres),
            "k_b_origin": kb.map(|k| k.origin),
        }),
    )
}

/// Unwraps one image; Ok(false) when it was already there. The error is the reason rejects.csv gives.
fn unwrap_one(
    job: &Job,
    unwrapper: &FrameUnwrapper,
    o: &Options,
) -> std::result::Result<bool, String> {
    if !o.force && job.target.exists() {
        return Ok(false);
    }
    let src = image::open(&job.source)
        .map_err(|e| format!("cannot decode: {e}"))?
        .to_rgb8();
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

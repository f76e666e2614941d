//! `coldforge unwrap`: omni images → panoramas (PNG), with a panorama manifest.

use crate::cli::GlobalArgs;
use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use coldforge::manifest::{self, FrameRecord};
use coldforge::omni::{Calibration, Filter, UnwrapMap, unwrap};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Unwrap omni images into panoramas with a calibration (from `coldforge calibrate`, or the `camera` of a
/// synth.json). From a manifest (frames or set CSV) it writes DIR/<key>.png and DIR/panoramas.csv — the
/// manifest's columns plus `panorama`; from image paths it writes DIR/<name>.png. The sampling map is
/// computed once and applied to every image in parallel. Existing panoramas are kept unless --force.
#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  coldforge unwrap --manifest sets/map.csv --calib calib.json --out panoramas\n  coldforge unwrap --calib calib.json --out p --filter area frame1.jpeg frame2.jpeg"
)]
pub struct UnwrapArgs {
    /// A frames or set manifest whose images to unwrap.
    #[arg(long, value_name = "CSV", conflicts_with = "images")]
    pub manifest: Option<PathBuf>,
    /// Images to unwrap (instead of --manifest).
    #[arg(value_name = "IMAGE")]
    pub images: Vec<PathBuf>,
    /// The calibration.
    #[arg(long, value_name = "FILE")]
    pub calib: PathBuf,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Panorama size, overriding the calibration's.
    #[arg(long, value_name = "HxW")]
    pub size: Option<String>,
    /// Sampling filter.
    #[arg(long, value_enum, default_value_t = FilterArg::Bilinear)]
    pub filter: FilterArg,
    /// Paint the calibration's mask rectangles (the robot's body) black.
    #[arg(long)]
    pub apply_masks: bool,
    /// Rewrite panoramas that already exist.
    #[arg(long)]
    pub force: bool,
}

/// The sampling filter.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FilterArg {
    /// Bilinear interpolation at each pixel's centre.
    Bilinear,
    /// Area-averaged supersampling over each pixel's footprint (no aliasing on the outer ring).
    Area,
}

struct Job {
    source: PathBuf,
    target: PathBuf,
}

/// Runs `unwrap`.
pub fn run(args: &UnwrapArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let mut calib = Calibration::load(&args.calib)?;
    if let Some(size) = &args.size {
        let (h, w) = super::parse_size(size)?;
        calib = calib.resized(h, w);
    }
    let filter = match args.filter {
        FilterArg::Bilinear => Filter::Bilinear,
        FilterArg::Area => Filter::Area,
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;

    let (frames, jobs) = match &args.manifest {
        Some(csv) => {
            let dir = csv.parent().unwrap_or(Path::new("."));
            let (frames, extra) = manifest::read_frames_with(csv, &["set"])?;
            let jobs = frames
                .iter()
                .map(|f| Job {
                    source: manifest::resolve(&f.file, dir),
                    target: args.out.join(format!("{}.png", f.key)),
                })
                .collect::<Vec<_>>();
            let rebased: Vec<FrameRecord> = frames
                .iter()
                .map(|f| manifest::rebase(f, dir, &args.out))
                .collect();
            (Some((rebased, extra)), jobs)
        }
        None if args.images.is_empty() => bail!("give --manifest CSV or image paths"),
        None => {
            let jobs = args
                .images
                .iter()
                .map(|p| {
                    let stem = p
                        .file_stem()
                        .map(|s| s.to_string_lossy().into_owned())
                        .unwrap_or_else(|| "image".into());
                    Job {
                        source: p.clone(),
                        target: args.out.join(format!("{stem}.png")),
                    }
                })
                .collect();
            (None, jobs)
        }
    };
    if jobs.is_empty() {
        bail!("nothing to unwrap: the manifest has no rows");
    }
    // The map is built for the first image's size; every image must share it.
    let (w, h) = image::image_dimensions(&jobs[0].source)
        .with_context(|| format!("cannot read {}", jobs[0].source.display()))?;
    let map = UnwrapMap::new(&calib, w, h, filter).with_context(|| {
        format!(
            "the calibration {} does not fit {w}×{h} images",
            args.calib.display()
        )
    })?;

    let bar = coldforge::progress::bar(jobs.len() as u64, "unwrap", global.quiet);
    let outcomes: Vec<Result<bool, String>> = jobs
        .par_iter()
        .map(|job| {
            let r = unwrap_one(job, &map, &calib, args);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();

    let failures: Vec<(usize, &String)> = outcomes
        .iter()
        .enumerate()
        .filter_map(|(i, o)| o.as_ref().err().map(|e| (i, e)))
        .collect();
    let skipped = outcomes.iter().filter(|o| matches!(o, Ok(false))).count();
    if let Some((rows, extra)) = &frames {
        let ok: Vec<usize> = (0..rows.len()).filter(|&i| outcomes[i].is_ok()).collect();
        let kept: Vec<FrameRecord> = ok.iter().map(|&i| rows[i].clone()).collect();
        let has_set = extra.iter().any(|e| !e[0].is_empty());
        let columns: &[&str] = if has_set {
            &["set", "panorama"]
        } else {
            &["panorama"]
        };
        manifest::write_frames_extra(&args.out.join("panoramas.csv"), &kept, columns, |k| {
            let i = ok[k];
            let pano = format!("{}.png", rows[i].key);
            if has_set {
                vec![extra[i][0].clone(), pano]
            } else {
                vec![pano]
            }
        })?;
    }
    if !failures.is_empty() {
        manifest::write_csv(
            &args.out.join("rejects.csv"),
            &["file", "reason"],
            failures
                .iter()
                .map(|(i, e)| [jobs[*i].source.display().to_string(), e.to_string()]),
        )?;
    }
    let elapsed = started.elapsed().as_secs_f64();
    if global.json {
        super::print_json(&serde_json::json!({
            "written": jobs.len() - skipped - failures.len(), "skipped": skipped, "failed": failures.len(),
            "seconds": elapsed, "out": args.out, "calibration": calib,
        }))?;
    } else if !global.quiet {
        println!(
            "{} panorama(s) {}×{} written, {skipped} already there, {} failed, in {elapsed:.1} s → {}",
            jobs.len() - skipped - failures.len(),
            calib.height,
            calib.width,
            failures.len(),
            args.out.display()
        );
    }
    if let Some((i, e)) = failures.first() {
        bail!(
            "{} image(s) could not be unwrapped (listed in {}), the first: {}: {e}",
            failures.len(),
            args.out.join("rejects.csv").display(),
            jobs[*i].source.display()
        );
    }
    Ok(())
}

/// Unwraps one image; Ok(false) when it was already there.
fn unwrap_one(
    job: &Job,
    map: &UnwrapMap,
    calib: &Calibration,
    args: &UnwrapArgs,
) -> Result<bool, String> {
    if !args.force && job.target.exists() {
        return Ok(false);
    }
    let src = image::open(&job.source)
        .map_err(|e| format!("cannot decode: {e}"))?
        .to_rgb8();
    if src.dimensions() != map.source_dimensions() {
        let (w, h) = map.source_dimensions();
        return Err(format!(
            "is {}×{}, but the others (and the map) are {w}×{h}",
            src.width(),
            src.height()
        ));
    }
    let mut pano = unwrap(&src, map);
    if args.apply_masks {
        coldforge::omni::unwrap::apply_masks(&mut pano, calib);
    }
    let tmp = job.target.with_extension("png.tmp-coldforge");
    pano.save_with_format(&tmp, image::ImageFormat::Png)
        .map_err(|e| format!("cannot write {}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, &job.target)
        .map_err(|e| format!("cannot write {}: {e}", job.target.display()))?;
    Ok(true)
}

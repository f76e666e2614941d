//! `coldforge bench materialize`: the paper's plan end to end over shifted copies of one panorama —
//! images/s, bytes per image and peak memory.

use crate::cold::Condition;
use crate::dataset::{self, Config, Settings, Source, SourceImage};
use crate::manifest::FrameRecord;
use crate::plan::Plan;
use crate::progress::Progress;
use crate::shard::Codec;
use crate::{Error, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// What to materialize.
#[derive(Debug, Clone)]
pub struct Options {
    /// Sources: shifted copies of the panorama (2778 = the paper's seq2_cloudy3).
    pub sources: usize,
    /// The panorama (None: the built-in synthetic one).
    pub image: Option<PathBuf>,
    /// Image codec.
    pub codec: Codec,
    /// JPEG quality.
    pub quality: u8,
    /// zstd level.
    pub zstd_level: i32,
    /// The shard container.
    pub container: crate::shard::Container,
    /// Where to write the shards (None: a temporary folder in `scratch`, removed afterwards).
    pub out: Option<PathBuf>,
    /// Read the sources from PNG files as `materialize --set` does (64 distinct shifted copies written
    /// first, the sources pointing at them in turn), rather than holding them all in memory.
    pub read_sources: bool,
    /// Write only shard 0 (as worker 0 of as many workers as shards would).
    pub first_shard_only: bool,
}

/// `bench materialize`'s report.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// "materialize".
    pub bench: &'static str,
    /// The panorama's name.
    pub source: String,
    /// Sources.
    pub sources: usize,
    /// Variants per source.
    pub variants: usize,
    /// Images in the dataset.
    pub images: usize,
    /// The codec.
    pub codec: Codec,
    /// JPEG quality.
    pub quality: u8,
    /// The shard container.
    pub container: crate::shard::Container,
    /// The JPEG encoder of this build.
    pub encoder: String,
    /// Threads.
    pub threads: usize,
    /// Seconds of materialize.
    pub seconds: f64,
    /// Images per second.
    pub images_per_second: f64,
    /// Images written (all of them, or shard 0's with `first_shard_only`).
    pub images_written: usize,
    /// Shard bytes per image written.
    pub bytes_per_image: f64,
    /// Peak resident memory of the process, MiB.
    pub peak_rss_mib: Option<f64>,
}

/// Refuses an `--out` folder that already holds something: materialize would resume the dataset in
/// it, write nothing and the report would time no work at all.
fn refuse_a_used_folder(dir: &Path) -> Result<()> {
    let mut entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(Error::io(dir, e).context("cannot read the ⟨out⟩ folder")),
    };
    if entries.next().is_some() {
        return Err(Error::invalid(format!(
            "bench materialize ⟨out⟩ {}: the folder is not empty; the benchmark times a whole run \
             from an empty folder (materialize would resume what is there and write nothing): give \
             a new or empty folder, or leave ⟨out⟩ out to use a temporary one",
            dir.display()
        )));
    }
    Ok(())
}

/// Runs the benchmark, with a temporary folder (when `o.out` is None) made in `scratch`.
///
/// # Errors
/// No sources, an unreadable panorama, a write failure.
pub fn run(o: &Options, scratch: &Path, progress: &dyn Progress) -> Result<Report> {
    let (img, source) = super::inputs::panorama(o.image.as_deref())?;
    if o.sources == 0 {
        return Err(Error::invalid("⟨sources⟩ must be at least 1"));
    }
    let w = img.width();
    if let Some(dir) = &o.out {
        refuse_a_used_folder(dir)?;
    }
    let temp = match &o.out {
        Some(_) => None,
        None => Some(
            tempfile::Builder::new()
                .prefix("coldforge-bench-")
                .tempdir_in(scratch)
                .map_err(|e| Error::io(scratch, e).context("cannot create a temporary folder"))?,
        ),
    };
    let out = o
        .out
        .clone()
        .unwrap_or_else(|| temp.as_ref().expect("made above").path().to_path_buf());
    let shifted = |k: usize| {
        crate::augment::geometric::rotate(&img, 360.0 * (k % w as usize) as f64 / f64::from(w))
    };
    // With --read-sources: DISTINCT files beside the shards, read back as a set's panoramas are.
    const DISTINCT: usize = 64;
    let files: Vec<PathBuf> = if o.read_sources {
        let dir = out.join("bench-sources");
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        (0..DISTINCT.min(o.sources))
            .map(|k| {
                let path = dir.join(format!("source-{k:02}.png"));
                shifted(k)
                    .save(&path)
                    .map_err(|e| Error::image(&path, format!("cannot write: {e}")))?;
                Ok(path)
            })
            .collect::<Result<_>>()?
    } else {
        Vec::new()
    };
    // Shifted copies: each source a different rotation of the panorama.
    let sources: Vec<Source> = (0..o.sources)
        .map(|k| {
            let frame = FrameRecord {
                key: format!("bench-{k:05}"),
                lab: String::new(),
                part: String::new(),
                seq: "seq2_cloudy3".into(),
                condition: Condition::Cloudy,
                repeat: 3,
                file: String::new(),
                time_us: k as i64,
                x: k as f64 * 0.01,
                y: 0.0,
                yaw: 0.0,
                room: "CR-A".into(),
                width: w,
                height: img.height(),
            };
            Source {
                frame,
                set: "bench".into(),
                image: if o.read_sources {
                    SourceImage::Panorama(files[k % files.len()].clone())
                } else {
                    SourceImage::Decoded(std::sync::Arc::new(shifted(k)))
                },
            }
        })
        .collect();
    let settings = Settings {
        name: "bench".into(),
        seed: 1,
        codec: o.codec,
        quality: o.quality,
        shard_size: 4096,
        zstd_level: o.zstd_level,
        container: o.container,
        k_b: None,
        unwrap: None,
    };
    let config = Config::new(Plan::paper(), &sources, &settings)?;
    let worker = if o.first_shard_only {
        (0, config.shards())
    } else {
        (0, 1)
    };
    let started = std::time::Instant::now();
    let report = dataset::materialize(
        &out,
        &config,
        &sources,
        worker,
        progress,
        &std::sync::atomic::AtomicBool::new(false),
    )?;
    let seconds = started.elapsed().as_secs_f64();
    // The shards written (all, or shard 0 alone: then no index yet).
    let bytes: u64 = (0..report.written.max(report.kept))
        .map(|s| {
            let path = out.join(config.shard_name(s * worker.1));
            std::fs::metadata(&path)
                .map(|m| m.len())
                .map_err(|e| Error::io(&path, e))
        })
        .sum::<Result<u64>>()?;
    Ok(Report {
        bench: "materialize",
        source,
        sources: o.sources,
        variants: config.plan.variants(),
        images: config.total(),
        codec: o.codec,
        quality: o.quality,
        container: o.container,
        encoder: config.encoder.clone(),
        threads: rayon::current_num_threads(),
        seconds,
        images_per_second: report.samples_written as f64 / seconds,
        images_written: report.samples_written,
        bytes_per_image: bytes as f64 / report.samples_written.max(1) as f64,
        peak_rss_mib: super::peak_rss_mib(),
    })
}

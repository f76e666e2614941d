//! `synth`: a synthetic COLD-Freiburg part A building, on disk exactly as COLD, with its ground truth.
//!
//! The pipeline per frame: pose (from [`path`]) → cylindrical panorama by ray casting ([`render`]) →
//! mirror image with noise ([`camera`]) → JPEG under `omni_cam/`. `places.lst` and `synth.json` follow.

pub mod camera;
pub mod path;
pub mod plan;
pub mod render;

use crate::cold::{Condition, FrameName};
use crate::omni::{Calibration, MaskRect};
use crate::progress::Progress;
use crate::{Error, Result, seed};
use camera::{Mirror, MirrorWarp};
use path::{Pose, Route, SequenceSpec};
use plan::FloorPlan;
use rayon::prelude::*;
use render::PanoramaGeometry;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The default seed of `coldforge synth`.
pub const DEFAULT_SEED: u64 = 2009;
/// Omni image size (COLD's camera: 640×480).
pub const IMAGE_SIZE: (u32, u32) = (640, 480);
/// The lab and part folders the building is written under.
pub const LAB_PART: (&str, &str) = ("cold-freiburg", "part_a");
/// JPEG quality of the written frames.
pub const JPEG_QUALITY: u8 = 90;

/// What to synthesize.
#[derive(Debug, Clone)]
pub struct SynthOptions {
    /// Output root; the building goes to `out/cold-freiburg/part_a/…` and `out/synth.json`.
    pub out: PathBuf,
    /// Share of the paper's sequence sizes (1.0 = 15,902 frames).
    pub scale: f64,
    /// Frames per sequence, overriding `scale`.
    pub frames: Option<usize>,
    /// The seed of everything: mirror placement, path offsets, timing, noise.
    pub seed: u64,
    /// The mirror, instead of the one drawn from the seed.
    pub mirror: Option<Mirror>,
    /// Replace an existing building in `out`.
    pub force: bool,
}

impl SynthOptions {
    /// Frames of `spec` under these options.
    pub fn frames_for(&self, spec: &SequenceSpec) -> usize {
        self.frames
            .unwrap_or_else(|| ((spec.frames as f64) * self.scale).round().max(1.0) as usize)
    }
}

/// One written sequence.
#[derive(Debug, Clone, Serialize)]
pub struct SequenceTruth {
    /// `seq2_cloudy3`.
    pub name: String,
    /// Its folder, relative to the output root.
    pub dir: String,
    /// Lighting condition.
    pub condition: Condition,
    /// Repeat number.
    pub repeat: u32,
    /// Frames written.
    pub frames: usize,
    /// Frames per room label.
    pub rooms: BTreeMap<String, usize>,
    /// Bytes of JPEG written.
    pub bytes: u64,
}

/// `synth.json`: the ground truth beside the building (schema: `schemas/synth.schema.json`).
#[derive(Debug, Clone, Serialize)]
pub struct SynthTruth {
    /// Format tag.
    pub format: &'static str,
    /// The seed used.
    pub seed: u64,
    /// Omni image size.
    pub image: ImageSize,
    /// The true calibration, in the calibration file's format.
    pub camera: Calibration,
    /// The renderer's panorama geometry (elevation range, camera height) for the camera's radii.
    pub panorama: PanoramaGeometry,
    /// Lab folder name.
    pub lab: &'static str,
    /// Part folder name.
    pub part: &'static str,
    /// Largest distance between two frames of the building (m): the paper's K_b.
    pub k_b: f64,
    /// The sequences written.
    pub sequences: Vec<SequenceTruth>,
    /// The building.
    pub floor_plan: FloorPlan,
}

/// Width and height in pixels.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ImageSize {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
}

/// Sensor noise (standard deviation, grey levels) per condition: night frames are noisier.
pub fn noise_sigma(condition: Condition) -> f32 {
    match condition {
        Condition::Cloudy => 2.5,
        Condition::Sunny => 3.0,
        Condition::Night => 6.0,
    }
}

/// The robot-body masks of a `width × height` panorama with θ0 = 0, derived from the renderer's body.
pub fn robot_masks(width: u32, height: u32) -> Vec<MaskRect> {
    render::ROBOT_BODY
        .iter()
        .map(|&(b0, b1, r0)| {
            let cols: Vec<u32> = (0..width)
                .filter(|&j| {
                    let deg = 360.0 * f64::from(j) / f64::from(width);
                    deg >= b0 && deg < b1
                })
                .collect();
            let y = (0..height)
                .find(|&i| f64::from(i) / f64::from(height.max(2) - 1) >= r0)
                .unwrap_or(height);
            MaskRect {
                x: cols.first().copied().unwrap_or(0),
                y,
                w: cols.len() as u32,
                h: height - y,
            }
        })
        .collect()
}

/// A frame to render.
struct Job<'a> {
    spec: &'a SequenceSpec,
    dir: PathBuf,
    index: usize,
    pose: Pose,
}

/// Writes the building. The same options give byte-identical files, whatever the thread count.
///
/// # Errors
/// Invalid options, an existing building without `force`, or any write failure (naming the file).
pub fn synthesize(opts: &SynthOptions, progress: &dyn Progress) -> Result<SynthTruth> {
    if !(opts.scale.is_finite() && opts.scale > 0.0) && opts.frames.is_none() {
        return Err(Error::invalid(format!(
            "⟨scale⟩ must be a positive number, not {}",
            opts.scale
        )));
    }
    if opts.frames == Some(0) {
        return Err(Error::invalid("⟨frames⟩ must be at least 1"));
    }
    let (width, height) = IMAGE_SIZE;
    let mirror = opts
        .mirror
        .unwrap_or_else(|| Mirror::from_seed(opts.seed, width, height));
    mirror.validate(width, height)?;

    let plan = FloorPlan::freiburg_a();
    let route = Route::standard();
    let root = opts.out.join(LAB_PART.0).join(LAB_PART.1);
    prepare_output(opts, &root)?;

    let mut jobs = Vec::new();
    let mut labels: Vec<Vec<&str>> = Vec::new();
    for spec in &path::SEQUENCES {
        let frames = opts.frames_for(spec);
        let poses = path::sequence_poses(&route, spec, frames, opts.seed);
        let dir = root.join(spec.id.to_string());
        create_dir(&dir.join("omni_cam"))?;
        create_dir(&dir.join("localization"))?;
        labels.push(
            poses
                .iter()
                .map(|p| {
                    let room = plan
                        .room_at(p.x, p.y)
                        .expect("the route stays inside the building");
                    plan.rooms[room].label.as_str()
                })
                .collect(),
        );
        jobs.extend(poses.into_iter().enumerate().map(|(index, pose)| Job {
            spec,
            dir: dir.clone(),
            index,
            pose,
        }));
    }

    let scene = render::Scene::new(&plan);
    let geometry = camera::render_geometry();
    let warp = MirrorWarp::new(&mirror, width, height, geometry.width, geometry.height);
    progress.start("synth", jobs.len() as u64);
    let sizes: Vec<u64> = jobs
        .par_iter()
        .map(|job| {
            let pano = render::render_panorama(&scene, job.spec.id.condition, &job.pose, &geometry);
            let noise_seed =
                seed::derive(opts.seed, &job.spec.id.to_string(), job.index as u64 + 1);
            let img = warp.apply(&pano, noise_sigma(job.spec.id.condition), noise_seed);
            let bytes = crate::image_io::encode_jpeg_portable(&img, JPEG_QUALITY)?;
            let path = job
                .dir
                .join("omni_cam")
                .join(frame_name(&job.pose).file_name());
            crate::files::write_atomic(&path, &bytes)?;
            progress.advance(1);
            Ok(bytes.len() as u64)
        })
        .collect::<Result<_>>()?;
    progress.finish();

    let mut sequences = Vec::new();
    let mut offset = 0;
    for (spec, labels) in path::SEQUENCES.iter().zip(&labels) {
        let dir = root.join(spec.id.to_string());
        let seq_jobs = &jobs[offset..offset + labels.len()];
        let mut places = String::new();
        let mut rooms = BTreeMap::new();
        for (job, label) in seq_jobs.iter().zip(labels) {
            places.push_str(&format!(
                "{} {}\n",
                frame_name(&job.pose).file_name(),
                label
            ));
            *rooms.entry(label.to_string()).or_insert(0) += 1;
        }
        crate::files::write_atomic(
            &dir.join("localization").join("places.lst"),
            places.as_bytes(),
        )?;
        sequences.push(SequenceTruth {
            name: spec.id.to_string(),
            dir: format!("{}/{}/{}", LAB_PART.0, LAB_PART.1, spec.id),
            condition: spec.id.condition,
            repeat: spec.id.repeat,
            frames: labels.len(),
            rooms,
            bytes: sizes[offset..offset + labels.len()].iter().sum(),
        });
        offset += labels.len();
    }

    let points: Vec<[f64; 2]> = jobs.iter().map(|j| [j.pose.x, j.pose.y]).collect();
    let pano_size = (512, 128);
    let truth = SynthTruth {
        format: crate::formats::SYNTH,
        seed: opts.seed,
        image: ImageSize { width, height },
        camera: Calibration {
            cx: mirror.cx,
            cy: mirror.cy,
            r_inner: mirror.r_inner,
            r_outer: mirror.r_outer,
            height: pano_size.1,
            width: pano_size.0,
            theta0_deg: 0.0,
            masks: robot_masks(pano_size.0, pano_size.1),
            confidence: None,
        },
        panorama: geometry,
        lab: LAB_PART.0,
        part: LAB_PART.1,
        k_b: crate::geom::max_distance(&points),
        sequences,
        floor_plan: plan,
    };
    let json = serde_json::to_vec_pretty(&truth).expect("the truth serializes");
    crate::files::write_atomic(&opts.out.join("synth.json"), &json)?;
    Ok(truth)
}

fn frame_name(p: &Pose) -> FrameName {
    FrameName {
        time_us: p.time_us,
        x: p.x,
        y: p.y,
        yaw: p.yaw,
    }
}

fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))
}

/// Refuses to mix a new building into an old one; with `force`, removes the old sequences first.
fn prepare_output(opts: &SynthOptions, root: &Path) -> Result<()> {
    let existing: Vec<PathBuf> = path::SEQUENCES
        .iter()
        .map(|s| root.join(s.id.to_string()))
        .filter(|d| d.exists())
        .chain(Some(opts.out.join("synth.json")).filter(|p| p.exists()))
        .collect();
    if existing.is_empty() {
        return Ok(());
    }
    if !opts.force {
        return Err(Error::invalid(format!(
            "{} already holds a building ({}); pass ⟨force⟩ to replace it, or choose another ⟨out⟩",
            opts.out.display(),
            existing[0].display()
        )));
    }
    for p in existing {
        let res = if p.is_dir() {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
        res.map_err(|e| Error::io(&p, e))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masks_match_the_real_robots_body() {
        let masks = robot_masks(512, 128);
        assert_eq!(
            masks[0],
            MaskRect {
                x: 340,
                y: 90,
                w: 90,
                h: 38
            }
        );
        assert_eq!(masks[1].y, 0);
        assert!(
            masks[1].x >= 370 && masks[1].x + masks[1].w <= 401,
            "{:?}",
            masks[1]
        );
    }

    #[test]
    fn scale_and_frames() {
        let mut o = SynthOptions {
            out: PathBuf::new(),
            scale: 1.0,
            frames: None,
            seed: 1,
            mirror: None,
            force: false,
        };
        let total: usize = path::SEQUENCES.iter().map(|s| o.frames_for(s)).sum();
        assert_eq!(total, 15_902);
        o.scale = 0.05;
        assert_eq!(o.frames_for(&path::SEQUENCES[0]), 139);
        o.frames = Some(7);
        assert_eq!(o.frames_for(&path::SEQUENCES[5]), 7);
    }
}

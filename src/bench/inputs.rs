//! The benchmarks' built-in inputs: a synthetic omni frame with its true calibration, a synthetic
//! panorama, and a pool of pair-sampler images the size of the paper's training set 1.

use crate::cold::{Condition, FREIBURG_A_ROOMS};
use crate::omni::Calibration;
use crate::pairs::Pool;
use crate::synth::{self, camera, path::Pose, plan::FloorPlan, render};
use crate::{Error, Result};
use std::path::Path;

/// The built-in frame: the synthetic camera in the corridor, cloudy, as JPEG, with its true calibration.
///
/// # Errors
/// An encoder failure (none on this size).
pub fn builtin_frame() -> Result<(Vec<u8>, Calibration)> {
    let (w, h) = synth::IMAGE_SIZE;
    let mirror = camera::Mirror::from_seed(synth::DEFAULT_SEED, w, h);
    let plan = FloorPlan::freiburg_a();
    let scene = render::Scene::new(&plan);
    let geometry = camera::render_geometry();
    let pano = render::render_panorama(
        &scene,
        Condition::Cloudy,
        &Pose {
            time_us: 0,
            x: -2.0,
            y: 0.1,
            yaw: 0.2,
        },
        &geometry,
    );
    let img = camera::MirrorWarp::new(&mirror, w, h, geometry.width, geometry.height)
        .apply(&pano, 2.5, 1);
    let calib = Calibration {
        cx: mirror.cx,
        cy: mirror.cy,
        r_inner: mirror.r_inner,
        r_outer: mirror.r_outer,
        height: 128,
        width: 512,
        theta0_deg: 0.0,
        masks: synth::robot_masks(512, 128),
        confidence: None,
    };
    Ok((
        crate::image_io::encode_jpeg_portable(&img, synth::JPEG_QUALITY)?,
        calib,
    ))
}

/// The panorama a bench works on, and its name: the given file, or a built-in synthetic one (128×512,
/// cloudy, in the large office).
///
/// # Errors
/// An image that cannot be read.
pub fn panorama(image: Option<&Path>) -> Result<(image::RgbImage, String)> {
    Ok(match image {
        Some(p) => (
            crate::image_io::open_rgb(p).map_err(|e| Error::image(p, e))?,
            p.display().to_string(),
        ),
        None => {
            let plan = FloorPlan::freiburg_a();
            let scene = render::Scene::new(&plan);
            let g = render::PanoramaGeometry::standard(512, 128);
            let pose = Pose {
                time_us: 0,
                x: 5.0,
                y: 2.2,
                yaw: 1.0,
            };
            (
                render::render_panorama(&scene, Condition::Cloudy, &pose, &g),
                "built-in synthetic panorama".to_string(),
            )
        }
    })
}

/// A pool the size of the paper's training set 1 (8486 images, 9 rooms), at seeded random positions.
///
/// # Errors
/// None in practice (the pool is valid by construction).
pub fn builtin_pool() -> Result<Pool> {
    use rand::Rng as _;
    let mut rng = crate::seed::rng(crate::seed::derive(1, "bench-pairs", 0));
    let rows = (0..8486)
        .map(|i| {
            let room = FREIBURG_A_ROOMS[rng.random_range(0..FREIBURG_A_ROOMS.len())];
            let (x, y) = (rng.random_range(-10.0..10.0), rng.random_range(-5.0..5.0));
            (format!("bench-{i:05}"), room.to_string(), x, y)
        })
        .collect();
    Pool::new("built-in pool", rows)
}

//! `coldforge calibrate` on a real catadioptric frame: the sample image of the MIT-licensed `pyomniunwarp`
//! 0.2.5 (fixtures/real-mirror/, its licence beside it), whose rims were labelled by hand once.
//!
//! How the rims were labelled (fixtures/real-mirror/README.md has the points): on 6–8× enlargements of the
//! frame, angles were chosen by eye where each rim is clean — no dark scene object against the outer rim,
//! no gap in the camera's reflection — 33 for the outer rim (0–30°, 140–235°, 310–335° in 5° steps, image
//! angles measured clockwise from +x) and 33 for the inner rim (every 10° but 80°, 90°, 280°). On each of
//! those rays (3 px wide) the edge is where the brightness crosses halfway between the two levels it
//! separates (the medians 6–14 px either side); a least-squares circle through each rim's points gives
//! the labels below. The outer rim's circle is the mirror's centre. Nothing of coldforge's estimator
//! (strongest derivative on a mean image, a robust search over circles) is used.

use crate::util::Workdir;
use coldforge::omni::Calibration;
use image::RgbImage;
use std::path::{Path, PathBuf};

/// The outer rim's hand-labelled circle on the 1920×1080 frame: centre and radius (px).
const OUTER: (f64, f64, f64) = (981.24, 553.35, 593.48);
/// The inner rim's (the camera's reflection) radius (px).
const INNER: f64 = 238.25;
/// The inner rim's own centre (px): the camera sits 1.6 px off the mirror's axis.
const INNER_CENTRE: (f64, f64) = (982.46, 552.39);

fn frame_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/real-mirror/pyomniunwarp-example.jpg")
}

/// The frame scaled by `scale` and placed in a 640×480 frame (dark grey around it) so that the labelled
/// centre lands at (320, 240) + `offset`: what a COLD-sized camera would see. Returns the image and the
/// labels mapped into it (pixel centres scale about their corners: x' = (x + ½)·s − ½).
fn cold_sized(
    frame: &RgbImage,
    scale: f64,
    offset: (i64, i64),
) -> (RgbImage, (f64, f64, f64, f64)) {
    squashed(frame, scale, scale, offset)
}

/// As [`cold_sized`] with different horizontal and vertical scales: a mirror seen at a tilt, whose rims
/// are ellipses (the labels then use the horizontal scale for the radii).
fn squashed(
    frame: &RgbImage,
    scale_x: f64,
    scale_y: f64,
    offset: (i64, i64),
) -> (RgbImage, (f64, f64, f64, f64)) {
    let (w, h) = (
        (f64::from(frame.width()) * scale_x).round() as u32,
        (f64::from(frame.height()) * scale_y).round() as u32,
    );
    let small = image::imageops::resize(frame, w, h, image::imageops::FilterType::Triangle);
    let (sx, sy) = (
        f64::from(w) / f64::from(frame.width()),
        f64::from(h) / f64::from(frame.height()),
    );
    let cx = (OUTER.0 + 0.5) * sx - 0.5;
    let cy = (OUTER.1 + 0.5) * sy - 0.5;
    let dx = (320 + offset.0) - cx.round() as i64;
    let dy = (240 + offset.1) - cy.round() as i64;
    let mut out = RgbImage::from_pixel(640, 480, image::Rgb([22, 22, 24]));
    image::imageops::overlay(&mut out, &small, dx, dy);
    let labels = (cx + dx as f64, cy + dy as f64, OUTER.2 * sx, INNER * sx);
    (out, labels)
}

fn check(got: &Calibration, want: (f64, f64, f64, f64), inner_bound: f64, ctx: &str) {
    let centre = (got.cx - want.0).hypot(got.cy - want.1);
    // The figures, for docs/calibration.md (`cargo test … -- --nocapture` shows them).
    eprintln!(
        "{ctx}: centre off by {centre:.2} px, outer {:+.2} px, inner {:+.2} px, confidence {:?}",
        got.r_outer - want.2,
        got.r_inner - want.3,
        got.confidence
    );
    let ctx = format!("{ctx}: got {got:?}, labels {want:?}");
    assert!(centre <= 2.0, "{ctx}: centre off by {centre:.2} px");
    assert!(
        (got.r_outer - want.2).abs() <= 3.0,
        "{ctx}: outer radius off by {:.2} px",
        got.r_outer - want.2
    );
    assert!(
        (got.r_inner - want.3).abs() <= inner_bound,
        "{ctx}: inner radius off by {:.2} px",
        got.r_inner - want.3
    );
    let confidence = got.confidence.expect("calibrate records its confidence");
    assert!(
        confidence >= coldforge::omni::calibrate::MIN_CONFIDENCE,
        "{ctx}"
    );
}

/// Mean grey level of panorama rows `rows`.
fn rows_mean(pano: &image::GrayImage, rows: std::ops::Range<u32>) -> f64 {
    let n = f64::from(pano.width() * (rows.end - rows.start));
    rows.flat_map(|y| (0..pano.width()).map(move |x| (x, y)))
        .map(|(x, y)| f64::from(pano.get_pixel(x, y).0[0]))
        .sum::<f64>()
        / n
}

#[test]
fn calibrate_finds_the_hand_labelled_rims_of_a_real_frame_cut_by_its_border() {
    let wd = Workdir::new();
    std::fs::create_dir_all(wd.join("full")).unwrap();
    std::fs::copy(frame_path(), wd.join("full/example.jpg")).unwrap();
    // The mirror runs out of the frame at the top and bottom: the visible arcs suffice.
    let run = wd.run(&["calibrate", "full", "--out", "full.json"]);
    assert!(run.status.success(), "{run:?}");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_contains!(stderr, "no robot-body masks");
    let got = Calibration::load(&wd.join("full.json")).unwrap();
    assert!(
        got.masks.is_empty(),
        "one frame cannot tell the body from the scene"
    );
    check(&got, (OUTER.0, OUTER.1, OUTER.2, INNER), 5.0, "1920×1080");

    // Unwrapped with that calibration, the panorama's first rows are mirror, not housing, and its last
    // rows scene, not the camera's body: the cut is in the right place.
    wd.ok(&[
        "unwrap",
        "--calib",
        "full.json",
        "--out",
        "pano",
        "full/example.jpg",
    ]);
    let pano = image::open(wd.join("pano/example.png")).unwrap().to_luma8();
    let frame = image::open(frame_path()).unwrap().to_luma8();
    let ring_mean = |a: f64, b: f64| {
        let (mut s, mut n) = (0.0, 0.0);
        for (x, y, p) in frame.enumerate_pixels() {
            let r = (f64::from(x) - OUTER.0).hypot(f64::from(y) - OUTER.1);
            if r >= a && r < b {
                s += f64::from(p.0[0]);
                n += 1.0;
            }
        }
        s / n
    };
    let housing = ring_mean(OUTER.2 + 6.0, OUTER.2 + 30.0);
    let camera = ring_mean(INNER - 30.0, INNER - 6.0);
    let h = pano.height();
    let (top, bottom) = (rows_mean(&pano, 2..6), rows_mean(&pano, h - 6..h - 2));
    assert!(
        top > 2.0 * housing,
        "top rows {top:.0}, housing {housing:.0}"
    );
    assert!(
        bottom > 1.3 * camera,
        "bottom rows {bottom:.0}, camera {camera:.0}"
    );

    // COLD-sized frames at three scales and offsets (the largest cuts the mirror at 640×480 too).
    let colour = image::open(frame_path()).unwrap().to_rgb8();
    for (k, (scale, offset)) in [(0.38, (0, 0)), (0.40, (-24, 12)), (0.42, (18, -9))]
        .into_iter()
        .enumerate()
    {
        let (img, labels) = cold_sized(&colour, scale, offset);
        let dir = format!("cold{k}");
        std::fs::create_dir_all(wd.join(&dir)).unwrap();
        // COLD's frames are JPEGs of about this quality.
        let file = std::fs::File::create(wd.join(format!("{dir}/frame.jpeg"))).unwrap();
        image::codecs::jpeg::JpegEncoder::new_with_quality(file, 90)
            .encode_image(&img)
            .unwrap();
        let out = format!("{dir}.json");
        wd.ok(&["calibrate", &dir, "--out", &out, "--no-masks"]);
        let got = Calibration::load(&wd.join(&out)).unwrap();
        check(
            &got,
            labels,
            5.0,
            &format!("640×480 at scale {scale}, offset {offset:?}"),
        );
    }
}

#[test]
fn hints_are_held_and_a_low_confidence_is_refused_unless_accepted() {
    let wd = Workdir::new();
    std::fs::create_dir_all(wd.join("full")).unwrap();
    std::fs::copy(frame_path(), wd.join("full/example.jpg")).unwrap();
    // The outer radius given: held exactly, the centre and inner radius still estimated to the labels.
    wd.ok(&[
        "calibrate",
        "full",
        "--out",
        "ro.json",
        "--r-outer",
        "593.5",
        "--no-masks",
    ]);
    let got = Calibration::load(&wd.join("ro.json")).unwrap();
    assert_eq!(got.r_outer, 593.5);
    check(
        &got,
        (OUTER.0, OUTER.1, OUTER.2, INNER),
        5.0,
        "--r-outer held",
    );
    // A centre given: both coordinates held, the radii estimated around it.
    wd.ok(&[
        "calibrate",
        "full",
        "--out",
        "c.json",
        "--cx",
        "981.0",
        "--cy",
        "553.5",
        "--no-masks",
    ]);
    let got = Calibration::load(&wd.join("c.json")).unwrap();
    assert_eq!((got.cx, got.cy), (981.0, 553.5));
    check(&got, (OUTER.0, OUTER.1, OUTER.2, INNER), 5.0, "centre held");
    // The rim wholly outside the frame (an 800×800 crop about the centre): refused without help, saying
    // to give --r-outer; with it, the centre comes from the camera's reflection (so it is compared with
    // the inner rim's labelled centre, 1.6 px from the outer rim's).
    let colour = image::open(frame_path()).unwrap().to_rgb8();
    let (x0, y0) = (581u32, 153u32);
    let inside = image::imageops::crop_imm(&colour, x0, y0, 800, 800).to_image();
    std::fs::create_dir_all(wd.join("inside")).unwrap();
    inside.save(wd.join("inside/frame.jpg")).unwrap();
    assert_contains!(
        wd.fails(&["calibrate", "inside", "--out", "i.json", "--no-masks"]),
        "give --r-outer"
    );
    wd.ok(&[
        "calibrate",
        "inside",
        "--out",
        "i.json",
        "--no-masks",
        "--r-outer",
        "593.5",
    ]);
    let got = Calibration::load(&wd.join("i.json")).unwrap();
    assert_eq!(got.r_outer, 593.5);
    let want = (
        INNER_CENTRE.0 - f64::from(x0),
        INNER_CENTRE.1 - f64::from(y0),
        OUTER.2,
        INNER,
    );
    check(&got, want, 5.0, "rim outside the frame, --r-outer held");

    // A wrong inner radius is held too, and named when it cannot fit.
    assert_contains!(
        wd.fails(&["calibrate", "full", "--out", "bad.json", "--r-inner", "700"]),
        "r_inner 700.0"
    );

    // A mirror seen at a tilt (the frame squashed by 5 % vertically): its rims are ellipses, so no
    // circle fits well. Refused with the figures and what to do; written only when accepted — with its
    // confidence, which unwrap then reports.
    let (tilted, _) = squashed(&colour, 0.40, 0.38, (0, 0));
    std::fs::create_dir_all(wd.join("tilted")).unwrap();
    tilted.save(wd.join("tilted/frame.jpg")).unwrap();
    let refused = wd.fails(&["calibrate", "tilted", "--out", "t.json", "--no-masks"]);
    assert!(!wd.join("t.json").exists(), "{refused}");
    assert_contains!(refused, "is below 0.50");
    assert_contains!(refused, "of the rays that see it fit");
    assert_contains!(refused, "--accept-low-confidence");
    wd.ok(&[
        "calibrate",
        "tilted",
        "--out",
        "t.json",
        "--no-masks",
        "--accept-low-confidence",
    ]);
    let accepted = Calibration::load(&wd.join("t.json")).unwrap();
    assert!(accepted.confidence.unwrap() < coldforge::omni::calibrate::MIN_CONFIDENCE);
    let run = wd.run(&[
        "unwrap",
        "--calib",
        "t.json",
        "--out",
        "p",
        "tilted/frame.jpg",
    ]);
    assert!(run.status.success(), "{run:?}");
    assert_contains!(
        String::from_utf8_lossy(&run.stderr),
        "accepted at confidence"
    );
}

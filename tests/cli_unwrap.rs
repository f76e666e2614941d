//! `coldforge calibrate` and `coldforge unwrap` against the synthetic building's ground truth.

use crate::util::{Workdir, assert_schema_valid, tree};
use coldforge::cold::{Condition, FrameName};
use coldforge::omni::{Calibration, Filter, UnwrapMap, unwrap};
use coldforge::synth::path::Pose;
use coldforge::synth::plan::FloorPlan;
use coldforge::synth::render::{PanoramaGeometry, Scene, render_panorama};
use std::path::Path;

fn truth_camera(dir: &Path) -> Calibration {
    Calibration::load(&dir.join("synth.json")).unwrap()
}

/// Intersection over union of the pixels two calibrations mask.
fn mask_iou(a: &Calibration, b: &Calibration) -> f64 {
    let masked = |c: &Calibration, x: u32, y: u32| {
        c.masks
            .iter()
            .any(|m| x >= m.x && x < m.x + m.w && y >= m.y && y < m.y + m.h)
    };
    let (mut inter, mut union) = (0u32, 0u32);
    for y in 0..a.height {
        for x in 0..a.width {
            let (p, q) = (masked(a, x, y), masked(b, x, y));
            inter += u32::from(p && q);
            union += u32::from(p || q);
        }
    }
    f64::from(inter) / f64::from(union.max(1))
}

fn first_image(seq: &Path) -> std::path::PathBuf {
    let mut v: Vec<_> = std::fs::read_dir(seq.join("omni_cam"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v.remove(0)
}

#[test]
fn calibrate_recovers_the_true_mirror_for_several_seeds_and_centres() {
    let wd = Workdir::new();
    let cases: [(&str, Option<&str>); 4] = [
        ("1", None),
        ("2", None),
        ("9", None),
        ("4", Some("301.7,255.3,38.5,198.0")),
    ];
    for (seed, mirror) in cases {
        let out = format!("b{seed}");
        let mut args = vec!["synth", "--out", &out, "--frames", "20", "--seed", seed];
        if let Some(m) = mirror {
            args.extend(["--mirror", m]);
        }
        wd.ok(&args);
        let truth = truth_camera(&wd.join(&out));
        for seq in ["seq2_cloudy3", "seq2_night2", "seq2_sunny2"] {
            let calib = format!("{out}/{seq}.json");
            let stdout = wd.ok(&[
                "calibrate",
                &format!("{out}/cold-freiburg/part_a/{seq}"),
                "--out",
                &calib,
            ]);
            assert_contains!(stdout, "confidence");
            let got = Calibration::load(&wd.join(&calib)).unwrap();
            let ctx = format!("seed {seed} {seq}: truth {truth:?}, got {got:?}");
            assert!(
                (got.cx - truth.cx).abs() < 1.0 && (got.cy - truth.cy).abs() < 1.0,
                "{ctx}"
            );
            assert!(
                (got.r_inner - truth.r_inner).abs() < 2.0
                    && (got.r_outer - truth.r_outer).abs() < 2.0,
                "{ctx}"
            );
            assert_eq!((got.height, got.width), (128, 512));
            let iou = mask_iou(&got, &truth);
            assert!(
                iou > 0.85,
                "{ctx}: robot-body masks overlap the truth by IoU {iou:.2}"
            );
            let value: serde_json::Value =
                serde_json::from_slice(&std::fs::read(wd.join(&calib)).unwrap()).unwrap();
            assert_schema_valid("calibration.schema.json", &value);
        }
    }
}

#[test]
fn calibrate_refuses_images_without_a_mirror_and_takes_overrides() {
    let wd = Workdir::new();
    std::fs::create_dir_all(wd.join("flat/omni_cam")).unwrap();
    for k in 0..3u32 {
        let img = image::RgbImage::from_fn(320, 240, |x, y| {
            image::Rgb([((x * 7 + y * 3 + k * 50) % 256) as u8, 90, 40])
        });
        img.save(wd.join(format!("flat/omni_cam/f{k}.jpeg")))
            .unwrap();
    }
    assert_contains!(
        wd.fails(&["calibrate", "flat", "--out", "c.json"]),
        "do not show a catadioptric mirror"
    );
    assert!(!wd.join("c.json").exists());
    assert_contains!(
        wd.fails(&["calibrate", "nowhere", "--out", "c.json"]),
        "cannot read"
    );
    wd.ok(&["synth", "--out", "b", "--frames", "8"]);
    // A value given is held exactly while the rest is estimated around it.
    let truth = truth_camera(&wd.join("b"));
    let cx = format!("{:.1}", truth.cx + 0.3);
    wd.ok(&[
        "calibrate",
        "b/cold-freiburg/part_a/seq2_cloudy3",
        "--out",
        "c.json",
        "--cx",
        &cx,
        "--size",
        "64x256",
    ]);
    let c = Calibration::load(&wd.join("c.json")).unwrap();
    assert_eq!((c.cx.to_string(), c.height, c.width), (cx.clone(), 64, 256));
    assert!(
        (c.cy - truth.cy).abs() < 1.0 && (c.r_outer - truth.r_outer).abs() < 2.0,
        "{c:?}"
    );
    // A centre 20 px off is held too, and then no mirror fits: said so, naming the value given.
    let far = format!("{:.1}", truth.cx - 20.0);
    assert_contains!(
        wd.fails(&[
            "calibrate",
            "b/cold-freiburg/part_a/seq2_cloudy3",
            "--out",
            "c.json",
            "--cx",
            &far
        ]),
        &format!("cx = {far} held as given")
    );
    assert_contains!(
        wd.fails(&[
            "calibrate",
            "b/cold-freiburg/part_a/seq2_cloudy3",
            "--out",
            "c.json",
            "--r-inner",
            "500"
        ]),
        "r_inner"
    );
}

fn vignetting(calib: &Calibration, row: u32) -> f64 {
    let r = calib.r_outer
        - (calib.r_outer - calib.r_inner) * f64::from(row) / f64::from(calib.height - 1);
    1.0 - 0.12 * ((r - calib.r_inner) / (calib.r_outer - calib.r_inner)).powi(2)
}

/// Mean absolute difference between an unwrapped frame and the renderer's own panorama at its pose
/// (corrected for the camera's vignetting), over the pixels not masked, with the panorama optionally
/// shifted by `shift` columns. The two rows at each rim are left out: there the camera blends the mirror
/// with the housing (rim pixels are half mirror, half housing), which the panorama does not model.
fn mean_error(
    pano: &image::RgbImage,
    reference: &image::RgbImage,
    calib: &Calibration,
    shift: i64,
) -> f64 {
    let (w, h) = pano.dimensions();
    let (mut sum, mut n) = (0.0, 0.0);
    for i in 2..h - 2 {
        for j in 0..w {
            if calib
                .masks
                .iter()
                .any(|m| j >= m.x && j < m.x + m.w && i >= m.y && i < m.y + m.h)
            {
                continue;
            }
            let jr = (i64::from(j) + shift).rem_euclid(i64::from(w)) as u32;
            let g = vignetting(calib, i);
            for c in 0..3 {
                let want = (f64::from(reference.get_pixel(jr, i).0[c]) * g).round();
                sum += (f64::from(pano.get_pixel(j, i).0[c]) - want).abs();
                n += 1.0;
            }
        }
    }
    sum / n
}

/// The renderer's panorama with 4 × 4 samples per pixel, centred on the pixel, averaged: what a pixel of an
/// ideal camera sees.
fn supersampled(
    scene: &Scene,
    condition: Condition,
    pose: &Pose,
    g: &PanoramaGeometry,
) -> image::RgbImage {
    const K: u32 = 4;
    let elevation =
        |i_f: f64| g.top_deg - (g.top_deg - g.bottom_deg) * i_f / f64::from(g.height - 1);
    let fine = PanoramaGeometry {
        width: g.width * K,
        height: g.height * K,
        top_deg: elevation(-0.375),
        bottom_deg: elevation(f64::from(g.height - 1) + 0.375),
        camera_height: g.camera_height,
    };
    let shifted = Pose {
        yaw: pose.yaw - 1.5 / f64::from(fine.width) * 2.0 * std::f64::consts::PI,
        ..*pose
    };
    let big = render_panorama(scene, condition, &shifted, &fine);
    image::RgbImage::from_fn(g.width, g.height, |j, i| {
        let mut sum = [0u32; 3];
        for a in 0..K {
            for b in 0..K {
                let p = big.get_pixel(j * K + a, i * K + b).0;
                (0..3).for_each(|c| sum[c] += u32::from(p[c]));
            }
        }
        image::Rgb(sum.map(|v| ((v + K * K / 2) / (K * K)) as u8))
    })
}

#[test]
fn unwrapped_frames_match_the_renderers_panorama_at_their_pose() {
    let wd = Workdir::new();
    wd.ok(&["synth", "--out", "b", "--frames", "6"]);
    let calib = truth_camera(&wd.join("b"));
    let plan = FloorPlan::freiburg_a();
    let scene = Scene::new(&plan);
    let geometry = PanoramaGeometry {
        width: calib.width,
        height: calib.height,
        ..PanoramaGeometry::standard(calib.width, calib.height)
    };
    for (seq, condition) in [
        ("seq2_cloudy3", Condition::Cloudy),
        ("seq2_night1", Condition::Night),
        ("seq2_sunny3", Condition::Sunny),
    ] {
        let path = first_image(&wd.join("b/cold-freiburg/part_a").join(seq));
        let f = FrameName::parse(&path.file_name().unwrap().to_string_lossy()).unwrap();
        let pose = Pose {
            time_us: f.time_us,
            x: f.x,
            y: f.y,
            yaw: f.yaw,
        };
        let reference = supersampled(&scene, condition, &pose, &geometry);
        let src = image::open(&path).unwrap().to_rgb8();
        let mut errors = Vec::new();
        for filter in [Filter::Bilinear, Filter::Area] {
            let pano = unwrap(
                &src,
                &UnwrapMap::new(&calib, src.width(), src.height(), filter).unwrap(),
            );
            let aligned = mean_error(&pano, &reference, &calib, 0);
            let shifted = mean_error(&pano, &reference, &calib, 4);
            println!(
                "{seq} {filter:?}: mean error {aligned:.2} grey levels aligned, {shifted:.2} shifted 4 columns"
            );
            // Sensor noise (σ 2.5–6), JPEG q90 and the renderer's 1024×192 intermediate account for it.
            assert!(aligned < 6.5, "{seq} {filter:?}: {aligned}");
            assert!(
                shifted > 2.0 * aligned,
                "{seq} {filter:?}: a 4-column shift should be clearly worse ({shifted} vs {aligned})"
            );
            errors.push(aligned);
        }
        assert!(
            errors[1] < errors[0],
            "{seq}: area sampling is closer to the ideal pixel than bilinear: {errors:?}"
        );
    }
}

#[test]
fn unwrap_command_writes_panoramas_and_a_manifest_and_is_reproducible() {
    let wd = Workdir::new();
    crate::util::building_with_sets(&wd, "4");
    let out = wd.ok(&[
        "--threads",
        "1",
        "unwrap",
        "--manifest",
        "s/training1.csv",
        "--calib",
        "b/synth.json",
        "--out",
        "p1",
    ]);
    assert_contains!(out, "12 panorama(s) 128×512 written");
    wd.ok(&[
        "--threads",
        "2",
        "unwrap",
        "--manifest",
        "s/training1.csv",
        "--calib",
        "b/synth.json",
        "--out",
        "p2",
    ]);
    assert!(
        tree(&wd.join("p1")) == tree(&wd.join("p2")),
        "unwrapping is exactly reproducible"
    );
    let (rows, extra) =
        coldforge::manifest::read_frames_with(&wd.join("p1/panoramas.csv"), &["set", "panorama"])
            .unwrap();
    assert_eq!(rows.len(), 12);
    for (r, e) in rows.iter().zip(&extra) {
        assert_eq!(e[0], "training1");
        assert_eq!(e[1], format!("{}.png", r.key));
        assert!(
            wd.join("p1").join(&r.file).is_file(),
            "file is rebased to the output folder"
        );
        let img = image::open(wd.join("p1").join(&e[1])).unwrap();
        assert_eq!((img.width(), img.height()), (512, 128));
    }
    // Existing outputs are skipped, --force rewrites, --size and image paths work.
    let training = [
        "unwrap",
        "--manifest",
        "s/training1.csv",
        "--calib",
        "b/synth.json",
        "--out",
        "p1",
    ];
    assert_contains!(wd.ok(&training), "12 already there");
    assert_contains!(
        wd.ok(&[&training[..], &["--force"]].concat()),
        "12 panorama(s)"
    );
    let one = wd.join("p1").join(&rows[0].file);
    wd.ok(&[
        "unwrap",
        "--calib",
        "b/synth.json",
        "--out",
        "q",
        "--size",
        "32x128",
        "--filter",
        "area",
        "--apply-masks",
        one.to_str().unwrap(),
    ]);
    let stem = one.file_stem().unwrap().to_string_lossy().into_owned();
    let small = image::open(wd.join("q").join(format!("{stem}.png")))
        .unwrap()
        .to_rgb8();
    assert_eq!(small.dimensions(), (128, 32));
    assert_eq!(
        small.get_pixel(95, 3).0,
        [0, 0, 0],
        "the strut mask, scaled to 128 columns, is painted black"
    );
}

#[test]
fn unwrap_rejects_bad_calibrations_and_bad_images() {
    let wd = Workdir::new();
    wd.ok(&["synth", "--out", "b", "--frames", "2"]);
    wd.ok(&["ingest", "b", "--out", "m"]);
    let mut c = truth_camera(&wd.join("b"));
    c.r_inner = c.r_outer + 1.0;
    c.save(&wd.join("bad.json")).unwrap();
    assert_contains!(
        wd.fails(&[
            "unwrap",
            "--manifest",
            "m/frames.csv",
            "--calib",
            "bad.json",
            "--out",
            "p"
        ]),
        "smaller than r_outer"
    );
    std::fs::write(wd.join("junk.json"), "{\"cx\": 1}").unwrap();
    assert_contains!(
        wd.fails(&[
            "unwrap",
            "--manifest",
            "m/frames.csv",
            "--calib",
            "junk.json",
            "--out",
            "p"
        ]),
        "missing field"
    );
    // One image broken after ingest: the rest are written, the failure is listed, exit 1.
    let frames = coldforge::manifest::read_frames(&wd.join("m/frames.csv")).unwrap();
    std::fs::write(wd.join("m").join(&frames[3].file), b"broken").unwrap();
    let err = wd.fails(&[
        "unwrap",
        "--manifest",
        "m/frames.csv",
        "--calib",
        "b/synth.json",
        "--out",
        "p",
    ]);
    assert_contains!(err, "1 image(s) could not be unwrapped");
    assert_eq!(
        coldforge::manifest::read_frames(&wd.join("p/panoramas.csv"))
            .unwrap()
            .len(),
        11
    );
    assert!(wd.join("p/rejects.csv").is_file());
}

#[test]
fn bench_unwrap_reports_every_item_and_exports_its_inputs() {
    let wd = Workdir::new();
    let out: serde_json::Value = serde_json::from_str(
        &wd.ok(&["--json", "bench", "unwrap", "--runs", "3", "--export", "x"]),
    )
    .unwrap();
    let items: Vec<&str> = out["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["item"].as_str().unwrap())
        .collect();
    assert!(
        items.contains(&"unwrap, bilinear")
            && items.contains(&"unwrap, area")
            && items.contains(&"jpeg decode (coldforge)")
    );
    assert_schema_valid("bench-unwrap.schema.json", &out);
    assert!(
        out["items"]
            .as_array()
            .unwrap()
            .iter()
            .all(|i| i["median_us"].as_f64().unwrap() > 0.0)
    );
    // The exported panorama is what unwrap gives for the exported image and calibration.
    let calib = Calibration::load(&wd.join("x/calib.json")).unwrap();
    let src = coldforge::image_io::open_rgb(&wd.join("x/source.jpeg")).unwrap();
    let pano = unwrap(
        &src,
        &UnwrapMap::new(&calib, src.width(), src.height(), Filter::Bilinear).unwrap(),
    );
    assert!(
        pano == image::open(wd.join("x/pano_bilinear.png"))
            .unwrap()
            .to_rgb8()
    );
}

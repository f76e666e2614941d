//! `coldforge synth`: the layout, the names, the labels, the images, determinism, bad options.

use crate::util::{Workdir, assert_schema_valid, tree};
use coldforge::cold::FrameName;
use coldforge::synth::path::{Route, SEQUENCES, sequence_poses};
use serde_json::Value;
use std::path::Path;

const SEQS: [&str; 6] = [
    "seq2_cloudy3",
    "seq2_night1",
    "seq2_sunny3",
    "seq2_cloudy2",
    "seq2_night2",
    "seq2_sunny2",
];

fn places(root: &Path, seq: &str) -> Vec<(String, String)> {
    let text = std::fs::read_to_string(
        root.join("cold-freiburg/part_a")
            .join(seq)
            .join("localization/places.lst"),
    )
    .unwrap();
    text.lines()
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            assert_eq!(f.len(), 2, "{l}");
            (f[0].to_string(), f[1].to_string())
        })
        .collect()
}

/// Winding-number point-in-polygon, written independently of the library's crossing-number test.
fn winding_contains(poly: &[[f64; 2]], x: f64, y: f64) -> bool {
    let mut wn = 0i32;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let side = (b[0] - a[0]) * (y - a[1]) - (x - a[0]) * (b[1] - a[1]);
        if a[1] <= y {
            if b[1] > y && side > 0.0 {
                wn += 1;
            }
        } else if b[1] <= y && side < 0.0 {
            wn -= 1;
        }
    }
    wn != 0
}

#[test]
fn writes_the_cold_layout_with_names_that_parse_back_to_the_poses() {
    let wd = Workdir::new();
    wd.ok(&["synth", "--out", "b", "--frames", "5", "--seed", "11"]);
    let root = wd.join("b");
    for (seq, spec) in SEQS.iter().zip(&SEQUENCES) {
        assert_eq!(spec.id.to_string(), *seq);
        let dir = root.join("cold-freiburg/part_a").join(seq);
        let mut files: Vec<String> = std::fs::read_dir(dir.join("omni_cam"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        files.sort();
        let listed: Vec<String> = places(&root, seq).into_iter().map(|(f, _)| f).collect();
        let mut sorted_listed = listed.clone();
        sorted_listed.sort();
        assert_eq!(
            files, sorted_listed,
            "places.lst lists exactly the images of {seq}"
        );
        let want = sequence_poses(&Route::standard(), spec, 5, 11);
        for (name, pose) in listed.iter().zip(&want) {
            let f = FrameName::parse(name).unwrap();
            assert_eq!(
                (f.time_us, f.x, f.y, f.yaw),
                (pose.time_us, pose.x, pose.y, pose.yaw),
                "{name}"
            );
            assert!(name.starts_with('t') && name.ends_with(".jpeg") && !name.contains("+"));
        }
    }
}

#[test]
fn labels_match_the_room_polygons_and_truth_is_complete() {
    let wd = Workdir::new();
    let out = wd.ok(&["--json", "synth", "--out", "b", "--frames", "40"]);
    let summary: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(summary["frames"], 240);
    let truth: Value =
        serde_json::from_slice(&std::fs::read(wd.join("b/synth.json")).unwrap()).unwrap();
    for field in [
        "cx",
        "cy",
        "r_inner",
        "r_outer",
        "height",
        "width",
        "theta0_deg",
        "masks",
    ] {
        assert!(truth["camera"].get(field).is_some(), "camera.{field}");
    }
    assert_eq!(truth["seed"], 2009);
    assert_schema_valid("synth.schema.json", &truth);
    assert_schema_valid("calibration.schema.json", &truth["camera"]);
    let rooms: Vec<(String, Vec<[f64; 2]>)> = truth["floor_plan"]["rooms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let poly = r["polygon"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
                .collect();
            (r["label"].as_str().unwrap().to_string(), poly)
        })
        .collect();
    assert_eq!(rooms.len(), 9);
    let mut seen = std::collections::BTreeSet::new();
    for seq in SEQS {
        for (name, label) in places(&wd.join("b"), seq) {
            let f = FrameName::parse(&name).unwrap();
            let inside: Vec<&str> = rooms
                .iter()
                .filter(|(_, p)| winding_contains(p, f.x, f.y))
                .map(|(l, _)| l.as_str())
                .collect();
            assert_eq!(inside, vec![label.as_str()], "{seq}/{name}");
            seen.insert(label);
        }
    }
    assert_eq!(
        seen.len(),
        9,
        "40 frames per sequence reach every room: {seen:?}"
    );
    let per_seq: u64 = truth["sequences"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["frames"].as_u64().unwrap())
        .sum();
    assert_eq!(per_seq, 240);
}

fn ring_means(path: &Path, cx: f64, cy: f64, r_in: f64, r_out: f64) -> (f64, f64, f64) {
    let img = image::open(path).unwrap().to_luma8();
    assert_eq!(img.dimensions(), (640, 480));
    let (mut sums, mut counts) = ([0.0f64; 3], [0usize; 3]);
    for (x, y, p) in img.enumerate_pixels() {
        let r = (f64::from(x) - cx).hypot(f64::from(y) - cy);
        let zone = if r < r_in - 4.0 {
            0
        } else if r > r_in + 8.0 && r < r_out - 8.0 {
            1
        } else if r > r_out + 6.0 {
            2
        } else {
            continue;
        };
        sums[zone] += f64::from(p.0[0]);
        counts[zone] += 1;
    }
    (
        sums[0] / counts[0] as f64,
        sums[1] / counts[1] as f64,
        sums[2] / counts[2] as f64,
    )
}

#[test]
fn frames_show_a_bright_annulus_between_dark_disc_and_housing() {
    let wd = Workdir::new();
    wd.ok(&[
        "synth",
        "--out",
        "b",
        "--frames",
        "3",
        "--mirror",
        "331.5,229.25,40,200",
    ]);
    let truth: Value =
        serde_json::from_slice(&std::fs::read(wd.join("b/synth.json")).unwrap()).unwrap();
    assert_eq!(truth["camera"]["cx"], 331.5);
    for seq in SEQS {
        for (name, _) in places(&wd.join("b"), seq) {
            let path = wd
                .join("b/cold-freiburg/part_a")
                .join(seq)
                .join("omni_cam")
                .join(&name);
            let (inner, ring, outer) = ring_means(&path, 331.5, 229.25, 40.0, 200.0);
            assert!(
                ring > 2.0 * inner && ring > 2.0 * outer,
                "{seq}/{name}: inner {inner:.1}, ring {ring:.1}, outer {outer:.1}"
            );
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_bytes_whatever_the_threads() {
    let wd = Workdir::new();
    wd.ok(&[
        "--threads",
        "1",
        "synth",
        "--out",
        "a",
        "--frames",
        "3",
        "--seed",
        "4",
    ]);
    wd.ok(&[
        "--threads",
        "2",
        "synth",
        "--out",
        "b",
        "--frames",
        "3",
        "--seed",
        "4",
    ]);
    wd.ok(&["synth", "--out", "c", "--frames", "3", "--seed", "5"]);
    let (a, b, c) = (
        tree(&wd.join("a")),
        tree(&wd.join("b")),
        tree(&wd.join("c")),
    );
    assert_eq!(a.len(), 6 * 4 + 1, "18 JPEGs, 6 places.lst, synth.json");
    assert!(a == b, "thread count changed the output");
    assert!(
        a.iter().zip(&c).all(|(x, y)| x.1 != y.1),
        "another seed should change every file"
    );
}

#[test]
fn bad_options_are_user_errors_that_say_what_to_do() {
    let wd = Workdir::new();
    assert_contains!(
        wd.fails(&["synth", "--out", "b", "--scale", "0"]),
        "--scale"
    );
    assert_contains!(
        wd.fails(&["synth", "--out", "b", "--frames", "0"]),
        "--frames"
    );
    assert_contains!(
        wd.fails(&["synth", "--out", "b", "--mirror", "1,2,3"]),
        "CX,CY,RIN,ROUT"
    );
    assert_contains!(
        wd.fails(&[
            "synth",
            "--out",
            "b",
            "--mirror",
            "320,240,90,60",
            "--frames",
            "1"
        ]),
        "r_inner"
    );
    wd.ok(&["synth", "--out", "b", "--frames", "1"]);
    assert_contains!(
        wd.fails(&["synth", "--out", "b", "--frames", "1"]),
        "--force"
    );
    wd.ok(&["synth", "--out", "b", "--frames", "2", "--force"]);
    assert_eq!(
        places(&wd.join("b"), "seq2_sunny2").len(),
        2,
        "--force replaced the building"
    );
}

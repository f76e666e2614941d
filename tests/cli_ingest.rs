//! `coldforge ingest`: layouts, bad input, accounting, strictness, speed-independent correctness.

use crate::util::{Workdir, assert_schema_valid, csv_rows_as_json};
use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for e in fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dest = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &dest);
        } else {
            fs::copy(e.path(), dest).unwrap();
        }
    }
}

fn rejects(path: &Path) -> Vec<(String, String)> {
    let mut r = csv::Reader::from_path(path).unwrap();
    r.records()
        .map(|x| x.unwrap())
        .map(|x| (x[0].to_string(), x[1].to_string()))
        .collect()
}

fn files_in_omni_cams(root: &Path) -> usize {
    walkdir::WalkDir::new(root)
        .follow_links(true)
        .into_iter()
        .filter_map(Result::ok)
        .filter(|e| e.depth() > 0 && e.path().parent().is_some_and(|p| p.ends_with("omni_cam")))
        .count()
}

fn images(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = fs::read_dir(dir.join("omni_cam"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

fn name(p: &Path) -> String {
    p.file_name().unwrap().to_string_lossy().into_owned()
}

#[test]
fn ingests_a_clean_building_in_agreement_with_its_truth() {
    let wd = Workdir::new();
    wd.ok(&["synth", "--out", "b", "--frames", "12"]);
    let out = wd.ok(&["ingest", "b", "--out", "m"]);
    assert_contains!(out, "72 frames from 72 files in 6 sequence(s)");
    assert_contains!(out, "seq2_cloudy3");
    let truth: serde_json::Value =
        serde_json::from_slice(&fs::read(wd.join("b/synth.json")).unwrap()).unwrap();
    let frames = coldforge::manifest::read_frames(&wd.join("m/frames.csv")).unwrap();
    for seq in truth["sequences"].as_array().unwrap() {
        let mut rooms: BTreeMap<String, u64> = BTreeMap::new();
        for f in frames
            .iter()
            .filter(|f| f.seq == seq["name"].as_str().unwrap())
        {
            *rooms.entry(f.room.clone()).or_default() += 1;
            assert_eq!(
                (f.lab.as_str(), f.part.as_str(), f.width, f.height),
                ("cold-freiburg", "part_a", 640, 480)
            );
            assert!(
                wd.join("m").join(&f.file).is_file(),
                "{} resolves from the manifest folder",
                f.file
            );
        }
        let want: BTreeMap<String, u64> = seq["rooms"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.clone(), v.as_u64().unwrap()))
            .collect();
        assert_eq!(rooms, want, "{}", seq["name"]);
    }
    assert_eq!(frames[0].key, "fr-a-seq2-cloudy2-00000");
    for row in csv_rows_as_json(&wd.join("m/frames.csv"), "frames.schema.json") {
        assert_schema_valid("frames.schema.json", &row);
    }
    let rooms = csv_rows_as_json(&wd.join("m/rooms.csv"), "rooms.schema.json");
    let total: i64 = rooms.iter().map(|r| r["count"].as_i64().unwrap()).sum();
    assert_eq!(total, 72);
    for row in &rooms {
        assert_schema_valid("rooms.schema.json", row);
        assert!(
            row["x_min"].as_f64() <= row["x_centroid"].as_f64()
                && row["x_centroid"].as_f64() <= row["x_max"].as_f64()
        );
    }
    assert!(rejects(&wd.join("m/rejects.csv")).is_empty());
    let json: serde_json::Value =
        serde_json::from_str(&wd.ok(&["--json", "ingest", "b", "--out", "m2"])).unwrap();
    assert_eq!(json["frames"], 72);
}

/// A tree that mixes layouts and holds every kind of bad input.
fn messy_tree(wd: &Workdir) -> PathBuf {
    wd.ok(&["synth", "--out", "b", "--frames", "10", "--seed", "3"]);
    let src = wd.join("b/cold-freiburg/part_a");
    let t = wd.join("t");
    copy_dir(
        &src.join("seq2_cloudy3"),
        &t.join("cold-freiburg/part_a/seq2_cloudy3"),
    );
    copy_dir(
        &src.join("seq2_night1"),
        &t.join("cold-freiburg_part_a_seq2_night1"),
    );
    copy_dir(&src.join("seq2_sunny3"), &t.join("fr_seq2_sunny3"));
    copy_dir(
        &src.join("seq2_cloudy2"),
        &t.join("seq2_cloudy2.tar.d/seq2_cloudy2"),
    );
    // A sequence with no omni_cam/.
    fs::create_dir_all(t.join("seq2_night2/localization")).unwrap();
    fs::write(t.join("seq2_night2/localization/places.lst"), "").unwrap();
    // A link loop and a link to nowhere named like a sequence.
    std::os::unix::fs::symlink(&t, t.join("cold-freiburg/loop")).unwrap();
    std::os::unix::fs::symlink("/nonexistent/coldforge", t.join("seq2_sunny2")).unwrap();

    let seq = t.join("cold-freiburg/part_a/seq2_cloudy3");
    let imgs = images(&seq);
    let places_path = seq.join("localization/places.lst");
    let places = fs::read_to_string(&places_path).unwrap();
    let mut lines: Vec<String> = places.lines().map(String::from).collect();
    // imgs are sorted by name = by time for these names; lines are in time order too.
    assert_eq!(lines[0].split(' ').next().unwrap(), name(&imgs[0]));
    fs::write(&imgs[0], b"").unwrap(); // zero bytes
    let bytes = fs::read(&imgs[1]).unwrap();
    fs::write(&imgs[1], &bytes[..bytes.len() * 2 / 3]).unwrap(); // truncated
    lines[2] = String::new(); // frame 2 missing from places.lst (a blank line is fine)
    lines[3] = name(&imgs[3]); // one field
    lines[4] = format!("{} CR-A extra", name(&imgs[4])); // three fields
    lines[5] = format!("{} kitchen", name(&imgs[5])); // unknown-looking label
    lines[6] = format!("{} 1P0-A", name(&imgs[6])); // the paper's typo
    let dup = lines[7].clone();
    lines.push(dup); // duplicate entry, same label
    lines.push(format!("{} KT-A", name(&imgs[8]))); // conflicting duplicate
    lines.push("t1.000000_x0_y0_a0.jpeg CR-A".into()); // names no file
    fs::write(&places_path, lines.join("\n") + "\n").unwrap();
    fs::write(seq.join("omni_cam/.DS_Store"), b"junk").unwrap();
    fs::write(seq.join("omni_cam/Thumbs.db"), b"junk").unwrap();
    fs::write(
        seq.join("omni_cam/frame_0001.jpeg"),
        fs::read(&imgs[9]).unwrap(),
    )
    .unwrap(); // name does not parse
    // CRLF line endings in another sequence.
    let crlf = t.join("cold-freiburg_part_a_seq2_night1/localization/places.lst");
    fs::write(
        &crlf,
        fs::read_to_string(&crlf).unwrap().replace('\n', "\r\n"),
    )
    .unwrap();
    // A second copy of a sequence already present.
    copy_dir(
        &src.join("seq2_cloudy3"),
        &t.join("copies/cold-freiburg/part_a/seq2_cloudy3"),
    );
    t
}

#[test]
fn bad_input_is_rejected_with_reasons_and_nothing_is_lost() {
    let wd = Workdir::new();
    let t = messy_tree(&wd);
    let out = wd.ok(&["ingest", "t", "--out", "m"]);
    let rej = rejects(&wd.join("m/rejects.csv"));
    let has = |file_part: &str, reason_part: &str| {
        assert!(
            rej.iter()
                .any(|(f, r)| f.contains(file_part) && r.contains(reason_part)),
            "no reject with file ~ {file_part:?} and reason ~ {reason_part:?} in:\n{rej:#?}"
        )
    };
    let seq = t.join("cold-freiburg/part_a/seq2_cloudy3");
    let imgs: Vec<String> = images(&seq)
        .iter()
        .map(|p| name(p))
        .filter(|n| n.starts_with('t') && n.ends_with(".jpeg"))
        .collect();
    assert_eq!(imgs.len(), 10);
    has(&imgs[0], "zero-byte");
    has(&imgs[1], "truncated JPEG");
    has(&imgs[2], "not listed in localization/places.lst");
    has(
        "places.lst",
        "line 4: expected `<image file name> <room label>`, found 1 field",
    );
    has("places.lst", "found 3 fields");
    has(&imgs[3], "unusable (line 4)");
    has(
        "places.lst",
        "label `kitchen` does not look like a COLD room label",
    );
    has("places.lst", "did you mean `1PO-A`");
    has("places.lst", "duplicate entry");
    has(&imgs[8], "different labels on lines [9, 12]");
    has(
        "places.lst",
        "names t1.000000_x0_y0_a0.jpeg, but omni_cam/ has no such image",
    );
    has(".DS_Store", "junk");
    has("Thumbs.db", "junk");
    has("frame_0001.jpeg", "file name does not parse");
    has("seq2_night2", "without omni_cam/");
    has("loop", "symbolic link loop");
    has("seq2_sunny2", "cannot read");
    has(
        "copies/cold-freiburg/part_a/seq2_cloudy3/omni_cam",
        "a copy of the sequence at",
    );

    let frames = coldforge::manifest::read_frames(&wd.join("m/frames.csv")).unwrap();
    // Accounting: every file of every omni_cam/ is a frame or a rejected file.
    // (The link loop is reported by walkdir and not followed twice.)
    let found = files_in_omni_cams(&t);
    assert_eq!(found, 53);
    let image_rejects = rej.iter().filter(|(f, _)| f.contains("/omni_cam/")).count();
    assert_eq!(
        frames.len() + image_rejects,
        found,
        "frames + rejected files = files found"
    );
    assert_contains!(out, &format!("from {found} files"));
    // The good frames of the damaged sequence: 10 - 9 bad ones (0..=6, 8) + the duplicate-line one (7) and 9.
    let cloudy3: Vec<_> = frames.iter().filter(|f| f.seq == "seq2_cloudy3").collect();
    assert_eq!(cloudy3.len(), 2, "{cloudy3:#?}");
    // CRLF, renamed and nested layouts are read in full.
    for (seq, lab) in [
        ("seq2_night1", "cold-freiburg"),
        ("seq2_sunny3", ""),
        ("seq2_cloudy2", ""),
    ] {
        let n: Vec<_> = frames.iter().filter(|f| f.seq == seq).collect();
        assert_eq!(n.len(), 10, "{seq}");
        assert!(n.iter().all(|f| f.lab == lab), "{seq}");
    }
    let keys: std::collections::BTreeSet<&str> = frames.iter().map(|f| f.key.as_str()).collect();
    assert_eq!(keys.len(), frames.len(), "keys are unique");
    assert!(keys.contains("seq2-sunny3-00000") && keys.contains("fr-a-seq2-night1-00009"));
    for row in csv_rows_as_json(&wd.join("m/rejects.csv"), "rejects.schema.json") {
        assert_schema_valid("rejects.schema.json", &row);
    }
}

#[test]
fn strict_turns_any_reject_into_an_error_naming_the_first() {
    let wd = Workdir::new();
    messy_tree(&wd);
    let err = wd.fails(&["ingest", "t", "--out", "m", "--strict"]);
    assert_contains!(err, "--strict");
    assert_contains!(err, "reject(s), the first:");
    assert!(
        !wd.join("m/frames.csv").exists(),
        "no frames.csv under --strict"
    );
    assert!(wd.join("m/rejects.csv").exists());
    wd.ok(&["synth", "--out", "clean", "--frames", "2"]);
    wd.ok(&["ingest", "clean", "--out", "m2", "--strict"]);
}

#[test]
fn an_unreadable_directory_is_a_reject_not_a_crash() {
    use std::os::unix::fs::PermissionsExt;
    let wd = Workdir::new();
    wd.ok(&["synth", "--out", "b", "--frames", "2"]);
    let locked = wd.join("b/cold-freiburg/part_b");
    fs::create_dir_all(locked.join("seq3_cloudy1/omni_cam")).unwrap();
    fs::set_permissions(&locked, fs::Permissions::from_mode(0o000)).unwrap();
    let readable_anyway = fs::read_dir(&locked).is_ok(); // root reads everything
    let out = wd.run(&["ingest", "b", "--out", "m"]);
    fs::set_permissions(&locked, fs::Permissions::from_mode(0o755)).unwrap();
    assert!(out.status.success());
    if !readable_anyway {
        let rej = rejects(&wd.join("m/rejects.csv"));
        assert!(
            rej.iter()
                .any(|(f, r)| f.contains("part_b") && r.contains("cannot read")),
            "{rej:?}"
        );
    }
}

#[test]
fn nothing_to_ingest_is_an_error() {
    let wd = Workdir::new();
    fs::create_dir_all(wd.join("empty/photos")).unwrap();
    assert_contains!(
        wd.fails(&["ingest", "empty", "--out", "m"]),
        "no COLD sequence found"
    );
    assert_contains!(
        wd.fails(&["ingest", "missing", "--out", "m"]),
        "missing: no such folder"
    );
}

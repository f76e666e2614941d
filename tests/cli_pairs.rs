//! `coldforge pairs`: labels recomputed from the manifests, shares, determinism, shards, errors.

use crate::util::{Workdir, assert_schema_valid, building_with_sets, csv_rows_as_json};
use std::collections::HashMap;
use std::path::Path;

/// key → (room, x, y) of a manifest, read with the csv crate alone.
fn poses(path: &Path) -> HashMap<String, (String, f64, f64)> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let h = r.headers().unwrap().clone();
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let (k, room, x, y) = (col("key"), col("room"), col("x"), col("y"));
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            (
                rec[k].to_string(),
                (
                    rec[room].to_string(),
                    rec[x].parse().unwrap(),
                    rec[y].parse().unwrap(),
                ),
            )
        })
        .collect()
}

fn rows(wd: &Workdir, file: &str) -> Vec<serde_json::Value> {
    let rows = csv_rows_as_json(&wd.join(file), "pairs.schema.json");
    for row in &rows {
        assert_schema_valid("pairs.schema.json", row);
    }
    rows
}

#[test]
fn labels_agree_with_the_manifest_and_the_share_converges() {
    let wd = Workdir::new();
    building_with_sets(&wd, "12");
    let set = poses(&wd.join("s/training1.csv"));
    let sets: serde_json::Value =
        serde_json::from_slice(&std::fs::read(wd.join("s/sets.json")).unwrap()).unwrap();
    let k_b = sets["k_b"].as_f64().unwrap();
    for task in ["room", "pose"] {
        let out = wd.ok(&[
            "pairs",
            "--from",
            "s/training1.csv",
            "--task",
            task,
            "--same",
            "0.3",
            "--count",
            "4000",
            "--out",
            "p.csv",
            "--json",
        ]);
        let summary: serde_json::Value = serde_json::from_str(&out).unwrap();
        let rows = rows(&wd, "p.csv");
        assert_eq!(rows.len(), 4000);
        let mut same = 0;
        for row in &rows {
            let (a, b) = (
                row["a_key"].as_str().unwrap(),
                row["b_key"].as_str().unwrap(),
            );
            let (ra, xa, ya) = &set[a];
            let (rb, xb, yb) = &set[b];
            assert_ne!(a, b, "no image is paired with itself");
            assert_eq!(
                (
                    row["a_room"].as_str().unwrap(),
                    row["b_room"].as_str().unwrap()
                ),
                (ra.as_str(), rb.as_str())
            );
            let d = ((xa - xb).powi(2) + (ya - yb).powi(2)).sqrt();
            assert!((row["distance_m"].as_f64().unwrap() - d).abs() < 1e-9);
            let expected = match (task, ra == rb) {
                ("room", true) => 0.0,
                (_, false) => 1.0,
                _ => d / k_b,
            };
            assert!(
                (row["label"].as_f64().unwrap() - expected).abs() < 1e-12,
                "{row}"
            );
            same += usize::from(ra == rb);
        }
        // The printed share is the achieved one, and it is P within sampling error.
        let share = same as f64 / 4000.0;
        assert_eq!(
            summary["epochs"][0]["same_room_share"].as_f64().unwrap(),
            share
        );
        let p = summary["expected_same_share"].as_f64().unwrap();
        assert!(
            (share - p).abs() < 4.0 * (p * (1.0 - p) / 4000.0).sqrt(),
            "{share} vs {p}"
        );
        assert_eq!(summary["k_b"].as_f64().unwrap(), k_b);
    }
}

#[test]
fn pairs_are_deterministic_per_seed_and_differ_per_epoch() {
    let wd = Workdir::new();
    building_with_sets(&wd, "6");
    let run = |seed: &str, out: &str| {
        wd.ok(&[
            "pairs",
            "--from",
            "s/training1.csv",
            "--epochs",
            "2",
            "--seed",
            seed,
            "--out",
            out,
        ]);
        std::fs::read(wd.join(out)).unwrap()
    };
    let a = run("5", "a.csv");
    assert_eq!(a, run("5", "b.csv"));
    assert_ne!(a, run("6", "c.csv"));
    let rows = rows(&wd, "a.csv");
    let n = poses(&wd.join("s/training1.csv")).len();
    // The default count is the set's size, per epoch.
    assert_eq!(rows.len(), 2 * n);
    let epoch = |e: i64| -> Vec<(String, String)> {
        rows.iter()
            .filter(|r| r["epoch"] == e)
            .map(|r| (r["a_key"].to_string(), r["b_key"].to_string()))
            .collect()
    };
    assert_eq!(epoch(0).len(), n);
    assert_ne!(epoch(0), epoch(1));
}

#[test]
fn shard_samples_inherit_their_source_and_pair_with_the_map_only_when_asked() {
    let wd = Workdir::new();
    building_with_sets(&wd, "6");
    crate::util::training_panoramas(&wd, "16x64");
    crate::util::small_shards(&wd);
    for row in csv_rows_as_json(&wd.join("sh/sources.csv"), "sources.schema.json") {
        assert_schema_valid("sources.schema.json", &row);
    }
    let samples: std::collections::BTreeSet<String> = crate::util::sidecar_keys(&wd.join("sh"))
        .into_iter()
        .collect();
    let sources = poses(&wd.join("p/panoramas.csv"));
    let map = poses(&wd.join("s/map.csv"));
    // Within the shard folder: both keys are samples, each with its source's room and position.
    wd.ok(&[
        "pairs",
        "--from",
        "sh",
        "--count",
        "2000",
        "--out",
        "within.csv",
    ]);
    for row in rows(&wd, "within.csv") {
        for side in ["a", "b"] {
            let key = row[format!("{side}_key")].as_str().unwrap();
            assert!(samples.contains(key), "{key} is a sample");
            let source = key.rsplit_once("-v").unwrap().0;
            assert_eq!(
                row[format!("{side}_room")].as_str().unwrap(),
                sources[source].0
            );
        }
    }
    // Against the map: the second image always comes from the map.
    wd.ok(&[
        "pairs",
        "--from",
        "sh",
        "--with",
        "s/map.csv",
        "--task",
        "pose",
        "--kb",
        "40",
        "--count",
        "2000",
        "--out",
        "vs-map.csv",
    ]);
    for row in rows(&wd, "vs-map.csv") {
        assert!(samples.contains(row["a_key"].as_str().unwrap()));
        let (room, x, y) = &map[row["b_key"].as_str().unwrap()];
        assert_eq!(row["b_room"].as_str().unwrap(), room);
        let source = &sources[row["a_key"].as_str().unwrap().rsplit_once("-v").unwrap().0];
        let d = ((source.1 - x).powi(2) + (source.2 - y).powi(2)).sqrt();
        let label = if source.0 == *room { d / 40.0 } else { 1.0 };
        assert!((row["label"].as_f64().unwrap() - label).abs() < 1e-12);
    }
}

#[test]
fn bad_sets_and_settings_fail_naming_the_problem() {
    let wd = Workdir::new();
    building_with_sets(&wd, "4");
    let header = "key,room,x,y\n";
    std::fs::write(wd.join("empty.csv"), header).unwrap();
    assert_contains!(
        wd.fails(&["pairs", "--from", "empty.csv", "--out", "p.csv"]),
        "empty.csv holds no images"
    );
    std::fs::write(
        wd.join("one.csv"),
        format!("{header}k1,CR-A,0,0\nk2,CR-A,1,0\n"),
    )
    .unwrap();
    assert_contains!(
        wd.fails(&["pairs", "--from", "one.csv", "--out", "p.csv"]),
        "has one room (CR-A)"
    );
    std::fs::write(
        wd.join("bad.csv"),
        format!("{header}k1,CR-A,0,0\nk2,KT-A,east,0\n"),
    )
    .unwrap();
    assert_contains!(
        wd.fails(&["pairs", "--from", "bad.csv", "--out", "p.csv"]),
        "bad.csv:3: column `x`"
    );
    let err = wd.fails(&[
        "pairs",
        "--from",
        "s/training1.csv",
        "--task",
        "pose",
        "--kb",
        "0.5",
        "--out",
        "p.csv",
    ]);
    assert_contains!(err, "K_b = 0.5 m is smaller than a distance within room");
    assert_contains!(err, "pose label would be above 1");
    assert_contains!(
        wd.fails(&[
            "pairs",
            "--from",
            "s/training1.csv",
            "--same",
            "80",
            "--out",
            "p.csv"
        ]),
        "same-room share 80: give a number from 0 to 1"
    );
    std::fs::create_dir_all(wd.join("notshards")).unwrap();
    assert_contains!(
        wd.fails(&["pairs", "--from", "notshards", "--out", "p.csv"]),
        "index.json"
    );
    assert!(
        !wd.join("p.csv").exists(),
        "no pair list is written on error"
    );
}

#[test]
fn bench_pairs_reports_both_tasks_under_its_schema() {
    let wd = Workdir::new();
    let out: serde_json::Value = serde_json::from_str(
        &wd.ok(&["--json", "bench", "pairs", "--count", "2000", "--runs", "2"]),
    )
    .unwrap();
    assert_schema_valid("bench-pairs.schema.json", &out);
    let items = out["items"].as_array().unwrap();
    for task in ["room task", "pose task"] {
        assert!(
            items
                .iter()
                .filter(|i| i["item"].as_str().unwrap().starts_with(task))
                .all(|i| i["pairs_per_s"].as_f64().unwrap() > 0.0),
            "{task}: {items:?}"
        );
    }
    assert_eq!(out["settings"]["count"], 2000);
}

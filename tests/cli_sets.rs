//! `coldforge sets`: the paper preset, definition files, errors.

use crate::util::{PAPER_SETS, Workdir, assert_schema_valid, csv_rows_as_json};
use coldforge::manifest::read_frames;

fn building(wd: &Workdir, frames: &str) {
    wd.ok(&["synth", "--out", "b", "--frames", frames]);
    wd.ok(&["ingest", "b", "--out", "m"]);
}

#[test]
fn paper_preset_on_a_small_building() {
    let wd = Workdir::new();
    building(&wd, "13");
    let out = wd.ok(&PAPER_SETS);
    assert_contains!(out, "K_b = ");
    let count = |name: &str| read_frames(&wd.join(format!("s/{name}.csv"))).unwrap();
    assert_eq!(count("training1").len(), 39);
    assert_eq!(
        count("map").len(),
        3,
        "every 5th of 13 frames: 1st, 6th, 11th"
    );
    assert_eq!(count("test1_cloudy").len(), 13);
    assert_eq!(count("test4").len(), 39);
    // The map is every 5th cloudy3 frame in time order.
    let cloudy3: Vec<_> = read_frames(&wd.join("m/frames.csv"))
        .unwrap()
        .into_iter()
        .filter(|f| f.seq == "seq2_cloudy3")
        .collect();
    let map = count("map");
    assert_eq!(
        map.iter().map(|f| f.time_us).collect::<Vec<_>>(),
        [cloudy3[0].time_us, cloudy3[5].time_us, cloudy3[10].time_us]
    );
    // Images resolve from the set folder; every row has the `set` column and validates.
    assert!(wd.join("s").join(&map[0].file).is_file());
    for row in csv_rows_as_json(&wd.join("s/map.csv"), "frames.schema.json") {
        assert_eq!(row["set"], "map");
        assert_schema_valid("frames.schema.json", &row);
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(wd.join("s/sets.json")).unwrap()).unwrap();
    assert_schema_valid("sets.schema.json", &summary);
    // K_b recomputed independently, by brute force over every frame.
    let all = read_frames(&wd.join("m/frames.csv")).unwrap();
    let brute = all
        .iter()
        .flat_map(|a| all.iter().map(move |b| (a.x - b.x).hypot(a.y - b.y)))
        .fold(0.0, f64::max);
    assert!((summary["k_b"].as_f64().unwrap() - brute).abs() < 1e-9);
    assert_eq!(summary["sets"][5]["name"], "test4");
    assert_eq!(
        summary["sets"][5]["sequences"],
        serde_json::json!(["seq2_cloudy2", "seq2_night2", "seq2_sunny2"])
    );
    let rooms: u64 = summary["sets"][0]["rooms"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(rooms, 39);
}

#[test]
fn a_definition_file_and_its_errors() {
    let wd = Workdir::new();
    building(&wd, "6");
    let def = r#"{"name": "mine", "sets": [
        {"name": "corridor", "sequences": ["seq2_cloudy3", "seq2_night1"], "rooms": ["CR-A"]},
        {"name": "sparse", "sequences": ["seq2_sunny2"], "every": 2}
    ]}"#;
    std::fs::write(wd.join("def.json"), def).unwrap();
    let def_value: serde_json::Value = serde_json::from_str(def).unwrap();
    assert_schema_valid("setdef.schema.json", &def_value);
    assert_schema_valid(
        "setdef.schema.json",
        &serde_json::from_str(coldforge::sets::PAPER).unwrap(),
    );
    wd.ok(&[
        "sets",
        "--manifests",
        "m",
        "--definition",
        "def.json",
        "--out",
        "s",
    ]);
    assert!(
        read_frames(&wd.join("s/corridor.csv"))
            .unwrap()
            .iter()
            .all(|f| f.room == "CR-A")
    );
    assert_eq!(read_frames(&wd.join("s/sparse.csv")).unwrap().len(), 3);

    std::fs::write(
        wd.join("bad.json"),
        r#"{"name": "x", "sets": [{"name": "a", "sequences": ["seq9_night9"]}]}"#,
    )
    .unwrap();
    assert_contains!(
        wd.fails(&[
            "sets",
            "--manifests",
            "m",
            "--definition",
            "bad.json",
            "--out",
            "s2"
        ]),
        "needs sequence seq9_night9"
    );
    std::fs::write(
        wd.join("typo.json"),
        "{\"name\": \"x\",\n \"sets\": [{\"name\": \"a\", \"sequence\": []}]}",
    )
    .unwrap();
    let err = wd.fails(&[
        "sets",
        "--manifests",
        "m",
        "--definition",
        "typo.json",
        "--out",
        "s2",
    ]);
    assert_contains!(err, "typo.json:2:");
    assert_contains!(err, "unknown field `sequence`");
    assert_contains!(
        wd.fails(&[
            "sets",
            "--manifests",
            "m",
            "--preset",
            "nope",
            "--out",
            "s2"
        ]),
        "unknown preset `nope`"
    );
    assert_contains!(
        wd.fails(&[
            "sets",
            "--manifests",
            "nowhere",
            "--preset",
            "paper",
            "--out",
            "s2"
        ]),
        "frames.csv"
    );
}

#[test]
fn a_missing_sequence_is_an_error_naming_it() {
    let wd = Workdir::new();
    building(&wd, "3");
    std::fs::remove_dir_all(wd.join("b/cold-freiburg/part_a/seq2_night2")).unwrap();
    wd.ok(&["ingest", "b", "--out", "m"]);
    let err = wd.fails(&PAPER_SETS);
    assert_contains!(err, "cold-freiburg/part_a/seq2_night2");
}

/// The paper's counts need the full-size building (about 2.5 minutes of rendering on 2 cores):
/// `cargo test --release -- --ignored paper_counts`.
#[test]
#[ignore]
fn paper_counts_on_a_full_size_building() {
    let wd = Workdir::new();
    wd.ok(&["synth", "--out", "b", "--scale", "1.0"]);
    wd.ok(&["ingest", "b", "--out", "m"]);
    wd.ok(&PAPER_SETS);
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(wd.join("s/sets.json")).unwrap()).unwrap();
    let counts: Vec<u64> = summary["sets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["count"].as_u64().unwrap())
        .collect();
    assert_eq!(counts, [8486, 556, 2595, 2707, 2114, 7416]);
}

//! The paper's single-CNN baseline: `coldforge train --objective classify` learns the rooms better than
//! always answering the most frequent one, and `localize --descriptor cnn` describes with its penultimate
//! layer through the same code path as every other descriptor.

use crate::util::{Workdir, assert_schema_valid, building_with_sets};
use serde_json::Value;

#[test]
fn a_room_classifier_learns_and_localizes_by_its_inner_layer() {
    let wd = Workdir::new();
    building_with_sets(&wd, "200");
    crate::util::training_panoramas(&wd, "32x128");
    for set in ["map", "test1_cloudy"] {
        wd.ok(&[
            "unwrap",
            "--manifest",
            &format!("s/{set}.csv"),
            "--calib",
            "b/synth.json",
            "--out",
            &format!("p-{set}"),
            "--size",
            "32x128",
        ]);
    }
    wd.ok(&[
        "train",
        "--objective",
        "classify",
        "--data",
        "p/panoramas.csv",
        "--arch",
        "simple1",
        "--input",
        "32x128",
        "--head",
        "96-64",
        "--pairs-per-epoch",
        "1200",
        "--epochs",
        "4",
        "--lr",
        "0.01",
        "--seed",
        "3",
        "--out",
        "cls",
    ]);
    let config: Value =
        serde_json::from_slice(&std::fs::read(wd.join("cls/config.json")).unwrap()).unwrap();
    assert_schema_valid("train-config.schema.json", &config);
    assert_eq!(config["objective"], "classify");
    let rooms = config["rooms"].as_array().unwrap().len();
    assert_eq!(rooms, 9);
    assert_eq!(config["model"]["head"], serde_json::json!([96, 64, 9]));

    let report: Value = serde_json::from_str(&wd.ok(&[
        "evaluate",
        "--model",
        "cls",
        "--data",
        "p-test1_cloudy/panoramas.csv",
        "--json",
    ]))
    .unwrap();
    assert_schema_valid("classify-eval.schema.json", &report);
    let accuracy = report["overall"]["accuracy"].as_f64().unwrap();
    let majority = report["majority_share"].as_f64().unwrap();
    assert!(
        accuracy > majority + 0.05,
        "accuracy {accuracy} against the majority room's share {majority}"
    );
    assert_eq!(report["conditions"]["cloudy"]["images"], 200);

    // As a descriptor: the penultimate layer (64 values), beside HOG, in the same report.
    let loc: Value = serde_json::from_str(&wd.ok(&[
        "localize",
        "--model",
        "cls",
        "--descriptor",
        "cnn,hog",
        "--map",
        "p-map/panoramas.csv",
        "--test",
        "p-test1_cloudy/panoramas.csv",
        "--out",
        "loc",
        "--json",
    ]))
    .unwrap();
    assert_schema_valid("localize.schema.json", &loc);
    assert_eq!(loc["methods"][0]["name"], "cls");
    assert_eq!(loc["methods"][0]["descriptor_size"], 64);
    assert_eq!(loc["methods"][1]["name"], "hog");
    assert_eq!(loc["methods"][0]["overall"]["queries"], 200);

    // A classifier without --descriptor cnn, cnn without a classifier, pairs for a classifier: refused.
    let e = wd.fails(&[
        "localize",
        "--model",
        "cls",
        "--map",
        "p-map/panoramas.csv",
        "--test",
        "p-test1_cloudy/panoramas.csv",
        "--out",
        "x",
    ]);
    assert_contains!(e, "add --descriptor cnn");
    let e = wd.fails(&[
        "localize",
        "--descriptor",
        "cnn",
        "--map",
        "p-map/panoramas.csv",
        "--test",
        "p-test1_cloudy/panoramas.csv",
        "--out",
        "x",
    ]);
    assert_contains!(e, "give its run folder with --model");
    let e = wd.fails(&[
        "evaluate",
        "--model",
        "cls",
        "--pairs",
        "p/panoramas.csv",
        "--data",
        "p/panoramas.csv",
    ]);
    assert_contains!(e, "is a room classifier");
}

#[test]
fn a_place_classifier_has_one_output_per_square_of_each_room_and_is_scored_by_room() {
    let wd = Workdir::new();
    building_with_sets(&wd, "200");
    crate::util::training_panoramas(&wd, "32x128");
    let train = |out: &str, extra: &[&str]| -> Vec<String> {
        let mut args: Vec<String> = [
            "train",
            "--data",
            "p/panoramas.csv",
            "--arch",
            "simple1",
            "--input",
            "32x128",
            "--head",
            "96-64",
            "--pairs-per-epoch",
            "1200",
            "--epochs",
            "4",
            "--lr",
            "0.01",
            "--seed",
            "3",
            "--imagenet",
            "--out",
            out,
        ]
        .map(String::from)
        .to_vec();
        args.extend(extra.iter().map(|s| s.to_string()));
        args
    };
    let args = train("places", &["--objective", "classify", "--place-cell", "2"]);
    let out = wd.ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    // The places, worked out here from the manifest's rooms and positions.
    let mut expected = std::collections::BTreeSet::new();
    let mut reader = csv::Reader::from_path(wd.join("p/panoramas.csv")).unwrap();
    let head = reader.headers().unwrap().clone();
    let col = |name: &str| head.iter().position(|h| h == name).unwrap();
    let (x, y, room) = (col("x"), col("y"), col("room"));
    for r in reader.records() {
        let r = r.unwrap();
        let cell = |i: usize| (r[i].parse::<f64>().unwrap() / 2.0).floor() as i64;
        expected.insert(format!("{}@{},{}", &r[room], cell(x), cell(y)));
    }
    assert_contains!(
        out,
        &format!("place classifier ({} places of 2 m × 2 m)", expected.len())
    );
    let config: Value =
        serde_json::from_slice(&std::fs::read(wd.join("places/config.json")).unwrap()).unwrap();
    assert_schema_valid("train-config.schema.json", &config);
    assert_eq!(config["place_cell"], 2.0);
    let classes: std::collections::BTreeSet<String> = config["rooms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    assert_eq!(classes, expected);
    assert_eq!(
        config["model"]["head"],
        serde_json::json!([96, 64, expected.len()])
    );

    // Scored by room: the training images' own rooms, against always answering the majority room.
    let report: Value = serde_json::from_str(&wd.ok(&[
        "evaluate",
        "--model",
        "places",
        "--data",
        "p/panoramas.csv",
        "--json",
    ]))
    .unwrap();
    assert_schema_valid("classify-eval.schema.json", &report);
    let accuracy = report["overall"]["accuracy"].as_f64().unwrap();
    let majority = report["majority_share"].as_f64().unwrap();
    assert!(
        accuracy > majority + 0.05,
        "room accuracy {accuracy} against the majority room's share {majority}"
    );

    // Not for a Siamese run, and a place needs a positive side.
    let args = train("x", &["--place-cell", "2"]);
    assert_contains!(
        wd.fails(&args.iter().map(String::as_str).collect::<Vec<_>>()),
        "--place-cell is for a classifier"
    );
    let args = train("x", &["--objective", "classify", "--place-cell", "0"]);
    assert_contains!(
        wd.fails(&args.iter().map(String::as_str).collect::<Vec<_>>()),
        "--place-cell 0: give the side of a place in metres"
    );
    assert!(!wd.join("x").exists());
}

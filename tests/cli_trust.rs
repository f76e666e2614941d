//! Nothing silently wrong (docs/reliability.md, "Exit 0 means whole"): every setting that changes an
//! output's bytes is recorded and checked when a run joins, resumes, merges or reuses a folder; an
//! output is kept only when it is what the run would write; no two inputs map to one output; malformed
//! values are usage errors before any work. Each test reproduces a case that once exited 0 with wrong or
//! mixed data.

use crate::cli_materialize::{materialize, materialize_args, sources};
use crate::util::{Workdir, tree};
use std::path::Path;

/// `b/synth.json`'s camera as a calibration file at 32 × 128, with its centre moved by `dx` pixels.
fn calibration(wd: &Workdir, name: &str, dx: f64) {
    let synth: serde_json::Value =
        serde_json::from_slice(&std::fs::read(wd.join("b/synth.json")).unwrap()).unwrap();
    let mut camera = synth["camera"].clone();
    camera["cx"] = (camera["cx"].as_f64().unwrap() + dx).into();
    camera["height"] = 32.into();
    camera["width"] = 128.into();
    std::fs::write(wd.join(name), serde_json::to_vec_pretty(&camera).unwrap()).unwrap();
}

/// `coldforge train` of Simple 1 at 16 × 64 over `p/panoramas.csv` into `out`, with `extra`.
fn train_simple1(wd: &Workdir, out: &str, extra: &[&str]) -> String {
    let mut args = vec![
        "train",
        "--out",
        out,
        "--data",
        "p/panoramas.csv",
        "--arch",
        "simple1",
        "--input",
        "16x64",
    ];
    args.extend_from_slice(extra);
    wd.ok(&args)
}

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// Case 1: workers of one folder given other calibrations are refused (the calibration is recorded in
/// materialize.json by content); a calibration beside a manifest of panoramas is refused, not ignored.
#[test]
fn workers_with_another_calibration_are_refused_and_an_unused_calib_is_an_error() {
    let wd = Workdir::new();
    sources(&wd);
    calibration(&wd, "c1.json", 0.0);
    calibration(&wd, "c2.json", 3.0);
    let omni = |out: &str, calib: &str, worker: &str| -> Vec<String> {
        [
            "materialize",
            "--plan",
            "plan.json",
            "--set",
            "m/frames.csv",
            "--calib",
            calib,
            "--out",
            out,
            "--shard-size",
            "16",
            "--worker",
            worker,
        ]
        .map(String::from)
        .to_vec()
    };
    wd.ok(&strs(&omni("mix", "c1.json", "0/2")));
    let config = json(&wd.join("mix/materialize.json"));
    assert_eq!(config["unwrap"]["filter"], "area");
    assert_eq!(config["unwrap"]["size"], serde_json::json!([32, 128]));
    let e = wd.fails(&strs(&omni("mix", "c2.json", "1/2")));
    assert_contains!(e, "holds another dataset");
    assert_contains!(e, "unwrapping calibration: sha256");
    // The same calibration by value (another file, other confidence) joins.
    let mut same = json(&wd.join("c1.json"));
    same["confidence"] = 0.9.into();
    std::fs::write(wd.join("c1-copy.json"), same.to_string()).unwrap();
    wd.ok(&strs(&omni("mix", "c1-copy.json", "1/2")));
    assert_contains!(wd.ok(&["verify", "mix"]), "verified");

    // Workers written apart with other calibrations cannot be merged either.
    wd.ok(&strs(&omni("apart", "c2.json", "1/2")));
    for entry in std::fs::read_dir(wd.join("apart")).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        if name.ends_with(".idx.json") || name.ends_with(".tar.zst") {
            let s: usize = name[6..12].parse().unwrap();
            if s % 2 == 1 {
                std::fs::copy(&path, wd.join("mix").join(&name)).unwrap();
            }
        }
    }
    assert_contains!(
        wd.fails(&["materialize", "--merge", "--out", "mix"]),
        "another materialize.json"
    );

    // --calib with a manifest of panoramas would not be used: an error, not a silent choice.
    let with_calib = materialize_args("x", &["--calib", "c1.json"]);
    assert_contains!(wd.fails(&with_calib), "would not be used");
    assert!(!wd.join("x/materialize.json").exists());
    // Shards from panoramas record the unwrapping their unwrap.json gives.
    materialize(&wd, "from-pano", &[]);
    let config = json(&wd.join("from-pano/materialize.json"));
    assert_eq!(config["unwrap"], {
        let u = json(&wd.join("p/unwrap.json"));
        serde_json::json!({
            "calibration_sha256": u["calibration_sha256"],
            "filter": u["filter"],
            "size": u["size"],
            "masks": u["masks"],
        })
    });
}

/// Cases 2 and 3: a panorama folder made otherwise is not reused as if it were this run's; two images of
/// one name are not unwrapped onto one file.
#[test]
fn unwrap_refuses_a_folder_made_otherwise_and_two_inputs_of_one_name() {
    let wd = Workdir::new();
    sources(&wd);
    let before = tree(&wd.join("p"));
    let again = |extra: &[&str]| {
        let mut args = vec![
            "unwrap",
            "--manifest",
            "m/frames.csv",
            "--calib",
            "b/synth.json",
            "--out",
            "p",
        ];
        args.extend_from_slice(extra);
        args.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    // The same settings: everything kept, nothing changed.
    assert_contains!(
        wd.ok(&strs(&again(&["--size", "32x128", "--filter", "area"]))),
        "0 panorama(s) 32×128 written, 18 already there"
    );
    assert_eq!(tree(&wd.join("p")), before);
    // Another size, another filter, another calibration: refused, naming both values.
    let e = wd.fails(&strs(&again(&["--filter", "area"])));
    assert_contains!(e, "size: 32×128 there, 128×512 in this run");
    let e = wd.fails(&strs(&again(&["--size", "32x128"])));
    assert_contains!(e, "filter: Area there, Bilinear in this run");
    assert_eq!(tree(&wd.join("p")), before);
    // Without a record (an older folder, files put there by hand), each kept file is checked by size.
    std::fs::remove_file(wd.join("p/unwrap.json")).unwrap();
    assert_contains!(
        wd.fails(&strs(&again(&["--size", "16x64", "--filter", "area"]))),
        "is 32×128, but this run makes 16×64 panoramas"
    );
    // --force rewrites them and records what it made.
    wd.ok(&strs(&again(&["--size", "16x64", "--force"])));
    let u = json(&wd.join("p/unwrap.json"));
    assert_eq!(u["size"], serde_json::json!([16, 64]));
    assert_eq!(u["filter"], "bilinear");
    crate::util::assert_schema_valid("unwrap.schema.json", &u);
    let png = image::open(
        wd.join("p").join(
            std::fs::read_dir(wd.join("p"))
                .unwrap()
                .map(|e| e.unwrap().file_name().into_string().unwrap())
                .find(|n| n.ends_with(".png"))
                .unwrap(),
        ),
    )
    .unwrap();
    assert_eq!((png.width(), png.height()), (64, 16));

    // Two images named frame.jpeg in two folders would both become frame.png.
    let frames: Vec<_> = std::fs::read_dir(wd.join("b/cold-freiburg/part_a/seq2_cloudy2/omni_cam"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    for (dir, frame) in ["a", "c"].iter().zip(&frames) {
        std::fs::create_dir_all(wd.join(dir)).unwrap();
        std::fs::copy(frame, wd.join(dir).join("frame.jpeg")).unwrap();
    }
    let e = wd.fails(&[
        "unwrap",
        "--calib",
        "b/synth.json",
        "--out",
        "two",
        "a/frame.jpeg",
        "c/frame.jpeg",
    ]);
    assert_contains!(e, "would both be written to");
    assert!(!wd.join("two/frame.png").exists());
}

/// Case 4: a shard damaged after a finished run is not "kept" by the next run: it is written again,
/// with a warning, and the folder verifies.
#[test]
fn a_damaged_shard_is_written_again_not_kept() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "s", &[]);
    let whole = tree(&wd.join("s"));
    let shard = wd.join("s/train-000002.tar.zst");
    let bytes = std::fs::read(&shard).unwrap();
    std::fs::write(&shard, &bytes[..bytes.len() / 2]).unwrap();
    let out = wd.run(&materialize_args("s", &[]));
    assert!(out.status.success());
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert_contains!(stdout, "1 shard(s) written, 5 kept");
    assert_contains!(stderr, "train-000002.tar.zst");
    assert_contains!(stderr, "written again");
    assert_eq!(tree(&wd.join("s")), whole);
    // The same size with other bytes: found by the checksum.
    let mut flipped = bytes.clone();
    let middle = flipped.len() / 2;
    flipped[middle] ^= 0x55;
    std::fs::write(&shard, &flipped).unwrap();
    let stderr = String::from_utf8_lossy(&wd.run(&materialize_args("s", &[])).stderr).into_owned();
    assert_contains!(stderr, "SHA-256");
    assert_eq!(tree(&wd.join("s")), whole);
    assert_contains!(wd.ok(&["verify", "s"]), "verified");
}

/// Case 5: two copies of a sequence — a broken one (no places.lst) found first, and the same sequence
/// in another layout — give that sequence's frames once, from the intact copy.
#[test]
fn ingest_takes_the_intact_copy_of_a_sequence_once() {
    let wd = Workdir::new();
    wd.ok(&["synth", "--out", "b", "--frames", "3"]);
    wd.ok(&["ingest", "b", "--out", "alone"]);
    let alone = std::fs::read_to_string(wd.join("alone/frames.csv")).unwrap();
    let seq = "b/cold-freiburg/part_a/seq2_cloudy2";
    let copy = |to: &str| {
        let to = wd.join(to);
        for sub in ["omni_cam", "localization"] {
            std::fs::create_dir_all(to.join(sub)).unwrap();
            for e in std::fs::read_dir(wd.join(seq).join(sub)).unwrap() {
                let p = e.unwrap().path();
                std::fs::copy(&p, to.join(sub).join(p.file_name().unwrap())).unwrap();
            }
        }
    };
    // A broken copy in the same layout, given first.
    copy("broken/cold-freiburg/part_a/seq2_cloudy2");
    std::fs::remove_file(
        wd.join("broken/cold-freiburg/part_a/seq2_cloudy2/localization/places.lst"),
    )
    .unwrap();
    // An intact copy in a flat layout (no lab or part folders).
    copy("flat/seq2_cloudy2");
    let out = wd.ok(&["ingest", "broken", "b", "flat", "--out", "m"]);
    assert_contains!(out, "18 frames");
    let frames = std::fs::read_to_string(wd.join("m/frames.csv")).unwrap();
    let keys = |text: &str| -> Vec<String> {
        text.lines()
            .skip(1)
            .map(|l| l.split(',').next().unwrap().to_string())
            .collect()
    };
    assert_eq!(keys(&frames), keys(&alone));
    let rejects = std::fs::read_to_string(wd.join("m/rejects.csv")).unwrap();
    assert_contains!(
        rejects,
        "which is ingested instead of this copy (without places.lst"
    );
    assert!(
        rejects
            .lines()
            .any(|l| l.starts_with("../flat/seq2_cloudy2")),
        "{rejects}"
    );
    // --strict refuses the mix outright.
    assert_contains!(
        wd.fails(&["ingest", "broken", "b", "--out", "m2", "--strict"]),
        "--strict"
    );
}

/// Case 6: a plan template without its closing parenthesis is refused on load, as `apply` refuses the
/// recipe.
#[test]
fn a_template_without_its_closing_parenthesis_is_refused() {
    let wd = Workdir::new();
    sources(&wd);
    std::fs::write(
        wd.join("plan.json"),
        r#"{"name": "bad", "groups": [{"recipe": "rotate(10..350", "count": 2}]}"#,
    )
    .unwrap();
    assert_contains!(
        wd.fails(&materialize_args("s", &[])),
        "one closing parenthesis"
    );
    assert!(!wd.join("s").exists());
    assert_contains!(
        wd.usage_error(&["apply", "--recipe", "rotate(10", "in.png", "out.png"]),
        "rotate"
    );
}

/// Case 18: a key longer than a tar header can hold is an error naming the manifest's line, not a
/// panic.
#[test]
fn a_key_too_long_for_a_tar_header_is_an_error_naming_the_row() {
    let wd = Workdir::new();
    sources(&wd);
    let text = std::fs::read_to_string(wd.join("p/panoramas.csv")).unwrap();
    let first_key = text
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .to_string();
    let long = format!("{first_key}-{}", "x".repeat(90));
    std::fs::write(
        wd.join("p/panoramas.csv"),
        text.replacen(&format!("\n{first_key},"), &format!("\n{long},"), 1),
    )
    .unwrap();
    let e = wd.fails(&materialize_args("s", &[]));
    assert_contains!(e, "p/panoramas.csv:2: column `key`");
    assert_contains!(e, "at most 80 bytes");
    assert!(!e.contains("panicked"), "{e}");
}

/// Case 11: malformed values are usage errors (exit 2) before any work.
#[test]
fn malformed_values_are_usage_errors() {
    let wd = Workdir::new();
    for args in [
        &["train", "--out", "r", "--data", "x.csv", "--input", "32x"][..],
        &[
            "unwrap", "--calib", "c.json", "--out", "o", "--size", "12", "a.jpeg",
        ],
        &[
            "materialize",
            "--plan",
            "small",
            "--set",
            "x.csv",
            "--out",
            "o",
            "--worker",
            "0/x",
        ],
        &[
            "materialize",
            "--plan",
            "small",
            "--set",
            "x.csv",
            "--out",
            "o",
            "--worker",
            "2/2",
        ],
        &["train", "--out", "r", "--data", "x.csv", "--pool", "4by16"],
        &[
            "train", "--out", "r", "--data", "x.csv", "--head", "500-abc",
        ],
        &[
            "train",
            "--out",
            "r",
            "--data",
            "x.csv",
            "--max-memory",
            "lots",
        ],
        &["sets", "--manifests", "m", "--out", "s"],
        &[
            "localize",
            "--descriptor",
            "hog",
            "--map",
            "m.csv",
            "--test",
            "t.csv",
            "--out",
            "o",
            "--size",
            "1x1",
        ],
        &["bench", "train", "--input", "128x512,32"],
    ] {
        wd.usage_error(args);
        assert!(!wd.join("o").exists() && !wd.join("r").exists(), "{args:?}");
    }
}

/// Case 10: `--json` is honoured by get, materialize --merge and train.
#[test]
fn json_is_printed_by_get_merge_and_train() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "s", &["--worker", "0/2"]);
    materialize(&wd, "s", &["--worker", "1/2"]);
    let merged: serde_json::Value =
        serde_json::from_str(&wd.ok(&["--json", "materialize", "--merge", "--out", "s"])).unwrap();
    assert_eq!(merged["samples"], 90);
    assert_eq!(merged["shards"], 6);
    let key = crate::util::sidecar_keys(&wd.join("s"))[0].clone();
    let got: serde_json::Value =
        serde_json::from_str(&wd.ok(&["--json", "get", "s", &key, "--out", "x.jpg"])).unwrap();
    assert_eq!(got["key"], key.as_str());
    assert_eq!(got["metadata"], "x.json");
    assert_eq!(
        got["bytes"].as_u64().unwrap(),
        std::fs::metadata(wd.join("x.jpg")).unwrap().len()
    );
    let trained: serde_json::Value = serde_json::from_str(&wd.ok(&[
        "--json",
        "train",
        "--out",
        "r",
        "--data",
        "s",
        "--arch",
        "simple1",
        "--input",
        "16x64",
        "--epochs",
        "1",
        "--pairs-per-epoch",
        "32",
    ]))
    .unwrap();
    assert_eq!(trained["epochs_done"], 1);
    assert_eq!(trained["finished"], true);
}

/// Case 12: `get --regenerate` of a folder made from omni frames takes the calibration it advises, and
/// checks it against the one the folder records.
#[test]
fn get_regenerates_from_omni_frames_with_the_recorded_calibration() {
    let wd = Workdir::new();
    sources(&wd);
    calibration(&wd, "c1.json", 0.0);
    calibration(&wd, "c2.json", 3.0);
    wd.ok(&[
        "materialize",
        "--plan",
        "plan.json",
        "--set",
        "m/frames.csv",
        "--calib",
        "c1.json",
        "--out",
        "s",
        "--shard-size",
        "16",
    ]);
    let key = crate::util::sidecar_keys(&wd.join("s"))[0].clone();
    let get = |calib: Option<&str>| {
        let mut args = vec![
            "get",
            "s",
            &key,
            "--out",
            "x.jpg",
            "--regenerate",
            "m/frames.csv",
        ];
        if let Some(c) = calib {
            args.extend(["--calib", c]);
        }
        args.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    let e = wd.fails(&strs(&get(None)));
    assert_contains!(e, "give the calibration");
    assert_contains!(
        wd.ok(&strs(&get(Some("c1.json")))),
        "identical to the stored bytes"
    );
    assert_contains!(
        wd.fails(&strs(&get(Some("c2.json")))),
        "calibration: sha256"
    );
}

/// verify names a shard index.json does not list and a missing materialize.json; a folder without
/// index.json is explained, not a bare "No such file or directory"; one line per damaged shard.
#[test]
fn verify_names_strays_and_a_missing_config_and_groups_damage_by_shard() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "s", &[]);
    std::fs::copy(
        wd.join("s/train-000001.tar.zst"),
        wd.join("s/train-000099.tar.zst"),
    )
    .unwrap();
    let e = wd.fails_with(3, &["verify", "s"]);
    assert_contains!(
        e,
        "train-000099.tar.zst: a shard file index.json does not list"
    );
    std::fs::remove_file(wd.join("s/train-000099.tar.zst")).unwrap();
    std::fs::rename(wd.join("s/materialize.json"), wd.join("materialize.json")).unwrap();
    assert_contains!(wd.fails_with(3, &["verify", "s"]), "materialize.json: ");
    std::fs::rename(wd.join("materialize.json"), wd.join("s/materialize.json")).unwrap();
    // A truncated shard: one line for it, its samples counted.
    let shard = wd.join("s/train-000002.tar.zst");
    let bytes = std::fs::read(&shard).unwrap();
    std::fs::write(&shard, &bytes[..bytes.len() / 3]).unwrap();
    let e = wd.fails_with(3, &["verify", "s"]);
    let lines: Vec<&str> = e
        .lines()
        .filter(|l| l.starts_with("train-000002"))
        .collect();
    assert!(
        lines.len() <= 3,
        "one line per problem of the shard, not one per sample:\n{e}"
    );
    assert_contains!(e, "damaged sample(s), the first");
    std::fs::remove_file(wd.join("s/index.json")).unwrap();
    assert_contains!(wd.fails(&["verify", "s"]), "is not a finished shard folder");
}

/// Junk files an operating system leaves are listed and ignored, so they do not fail --strict; a
/// sequence that gives no frame is said loudly.
#[test]
fn ingest_ignores_junk_under_strict_and_warns_of_a_sequence_without_frames() {
    let wd = Workdir::new();
    wd.ok(&["synth", "--out", "b", "--frames", "3"]);
    let seq = wd.join("b/cold-freiburg/part_a/seq2_cloudy2");
    std::fs::write(seq.join("omni_cam/.DS_Store"), b"junk").unwrap();
    wd.ok(&["ingest", "b", "--out", "m", "--strict"]);
    assert_contains!(
        std::fs::read_to_string(wd.join("m/rejects.csv")).unwrap(),
        "junk file left by the operating system; ignored"
    );
    std::fs::remove_file(seq.join("localization/places.lst")).unwrap();
    let out = wd.run(&["ingest", "b", "--out", "m2"]);
    assert!(out.status.success());
    assert_contains!(
        String::from_utf8_lossy(&out.stderr),
        "warning: seq2_cloudy2 at"
    );
    assert_contains!(String::from_utf8_lossy(&out.stderr), ": 0 frames");
    wd.fails(&["ingest", "b", "--out", "m3", "--strict"]);
}

/// localize counts a query image once in its overall figures however many test sets hold it, and warns
/// of test sets that share images or hold map images.
#[test]
fn localize_counts_a_shared_query_once_and_warns_of_overlaps() {
    let wd = Workdir::new();
    crate::util::building_with_sets(&wd, "200");
    let run = |tests: &[&str]| {
        let mut args = vec![
            "--json",
            "localize",
            "--descriptor",
            "gist",
            "--calib",
            "b/synth.json",
            "--map",
            "s/map.csv",
            "--out",
            "loc",
            "--test",
        ];
        args.extend_from_slice(tests);
        let out = wd.run(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        crate::util::assert_schema_valid("localize.schema.json", &report);
        (report, String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let (alone, _) = run(&["s/test1_cloudy.csv"]);
    let (twice, stderr) = run(&["s/test1_cloudy.csv", "s/test4.csv"]);
    let (four, _) = run(&["s/test4.csv"]);
    let queries = |r: &serde_json::Value| r["methods"][0]["overall"]["queries"].clone();
    assert_eq!(
        queries(&twice),
        queries(&four),
        "{}",
        twice["methods"][0]["overall"]
    );
    assert_ne!(queries(&twice), queries(&alone));
    assert_contains!(stderr, "warning: test sets test1_cloudy and test4 share");
    let (with_map, stderr) = run(&["s/map.csv"]);
    assert_contains!(stderr, "shares");
    assert_contains!(stderr, "with the map");
    assert_eq!(with_map["warnings"].as_array().unwrap().len(), 1);
    // A rerun with other methods leaves no picture of the last run's.
    assert!(wd.join("loc/cdf-gist.png").is_file());
    wd.ok(&[
        "localize",
        "--descriptor",
        "hog",
        "--calib",
        "b/synth.json",
        "--map",
        "s/map.csv",
        "--out",
        "loc",
        "--test",
        "s/test1_cloudy.csv",
    ]);
    assert!(wd.join("loc/cdf-hog.png").is_file());
    assert!(!wd.join("loc/cdf-gist.png").exists() && !wd.join("loc/building-gist.png").exists());

    // sets rerun with another definition: the folder holds exactly the sets its sets.json lists.
    std::fs::write(
        wd.join("t2.json"),
        r#"{"name": "t2", "sets": [{"name": "training2_source", "sequences": ["seq2_cloudy3"]}]}"#,
    )
    .unwrap();
    wd.ok(&[
        "sets",
        "--manifests",
        "m",
        "--definition",
        "t2.json",
        "--out",
        "s",
    ]);
    let mut csvs: Vec<String> = std::fs::read_dir(wd.join("s"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".csv"))
        .collect();
    csvs.sort();
    assert_eq!(csvs, ["training2_source.csv"]);
}

/// Case 15: writers create a missing parent folder rather than failing on a temporary's name.
#[test]
fn apply_and_export_create_missing_folders() {
    let wd = Workdir::new();
    sources(&wd);
    let pano = std::fs::read_dir(wd.join("p"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "png"))
        .unwrap();
    wd.ok(&[
        "apply",
        "--recipe",
        "rotate(10)",
        pano.to_str().unwrap(),
        "out/deep/y.png",
    ]);
    assert!(wd.join("out/deep/y.png").is_file());
    train_simple1(&wd, "r", &["--epochs", "0"]);
    wd.ok(&["export", "--model", "r", "--out", "a/new/x.safetensors"]);
    assert!(wd.join("a/new/x.safetensors").is_file() && wd.join("a/new/x.json").is_file());
}

/// `train --help` gives the defaults a user needs to know what a run does; case 16: `bench train` says
/// that its default pool is not the one `train` trains with.
#[test]
fn train_help_gives_the_epochs_default_and_bench_train_names_its_pool() {
    let wd = Workdir::new();
    assert_contains!(wd.ok(&["train", "--help"]), "Epochs in all [default: 5]");
    let help = wd.ok(&["bench", "train", "--help"]).replace('\n', " ");
    assert_contains!(help, "it is not `train`'s default (none)");
}

/// `--keep-checkpoints N` keeps the latest N epochs' checkpoints and the initial weights', and a resume
/// may set it.
#[test]
fn keep_checkpoints_keeps_the_latest_and_the_initial_weights() {
    let wd = Workdir::new();
    sources(&wd);
    train_simple1(
        &wd,
        "r",
        &[
            "--pairs-per-epoch",
            "16",
            "--epochs",
            "3",
            "--keep-checkpoints",
            "1",
        ],
    );
    let names = || {
        let mut v: Vec<String> = std::fs::read_dir(wd.join("r/checkpoints"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        v.sort();
        v
    };
    assert_eq!(names(), ["epoch-000.bpk", "epoch-003.bpk"]);
    wd.ok(&[
        "train",
        "--out",
        "r",
        "--resume",
        "--epochs",
        "5",
        "--keep-checkpoints",
        "2",
    ]);
    assert_eq!(names(), ["epoch-000.bpk", "epoch-004.bpk", "epoch-005.bpk"]);
    assert_eq!(json(&wd.join("r/config.json"))["keep_checkpoints"], 2);
    crate::util::assert_schema_valid("train-config.schema.json", &json(&wd.join("r/config.json")));
}

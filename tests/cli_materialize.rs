//! `coldforge materialize`, `verify`, `get`: shards, determinism, resume, workers, corruption, interop.

use crate::util::{Workdir, assert_schema_valid, tree};
use std::path::Path;
use std::process::Command;

const PLAN: &str = r#"{"name": "mini", "groups": [
    {"recipe": "brightness(35..=75); rotate(10..350)", "count": 2},
    {"recipe": "light(shape=circle|square|trapezoid, cx=any, cy=any, size=15..=40, peak=100|160, sign=+1|-1)", "count": 2},
    {"recipe": "contrast(1.2..1.5); blur", "count": 1}
]}"#;

/// 18 panoramas of 32 × 128 in `p/panoramas.csv` and the plan in `plan.json`.
fn sources(wd: &Workdir) {
    wd.ok(&["synth", "--out", "b", "--frames", "3"]);
    wd.ok(&["ingest", "b", "--out", "m"]);
    wd.ok(&[
        "unwrap",
        "--manifest",
        "m/frames.csv",
        "--calib",
        "b/synth.json",
        "--out",
        "p",
        "--size",
        "32x128",
        "--filter",
        "area",
    ]);
    std::fs::write(wd.join("plan.json"), PLAN).unwrap();
}

fn materialize(wd: &Workdir, out: &str, extra: &[&str]) -> String {
    let mut args = vec![
        "materialize",
        "--plan",
        "plan.json",
        "--set",
        "p/panoramas.csv",
        "--out",
        out,
        "--shard-size",
        "16",
    ];
    args.extend_from_slice(extra);
    wd.ok(&args)
}

#[test]
fn shards_verify_read_by_key_and_regenerate() {
    let wd = Workdir::new();
    sources(&wd);
    let out = materialize(&wd, "s", &[]);
    assert_contains!(out, "18 sources × 5 variants = 90 samples in 6 shards");
    wd.ok(&["verify", "s"]);
    let index: serde_json::Value =
        serde_json::from_slice(&std::fs::read(wd.join("s/index.json")).unwrap()).unwrap();
    assert_schema_valid("index.schema.json", &index);
    assert_eq!(index["total"], 90);
    // Each shard is one zstd stream holding one tar in WebDataset layout, and mixes sources.
    let all =
        zstd::decode_all(std::fs::File::open(wd.join("s/train-000000.tar.zst")).unwrap()).unwrap();
    let mut archive = tar::Archive::new(&all[..]);
    let mut names = Vec::new();
    for e in archive.entries().unwrap() {
        let mut e = e.unwrap();
        let name = e.path().unwrap().to_string_lossy().into_owned();
        if name.ends_with(".json") {
            let mut text = String::new();
            std::io::Read::read_to_string(&mut e, &mut text).unwrap();
            let meta: serde_json::Value = serde_json::from_str(&text).unwrap();
            assert_schema_valid("sample.schema.json", &meta);
            assert_eq!(format!("{}.json", meta["key"].as_str().unwrap()), name);
        }
        names.push(name);
    }
    assert_eq!(names.len(), 32);
    let sources_in_shard: std::collections::BTreeSet<String> = names
        .iter()
        .map(|n| n.rsplit_once("-v").unwrap().0.to_string())
        .collect();
    assert!(sources_in_shard.len() >= 8, "{sources_in_shard:?}");
    // get writes exactly the stored bytes, and regenerating the sample alone gives them again.
    let key = names[0].trim_end_matches(".jpg").to_string();
    let out = wd.ok(&[
        "get",
        "s",
        &key,
        "--out",
        "one.jpg",
        "--regenerate",
        "p/panoramas.csv",
    ]);
    assert_contains!(out, "identical to the stored bytes");
    let img = image::open(wd.join("one.jpg")).unwrap();
    assert_eq!((img.width(), img.height()), (128, 32));
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(wd.join("one.json")).unwrap()).unwrap();
    assert_eq!(meta["key"], key.as_str());
    assert_eq!(meta["plan"], "mini");
    assert_contains!(
        wd.fails(&["get", "s", "nope", "--out", "x.jpg"]),
        "no sample with key `nope`"
    );
}

#[test]
fn bytes_do_not_depend_on_threads_and_other_codecs_decode() {
    let wd = Workdir::new();
    sources(&wd);
    // --threads is global: it may follow the subcommand.
    materialize(&wd, "a", &["--threads", "1"]);
    materialize(&wd, "b2", &["--threads", "2"]);
    assert!(
        tree(&wd.join("a")) == tree(&wd.join("b2")),
        "1 and 2 threads give the same bytes"
    );
    for codec in ["png", "npy"] {
        materialize(&wd, codec, &["--codec", codec]);
        wd.ok(&["verify", codec]);
    }
}

#[test]
fn a_killed_run_resumes_to_the_same_bytes() {
    let wd = Workdir::new();
    sources(&wd);
    // The paper plan on 18 small panoramas: 6336 samples in 99 shards, long enough to be killed mid-run.
    let args = [
        "--threads",
        "1",
        "materialize",
        "--plan",
        "paper",
        "--set",
        "p/panoramas.csv",
        "--shard-size",
        "64",
        "--out",
    ];
    let mut child = Command::new(env!("CARGO_BIN_EXE_coldforge"))
        .args(args)
        .arg("k")
        .current_dir(wd.path())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while !wd.join("k/train-000001.tar.zst").exists() && started.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !wd.join("k/index.json").exists(),
        "the run was killed before it finished"
    );
    let out = wd.ok(&[&args[..], &["k"]].concat());
    assert_contains!(out, "kept");
    wd.ok(&[&args[..], &["whole"]].concat());
    let finished = |dir: &str| {
        tree(&wd.join(dir))
            .into_iter()
            .filter(|(p, _)| {
                !p.to_string_lossy().ends_with(".building")
                    && !p.to_string_lossy().contains("tmp-coldforge")
            })
            .collect::<Vec<_>>()
    };
    assert!(
        finished("k") == tree(&wd.join("whole")),
        "resumed run = uninterrupted run"
    );
    // A half-written shard left under its temporary name is simply rewritten.
    std::fs::remove_file(wd.join("whole/train-000002.tar.zst")).unwrap();
    std::fs::write(
        wd.join("whole/train-000002.tar.zst.building"),
        b"half a shard",
    )
    .unwrap();
    wd.ok(&[&args[..], &["whole"]].concat());
    assert!(
        finished("whole")
            == tree(&wd.join("k"))
                .into_iter()
                .filter(|(p, _)| !p.to_string_lossy().ends_with(".building"))
                .collect::<Vec<_>>()
    );
    wd.ok(&["verify", "whole"]);
}

#[test]
fn workers_and_merge_give_the_single_run() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "one", &[]);
    for k in 0..3 {
        let out = materialize(&wd, "many", &["--worker", &format!("{k}/3")]);
        if k < 2 {
            assert_contains!(out, "waits for the other workers");
        }
    }
    wd.ok(&["materialize", "--merge", "--out", "many"]);
    assert!(
        tree(&wd.join("one")) == tree(&wd.join("many")),
        "3 workers + merge = one run"
    );
    assert_contains!(
        wd.fails(&[
            "materialize",
            "--plan",
            "plan.json",
            "--set",
            "p/panoramas.csv",
            "--out",
            "x",
            "--worker",
            "3/3"
        ]),
        "0 ≤ K < N"
    );
    // Another plan into the same folder is refused.
    assert_contains!(
        wd.fails(&[
            "materialize",
            "--plan",
            "paper",
            "--set",
            "p/panoramas.csv",
            "--out",
            "one",
            "--shard-size",
            "16"
        ]),
        "another dataset"
    );
    assert_contains!(
        wd.fails(&[
            "materialize",
            "--plan",
            "plan.json",
            "--set",
            "m/frames.csv",
            "--out",
            "y"
        ]),
        "no `panorama` column"
    );
}

#[test]
fn verify_reports_every_kind_of_damage() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "s", &[]);
    let index: serde_json::Value =
        serde_json::from_slice(&std::fs::read(wd.join("s/index.json")).unwrap()).unwrap();
    // A flipped byte in the middle of a sample of shard 1.
    let (key, loc) = index["samples"]
        .as_object()
        .unwrap()
        .iter()
        .find(|(_, v)| v[0] == 1)
        .unwrap();
    let (off, len) = (loc[1].as_u64().unwrap(), loc[2].as_u64().unwrap());
    let path = wd.join("s/train-000001.tar.zst");
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[(off + len / 2) as usize] ^= 0x01;
    std::fs::write(&path, bytes).unwrap();
    // A truncated shard and a missing one.
    let t = wd.join("s/train-000002.tar.zst");
    let b = std::fs::read(&t).unwrap();
    std::fs::write(&t, &b[..b.len() / 3]).unwrap();
    std::fs::remove_file(wd.join("s/train-000003.tar.zst")).unwrap();
    let err = wd.fails(&["verify", "s"]);
    assert_contains!(err, format!("train-000001.tar.zst {key}:"));
    assert_contains!(err, "train-000001.tar.zst: SHA-256 differs");
    assert_contains!(err, "train-000002.tar.zst");
    assert_contains!(err, "train-000003.tar.zst: missing");
    assert_contains!(
        wd.fails(&["get", "s", key, "--out", "x.jpg"]),
        "does not decompress"
    );
    assert_contains!(wd.fails(&["verify", "nowhere"]), "index.json");
}

#[test]
fn interop_tar_and_python_webdataset_read_the_shards() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "s", &[]);
    let tar = Command::new("tar")
        .args(["--zstd", "-tf", "s/train-000000.tar.zst"])
        .current_dir(wd.path())
        .output()
        .unwrap();
    assert!(
        tar.status.success(),
        "{}",
        String::from_utf8_lossy(&tar.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&tar.stdout).lines().count(), 32);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/interop_webdataset.py");
    let py = Command::new("python3")
        .arg(&script)
        .arg(wd.join("s"))
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "python3 tests/interop_webdataset.py failed (needs `pip install webdataset numpy pillow`; .ci/run installs them):\n{}{}",
        String::from_utf8_lossy(&py.stdout),
        String::from_utf8_lossy(&py.stderr)
    );
    assert_contains!(String::from_utf8_lossy(&py.stdout), "read 90 samples");
}

#[test]
fn a_full_disk_fails_clearly_and_the_next_run_completes() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "clean", &[]);
    // Shard 2's temporary file leads to /dev/full: every write to it fails with "no space left".
    std::fs::create_dir_all(wd.join("full")).unwrap();
    std::os::unix::fs::symlink(
        "/dev/full",
        wd.join("full/train-000002.tar.zst.tmp-coldforge"),
    )
    .unwrap();
    let err = wd.fails(&[
        "materialize",
        "--plan",
        "plan.json",
        "--set",
        "p/panoramas.csv",
        "--out",
        "full",
        "--shard-size",
        "16",
    ]);
    assert_contains!(err, "train-000002.tar.zst.tmp-coldforge");
    assert_contains!(err.to_lowercase(), "no space left");
    assert!(
        !wd.join("full/index.json").exists(),
        "no index after a failed run"
    );
    assert!(
        !wd.join("full/train-000002.tar.zst").exists(),
        "no shard 2 under its final name"
    );
    assert!(
        !wd.join("full/train-000002.tar.zst.tmp-coldforge").exists(),
        "the temporary file is cleaned up"
    );
    // With space again, the same command completes, and the result is the clean run's.
    materialize(&wd, "full", &[]);
    wd.ok(&["verify", "full"]);
    assert!(tree(&wd.join("full")) == tree(&wd.join("clean")));
}

#[test]
fn omni_frames_are_unwrapped_on_the_fly_with_calib() {
    let wd = Workdir::new();
    wd.ok(&["synth", "--out", "b", "--frames", "2"]);
    wd.ok(&["ingest", "b", "--out", "m"]);
    std::fs::write(wd.join("plan.json"), PLAN).unwrap();
    let out = wd.ok(&[
        "materialize",
        "--plan",
        "plan.json",
        "--set",
        "m/frames.csv",
        "--calib",
        "b/synth.json",
        "--out",
        "s",
        "--shard-size",
        "16",
    ]);
    assert_contains!(out, "12 sources × 5 variants = 60 samples");
    wd.ok(&["verify", "s"]);
    // The samples are of the calibration's panorama size.
    let index: serde_json::Value =
        serde_json::from_slice(&std::fs::read(wd.join("s/index.json")).unwrap()).unwrap();
    let key = index["samples"]
        .as_object()
        .unwrap()
        .keys()
        .next()
        .unwrap()
        .clone();
    wd.ok(&["get", "s", &key, "--out", "one.jpg"]);
    let img = image::open(wd.join("one.jpg")).unwrap();
    assert_eq!((img.width(), img.height()), (512, 128));
}

#[test]
fn plan_files_validate_and_bad_ones_are_clear_errors() {
    let wd = Workdir::new();
    sources(&wd);
    let plan: serde_json::Value = serde_json::from_str(PLAN).unwrap();
    assert_schema_valid("plan.schema.json", &plan);
    assert_schema_valid(
        "plan.schema.json",
        &serde_json::to_value(coldforge::plan::Plan::paper()).unwrap(),
    );
    let try_plan = |name: &str, text: &str| {
        std::fs::write(wd.join(name), text).unwrap();
        wd.fails(&[
            "materialize",
            "--plan",
            name,
            "--set",
            "p/panoramas.csv",
            "--out",
            "x",
        ])
    };
    assert_contains!(
        try_plan(
            "a.json",
            "{\"name\": \"a\",\n \"groups\": [{\"recipe\": \"blur\", \"cnt\": 1}]}"
        ),
        "a.json:2:"
    );
    assert_contains!(
        try_plan(
            "b.json",
            r#"{"name": "b", "groups": [{"recipe": "blurr", "count": 1}]}"#
        ),
        "group 1 `blurr`: drawn recipe is invalid: unknown effect"
    );
    assert_contains!(
        try_plan(
            "c.json",
            r#"{"name": "c", "groups": [{"recipe": "brightness(9..=1)", "count": 1}]}"#
        ),
        "lo ≤ hi"
    );
    assert_contains!(
        try_plan("d.json", r#"{"name": "d", "groups": []}"#),
        "no variants"
    );
    assert_contains!(
        wd.fails(&[
            "materialize",
            "--plan",
            "nope",
            "--set",
            "p/panoramas.csv",
            "--out",
            "x"
        ]),
        "unknown plan `nope`"
    );
}

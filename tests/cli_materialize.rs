//! `coldforge materialize`, `verify`, `get`: shards, workers, corruption, interop (kills, full disks
//! and the determinism sweep: `reliability.rs`).

use crate::util::{Workdir, assert_schema_valid, python, tool_or_skip, tree};
use std::path::Path;
use std::process::Command;

const PLAN: &str = r#"{"name": "mini", "groups": [
    {"recipe": "brightness(35..=75); rotate(10..350)", "count": 2},
    {"recipe": "light(shape=circle|square|trapezoid, cx=any, cy=any, size=15..=40, peak=100|160, sign=+1|-1)", "count": 2},
    {"recipe": "contrast(1.2..1.5); blur", "count": 1}
]}"#;

/// 18 panoramas of 32 × 128 in `p/panoramas.csv` and the plan in `plan.json`.
pub(crate) fn sources(wd: &Workdir) {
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

/// The arguments of a materialize run of `plan.json` over `p/panoramas.csv` into `out`, shards of 16.
pub(crate) fn materialize_args<'a>(out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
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
    args
}

pub(crate) fn materialize(wd: &Workdir, out: &str, extra: &[&str]) -> String {
    wd.ok(&materialize_args(out, extra))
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
fn other_codecs_verify() {
    // (Threads and workers: reliability::determinism_sweep_threads_and_workers_give_identical_bytes.)
    let wd = Workdir::new();
    sources(&wd);
    for codec in ["png", "npy"] {
        materialize(&wd, codec, &["--codec", codec]);
        wd.ok(&["verify", codec]);
    }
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
fn interop_tar_and_python_webdataset_read_the_shards() {
    let wd = Workdir::new();
    sources(&wd);
    let zstd = Command::new("zstd").arg("--version").output().is_ok();
    if !tool_or_skip("zstd", zstd, "Debian: apt-get install zstd") {
        return;
    }
    let Some(python) = python() else { return };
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
    let py = Command::new(&python)
        .arg(&script)
        .arg(wd.join("s"))
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "{} tests/interop_webdataset.py failed (scripts/test installs requirements-test.txt into .venv):\n{}{}",
        python.display(),
        String::from_utf8_lossy(&py.stdout),
        String::from_utf8_lossy(&py.stderr)
    );
    assert_contains!(String::from_utf8_lossy(&py.stdout), "read 90 samples");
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

#[test]
fn a_folder_of_another_format_version_is_refused_by_name() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "s", &[]);
    let index = wd.join("s/index.json");
    let text = std::fs::read_to_string(&index).unwrap();
    assert_contains!(text, "\"format\":\"coldforge-shards/1\"");
    std::fs::write(
        &index,
        text.replace("coldforge-shards/1", "coldforge-shards/9"),
    )
    .unwrap();
    for args in [
        vec!["verify", "s"],
        vec!["get", "s", "any", "--out", "x.jpg"],
    ] {
        let e = wd.fails(&args);
        assert_contains!(
            e,
            "format `coldforge-shards/9`, but this coldforge reads `coldforge-shards/1`"
        );
        assert_contains!(e, "s/index.json");
    }
}

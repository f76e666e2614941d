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
    let (mut names, mut rooms, mut cls) =
        (Vec::new(), Vec::new(), std::collections::BTreeMap::new());
    for e in archive.entries().unwrap() {
        let mut e = e.unwrap();
        let name = e.path().unwrap().to_string_lossy().into_owned();
        let mut text = String::new();
        if name.ends_with(".json") {
            std::io::Read::read_to_string(&mut e, &mut text).unwrap();
            let meta: serde_json::Value = serde_json::from_str(&text).unwrap();
            assert_schema_valid("sample.schema.json", &meta);
            let key = meta["key"].as_str().unwrap().to_string();
            assert_eq!(format!("{key}.json"), name);
            rooms.push((key, meta["room"].as_str().unwrap().to_string()));
        } else if let Some(key) = name.strip_suffix(".cls") {
            std::io::Read::read_to_string(&mut e, &mut text).unwrap();
            cls.insert(key.to_string(), text);
        }
        names.push(name);
    }
    // 16 samples of KEY.jpg, KEY.json and KEY.cls (the room's position in index.json's classes).
    assert_eq!(names.len(), 48);
    let classes: Vec<&str> = index["config"]["classes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_str().unwrap())
        .collect();
    assert!(classes.len() >= 2 && classes.is_sorted(), "{classes:?}");
    for (key, room) in &rooms {
        let want = classes.iter().position(|c| c == room).unwrap();
        assert_eq!(cls[key], want.to_string(), "{key} in {room}");
    }
    assert_eq!(rooms.len(), 16);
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
    assert_eq!(String::from_utf8_lossy(&tar.stdout).lines().count(), 48);
    assert_contains!(
        read_with_webdataset(&python, &wd.join("s")),
        "read 90 samples"
    );
}

/// Runs tests/interop_webdataset.py on a shard folder; its output.
fn read_with_webdataset(python: &Path, dir: &Path) -> String {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/interop_webdataset.py");
    let py = Command::new(python).arg(&script).arg(dir).output().unwrap();
    assert!(
        py.status.success(),
        "{} tests/interop_webdataset.py failed (scripts/test installs requirements-test.txt into .venv):\n{}{}",
        python.display(),
        String::from_utf8_lossy(&py.stdout),
        String::from_utf8_lossy(&py.stderr)
    );
    String::from_utf8_lossy(&py.stdout).into_owned()
}

#[test]
fn plain_tar_shards_hold_the_same_samples_and_are_read_by_tar_webdataset_and_wids() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "z", &[]);
    let out = materialize(&wd, "t", &["--container", "tar"]);
    assert_contains!(out, "90 samples in 6 shards");
    wd.ok(&["verify", "t"]);
    let json = |p: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(wd.join(p)).unwrap()).unwrap()
    };
    let (z, t) = (json("z/index.json"), json("t/index.json"));
    assert_schema_valid("index.schema.json", &t);
    assert_eq!(t["config"]["container"], "tar");
    assert!(
        z["config"].get("container").is_none(),
        "the default is left unwritten"
    );
    assert_eq!(t["shards"][0]["name"], "train-000000.tar");
    // The same keys, and the same image bytes and metadata, in either container.
    let keys: Vec<&String> = t["samples"].as_object().unwrap().keys().collect();
    assert_eq!(
        keys,
        z["samples"].as_object().unwrap().keys().collect::<Vec<_>>()
    );
    for key in keys.iter().step_by(17) {
        wd.ok(&["get", "t", key, "--out", "t.jpg"]);
        wd.ok(&["get", "z", key, "--out", "z.jpg"]);
        assert_eq!(
            std::fs::read(wd.join("t.jpg")).unwrap(),
            std::fs::read(wd.join("z.jpg")).unwrap()
        );
        assert_eq!(
            std::fs::read(wd.join("t.json")).unwrap(),
            std::fs::read(wd.join("z.json")).unwrap()
        );
    }
    // The wids index beside index.json: every shard in order, with its count and size.
    let wids = json("t/shardindex.json");
    assert_schema_valid("wids-index.schema.json", &wids);
    for (w, s) in wids["shardlist"]
        .as_array()
        .unwrap()
        .iter()
        .zip(t["shards"].as_array().unwrap())
    {
        assert_eq!(
            (&w["url"], &w["nsamples"], &w["filesize"]),
            (&s["name"], &s["samples"], &s["bytes"])
        );
    }
    assert!(!wd.join("z/shardindex.json").exists());
    // Plain tar lists it with no decompressor.
    let tar = Command::new("tar")
        .args(["-tf", "t/train-000000.tar"])
        .current_dir(wd.path())
        .output()
        .unwrap();
    assert!(
        tar.status.success(),
        "{}",
        String::from_utf8_lossy(&tar.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&tar.stdout).lines().count(), 48);
    // pairs and train read it as they read the zstd container.
    let pairs = |dir: &str| {
        let out = format!("{dir}-pairs.csv");
        wd.ok(&[
            "pairs", "--from", dir, "--count", "40", "--seed", "4", "--out", &out,
        ]);
        std::fs::read(wd.join(out)).unwrap()
    };
    assert_eq!(pairs("t"), pairs("z"));
    let trained = wd.ok(&[
        "train",
        "--data",
        "t",
        "--arch",
        "simple1",
        "--input",
        "16x64",
        "--epochs",
        "1",
        "--pairs-per-epoch",
        "16",
        "--out",
        "run-t",
    ]);
    assert_contains!(trained, "epoch 1: loss");
    // A damaged byte in a plain-tar shard is found by verify, naming the shard.
    let path = wd.join("t/train-000002.tar");
    let good = std::fs::read(&path).unwrap();
    let mut raw = good.clone();
    raw[700] ^= 0x10;
    std::fs::write(&path, raw).unwrap();
    assert_contains!(wd.fails_with(3, &["verify", "t"]), "train-000002.tar");
    std::fs::write(&path, good).unwrap();
    // Python: webdataset straight from the files and wids through shardindex.json.
    let Some(python) = python() else { return };
    let said = read_with_webdataset(&python, &wd.join("t"));
    assert_contains!(said, "read 90 samples");
    assert_contains!(said, "wids read 90 samples");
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

/// `--worker slurm` and `--worker k8s/N` take the worker from a Slurm array's or a Kubernetes Indexed
/// Job's environment: three workers so started (an array numbered from 1 included) give the single
/// run's folder; outside such a job the variable is named.
#[test]
fn workers_from_slurm_and_kubernetes_environments_give_the_single_runs_bytes() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "single", &[]);
    let with_env = |worker: &str, vars: &[(&str, &str)]| {
        let out = Command::new(env!("CARGO_BIN_EXE_coldforge"))
            .args(materialize_args("env", &["--worker", worker]))
            .envs(vars.iter().copied())
            .current_dir(wd.path())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let array = [
        ("SLURM_ARRAY_TASK_MIN", "1"),
        ("SLURM_ARRAY_TASK_COUNT", "3"),
    ];
    with_env(
        "slurm",
        &[&array[..], &[("SLURM_ARRAY_TASK_ID", "1")]].concat(),
    );
    with_env("k8s/3", &[("JOB_COMPLETION_INDEX", "1")]);
    with_env(
        "slurm",
        &[&array[..], &[("SLURM_ARRAY_TASK_ID", "3")]].concat(),
    );
    assert!(tree(&wd.join("env")) == tree(&wd.join("single")));
    let outside = Command::new(env!("CARGO_BIN_EXE_coldforge"))
        .args(materialize_args("x", &["--worker", "k8s/3"]))
        .env_remove("JOB_COMPLETION_INDEX")
        .current_dir(wd.path())
        .output()
        .unwrap();
    assert_eq!(outside.status.code(), Some(1));
    assert_contains!(
        String::from_utf8_lossy(&outside.stderr),
        "JOB_COMPLETION_INDEX"
    );
}

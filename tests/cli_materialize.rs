//! `coldforge materialize`, `verify`, `get`: shards, workers, corruption, interop (kills, full disks
//! and the determinism sweep: `reliability.rs`).

use crate::util::{Workdir, assert_schema_valid, python, run_python, tool_or_skip, tree};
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
    // A name its own metadata would overwrite, or JPEG bytes named .png: refused, nothing written.
    for bad in ["x.json", "x.png"] {
        assert_contains!(wd.fails(&["get", "s", &key, "--out", bad]), "name it .jpg");
        assert!(!wd.join(bad).exists(), "{bad}");
    }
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
        wd.usage_error(&[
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
    run_python(python, "tests/interop_webdataset.py", &[dir])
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
    let keys = crate::util::sidecar_keys(&wd.join("t"));
    assert_eq!(keys.len(), 90);
    assert_eq!(keys, crate::util::sidecar_keys(&wd.join("z")));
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
    let key = crate::util::sidecar_keys(&wd.join("s"))[0].clone();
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
    assert_contains!(text, "\"format\":\"coldforge-shards/2\"");
    std::fs::write(
        &index,
        text.replace("coldforge-shards/2", "coldforge-shards/9"),
    )
    .unwrap();
    // The key table records the folder's format too (the same tag, in its header).
    let keys = wd.join("s/index.keys");
    let mut table = std::fs::read(&keys).unwrap();
    let at = table
        .windows(18)
        .position(|w| w == b"coldforge-shards/2")
        .expect("the table's header holds the format tag");
    table[at + 17] = b'9';
    std::fs::write(&keys, table).unwrap();
    for (args, file) in [
        (vec!["verify", "s"], "s/index.json"),
        (vec!["get", "s", "any", "--out", "x.jpg"], "s/index.keys"),
    ] {
        let e = wd.fails(&args);
        assert_contains!(
            e,
            "format `coldforge-shards/9`, but this coldforge reads `coldforge-shards/2`"
        );
        assert_contains!(e, file);
    }
}

/// A folder indexed before the key table existed (its index.json listing every key, no index.keys): the
/// readers say how to index it again, and `materialize --merge` does so from the sidecars; a damaged or
/// missing table is found by verify, and a sidecar that lists another dataset's keys is refused by merge.
#[test]
fn a_folder_indexed_by_an_older_coldforge_is_reindexed_by_merge() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "s", &[]);
    let reference = tree(&wd.join("s"));
    let index = wd.join("s/index.json");
    let mut old: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&index).unwrap()).unwrap();
    old["samples"] = serde_json::json!({"x-v000": [0, 0, 100]});
    std::fs::write(&index, serde_json::to_vec(&old).unwrap()).unwrap();
    std::fs::remove_file(wd.join("s/index.keys")).unwrap();
    let e = wd.fails(&["verify", "s"]);
    assert_contains!(e, "written by an older coldforge");
    assert_contains!(e, "coldforge materialize --merge --out s");
    let key = crate::util::sidecar_keys(&wd.join("s"))[0].clone();
    let e = wd.fails(&["get", "s", &key, "--out", "x.jpg"]);
    assert_contains!(e, "index.keys is missing");
    assert_contains!(e, "coldforge materialize --merge --out s");
    wd.ok(&["materialize", "--merge", "--out", "s"]);
    assert!(
        tree(&wd.join("s")) == reference,
        "merge rewrites both files as they were"
    );
    wd.ok(&["get", "s", &key, "--out", "x.jpg"]);
    // A table cut short is refused as it is opened; verify says so and how to rebuild it.
    let keys = wd.join("s/index.keys");
    let table = std::fs::read(&keys).unwrap();
    std::fs::write(&keys, &table[..table.len() - 24]).unwrap();
    let e = wd.fails_with(3, &["verify", "s"]);
    assert_contains!(e, "index.keys: ");
    assert_contains!(e, "but its header promises 90 records");
    assert_contains!(
        wd.fails(&["get", "s", &key, "--out", "x.jpg"]),
        "index.keys"
    );
    // Two records swapped: the order check (lookups would miss).
    let mut swapped = table.clone();
    let (a, b) = (56, 56 + 24);
    let first: Vec<u8> = swapped[a..a + 24].to_vec();
    swapped.copy_within(b..b + 24, a);
    swapped[b..b + 24].copy_from_slice(&first);
    std::fs::write(&keys, &swapped).unwrap();
    assert_contains!(
        wd.fails_with(3, &["verify", "s"]),
        "index.keys: its records are out of order"
    );
    std::fs::write(&keys, &table).unwrap();
    wd.ok(&["verify", "s"]);
    // A sidecar listing another dataset's key: merge refuses it, naming it, and verify blames the key.
    let sidecar = wd.join("s/train-000002.idx.json");
    let text = std::fs::read_to_string(&sidecar).unwrap();
    let listed = crate::util::sidecar_keys(&wd.join("s"));
    let in_two: serde_json::Value = serde_json::from_str(&text).unwrap();
    let first = in_two["samples"][0][0].as_str().unwrap().to_string();
    assert!(listed.contains(&first));
    std::fs::write(&sidecar, text.replace(&first, "elsewhere-v000")).unwrap();
    let e = wd.fails(&["materialize", "--merge", "--out", "s"]);
    assert_contains!(e, "train-000002.idx.json");
    assert_contains!(e, "lists elsewhere-v000 where the dataset puts");
    assert_contains!(
        wd.fails_with(3, &["verify", "s"]),
        "train-000002.tar.zst: 3 damaged sample(s), the first elsewhere-v000: its sidecar lists elsewhere-v000 where the dataset puts"
    );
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

/// `bench index` (docs/performance.md, "index"): a small simulated table, looked up in process and by
/// `coldforge get` children; the report follows its schema and says what it measured.
#[test]
fn bench_index_reports_lookups_in_a_simulated_table() {
    let wd = Workdir::new();
    let out = wd.ok(&[
        "bench",
        "index",
        "--records",
        "20000",
        "--real",
        "4",
        "--absent",
        "20",
        "--get-runs",
        "1",
        "--pairs",
        "500",
        "--out",
        "bi",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_schema_valid("bench-index.schema.json", &v);
    assert_eq!(v["records"], 20000);
    // --out keeps the folder it measured: its table is the size reported, the records' worth at least.
    let table = std::fs::metadata(wd.path().join("bi/index.keys"))
        .unwrap()
        .len();
    assert_eq!(table, v["table_bytes"].as_u64().unwrap());
    assert!(table >= 20000 * 24, "{table} bytes for 20000 records");
    assert!(v["get_warm_ms"].as_f64().is_some() && v["get_evicted_ms"].as_f64().is_some());
    // The pair run: 57 sources of 352 variants are the fewest that make 20,000 samples, and its pair
    // list holds the pairs asked for, each of two of those samples.
    assert_eq!(v["pairs"]["sources"], 57);
    assert_eq!(v["pairs"]["samples"], 57 * 352);
    let list = std::fs::read_to_string(wd.path().join("bi/pairs.csv")).unwrap();
    let rows: Vec<&str> = list.lines().skip(1).collect();
    assert_eq!(rows.len(), 500);
    for row in rows {
        let f: Vec<&str> = row.split(',').collect();
        for key in &f[1..3] {
            let (source, v) = key.rsplit_once("-v").unwrap();
            let n: usize = source.strip_prefix("src-").unwrap().parse().unwrap();
            assert!(n < 57 && v.parse::<usize>().unwrap() < 352, "{row}");
        }
    }
}

/// Shards do not depend on the CPU's vector extensions: with COLDFORGE_PORTABLE=1 every effect and the
/// unwrapper take their portable paths, and the shards of every codec are the bytes of a run that uses
/// what this CPU has (docs/shards.md, "Same bytes on every CPU").
#[test]
fn the_portable_paths_write_the_same_shards_as_the_vector_ones_for_every_codec() {
    let wd = Workdir::new();
    wd.ok(&["synth", "--out", "b", "--frames", "3"]);
    wd.ok(&["ingest", "b", "--out", "m"]);
    let coldforge = |portable: Option<&str>, args: &[&str]| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_coldforge"));
        c.current_dir(wd.path()).args(args);
        if let Some(v) = portable {
            c.env("COLDFORGE_PORTABLE", v);
        }
        c.output().unwrap()
    };
    for codec in ["jpg", "png", "npy"] {
        let (fast, slow) = (format!("fast-{codec}"), format!("portable-{codec}"));
        for (out, portable) in [(&fast, None), (&slow, Some("1"))] {
            // The small plan has every effect with a vector path (sharpen, blur, saturation), and the
            // frames are unwrapped (bilinear) on the way in.
            let o = coldforge(
                portable,
                &[
                    "materialize",
                    "--plan",
                    "small",
                    "--set",
                    "m/frames.csv",
                    "--calib",
                    "b/synth.json",
                    "--codec",
                    codec,
                    "--shard-size",
                    "32",
                    "--quiet",
                    "--out",
                    out,
                ],
            );
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        }
        let (a, b) = (tree(&wd.join(&fast)), tree(&wd.join(&slow)));
        assert!(a.len() > 4, "{codec}: {} files", a.len());
        assert!(a == b, "{codec}: the portable run's shards differ");
    }
    // A value the switch does not know is refused before any work.
    let o = coldforge(Some("yes"), &["verify", "fast-jpg"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("COLDFORGE_PORTABLE=yes: use 1"));
}

/// `bench materialize` (docs/performance.md): one source's 352 images written to `--out`, a report
/// that follows its schema and counts the bytes on disk; a second run into the same folder is refused
/// (materialize would resume the finished dataset and time no work).
#[test]
fn bench_materialize_reports_a_whole_run_and_refuses_a_used_folder() {
    let wd = Workdir::new();
    let args = [
        "--json",
        "bench",
        "materialize",
        "--sources",
        "1",
        "--codec",
        "jpg",
        "--out",
        "bm",
    ];
    let v: serde_json::Value = serde_json::from_str(&wd.ok(&args)).unwrap();
    assert_schema_valid("bench-materialize.schema.json", &v);
    assert_eq!(v["images"], 352);
    assert_eq!(v["images_written"], 352);
    let on_disk: u64 = std::fs::read_dir(wd.join("bm"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(".tar.zst"))
        .map(|p| std::fs::metadata(p).unwrap().len())
        .sum();
    let per_image = v["bytes_per_image"].as_f64().unwrap();
    assert!(
        (per_image * 352.0 - on_disk as f64).abs() < 1.0,
        "{per_image} bytes/image, {on_disk} bytes of shards"
    );
    wd.ok(&["verify", "bm"]);
    let err = wd.fails(&args);
    assert_contains!(err, "bm");
    assert_contains!(err, "not empty");
}

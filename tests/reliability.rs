//! Hardening (docs/reliability.md): materialize killed at random moments and resumed, a disk that fills
//! up (a real tmpfs, and an injected write error at every file materialize writes), damaged shards met by
//! `verify`, `get` and the trainer, the same bytes whatever the threads and workers, and eight workers
//! started together on one folder.

use crate::cli_materialize::{materialize, materialize_args, sources};
use crate::util::{Workdir, tool_or_skip, tree};
use rand::Rng as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The soak's dataset: the paper plan (352 variants) over 18 panoramas, 99 shards of 64, on one thread.
const SOAK: [&str; 11] = [
    "--threads",
    "1",
    "materialize",
    "--plan",
    "paper",
    "--set",
    "p/panoramas.csv",
    "--shard-size",
    "64",
    "--quiet",
    "--out",
];

/// Every file under `dir` that is not a temporary, with its bytes (none before the folder exists: a
/// run killed at once).
fn finals(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    if !dir.exists() {
        return Vec::new();
    }
    tree(dir)
        .into_iter()
        .filter(|(p, _)| !p.to_string_lossy().contains("tmp-coldforge"))
        .collect()
}

/// Asserts that every file of `dir` under its final name is the reference's file, byte for byte: an
/// interrupted or failed run may leave work undone, never a damaged or different file.
fn nothing_damaged(dir: &Path, reference: &[(PathBuf, Vec<u8>)], when: &str) {
    for (path, bytes) in finals(dir) {
        let want = reference.iter().find(|(p, _)| *p == path);
        assert!(
            want.is_some_and(|(_, b)| *b == bytes),
            "{when}: {} is not the uninterrupted run's file",
            path.display()
        );
    }
}

#[test]
fn soak_materialize_killed_at_random_moments_resumes_to_identical_bytes() {
    let kills: usize = std::env::var("COLDFORGE_SOAK_KILLS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    let wd = Workdir::new();
    sources(&wd);
    let t = Instant::now();
    wd.ok(&[&SOAK[..], &["whole"]].concat());
    let whole_s = t.elapsed().as_secs_f64();
    let reference = tree(&wd.join("whole"));
    // A run with nothing left to do: the start-up every resume pays (reading the sources, checking shards).
    let t = Instant::now();
    wd.ok(&[&SOAK[..], &["whole"]].concat());
    let startup_s = t.elapsed().as_secs_f64().min(whole_s / 2.0);
    // Kill moments uniform in [S/2, S + 4(T − S)R/3(L + 2)] for L kills still to land, R the share of the
    // work still to do, T the uninterrupted run's time and S the start-up: each run gets through about
    // 2R/3(L + 2) of the work (the K runs through about three quarters of it), so kills land all through it
    // (and some during start-up). Recomputed before each run from the shards done, and no run can finish
    // what is left unless the machine runs over twice as fast as when T was measured (other tests that
    // ran beside it finishing): the K kills land before the work is done.
    let done = |dir: &Path| {
        (0..99)
            .filter(|s| dir.join(format!("train-{s:06}.idx.json")).exists())
            .count()
    };
    let window = |landed: usize, done: usize| {
        let left = (99 - done.min(98)) as f64 / 99.0;
        startup_s / 2.0
            ..startup_s + 4.0 * (whole_s - startup_s) * left / (3.0 * (kills - landed + 2) as f64)
    };
    let mut progress = Vec::new();
    let mut rng = coldforge::seed::rng(2026);
    let (mut landed, mut runs) = (0, 0);
    // The folder being killed into. A machine faster than the windows expect (or one that was slowed
    // while T was measured) may finish a folder before every kill has landed: that folder is checked and
    // the soak goes on in a fresh one, so the K kills land whatever the machine's speed.
    let (mut folders, mut dir) = (1, "k".to_string());
    while landed < kills {
        runs += 1;
        assert!(runs < kills * 4, "{landed} kills landed in {runs} runs");
        let moment = rng.random_range(window(landed, done(&wd.join(&dir))));
        let mut child = Command::new(env!("CARGO_BIN_EXE_coldforge"))
            .args(SOAK)
            .arg(&dir)
            .current_dir(wd.path())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_secs_f64(moment));
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap(); // SIGKILL
            child.wait().unwrap();
            landed += 1;
            nothing_damaged(&wd.join(&dir), &reference, &format!("after kill {landed}"));
            progress.push(done(&wd.join(&dir)));
        } else {
            let out = child.wait_with_output().unwrap();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            assert!(
                tree(&wd.join(&dir)) == reference,
                "{dir}, finished after {landed} kills in all: the uninterrupted run's bytes"
            );
            folders += 1;
            dir = format!("k{folders}");
        }
    }
    wd.ok(&[&SOAK[..], &[&dir]].concat());
    assert!(
        tree(&wd.join(&dir)) == reference,
        "after {landed} kills and resumes: the uninterrupted run's bytes, and no temporaries left"
    );
    wd.ok(&["verify", &dir]);
    eprintln!(
        "soak: {landed} SIGKILLs survived over {runs} runs in {folders} folder(s) (one run: {whole_s:.2} s, start-up {startup_s:.3} s); shards done at each kill: {progress:?} of 99"
    );
}

/// SIGTERM (a scheduler's stop) or SIGINT at seeded moments: materialize finishes the shard in hand,
/// exits 1 saying that a rerun resumes, leaves no temporary and nothing damaged, and the rerun gives the
/// uninterrupted run's bytes.
#[test]
fn materialize_stopped_by_a_signal_says_so_and_the_rerun_resumes() {
    let wd = Workdir::new();
    sources(&wd);
    wd.ok(&[&SOAK[..], &["whole"]].concat());
    let reference = tree(&wd.join("whole"));
    let mut rng = coldforge::seed::rng(15);
    for (round, signal) in [15, 2, 15].into_iter().enumerate() {
        let out = format!("s{round}");
        let child = Command::new(env!("CARGO_BIN_EXE_coldforge"))
            .args(SOAK)
            .arg(&out)
            .current_dir(wd.path())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // After the first shard is complete, a further seeded 0–150 ms.
        let t = Instant::now();
        while !wd.join(&out).join("train-000000.idx.json").exists() && t.elapsed().as_secs() < 60 {
            std::thread::sleep(Duration::from_millis(5));
        }
        std::thread::sleep(Duration::from_millis(rng.random_range(0..150)));
        crate::util::send_signal(&child, signal);
        let done = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&done.stderr);
        if done.status.success() {
            // The run was done before the signal came: nothing to check but the bytes.
            assert!(tree(&wd.join(&out)) == reference);
            continue;
        }
        assert_eq!(done.status.code(), Some(1), "signal {signal}: {err}");
        assert!(
            err.contains("interrupted") && err.contains("rerun the same command"),
            "{err}"
        );
        assert!(!wd.join(&out).join("index.json").exists());
        let left: Vec<_> = tree(&wd.join(&out))
            .into_iter()
            .filter(|(p, _)| p.to_string_lossy().contains("tmp-coldforge"))
            .collect();
        assert!(left.is_empty(), "signal {signal}: a temporary left");
        nothing_damaged(&wd.join(&out), &reference, &format!("signal {signal}"));
        wd.ok(&[&SOAK[..], &[out.as_str()]].concat());
        assert!(
            tree(&wd.join(&out)) == reference,
            "signal {signal}: the rerun's bytes"
        );
    }
}

/// A tmpfs mounted on a folder (root only), unmounted when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(dir: &Path, bytes: u64) -> Option<Tmpfs> {
        std::fs::create_dir_all(dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={bytes}"), "tmpfs"])
            .arg(dir)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Tmpfs(dir.to_path_buf()))
    }

    fn resize(&self, bytes: u64) {
        let status = Command::new("mount")
            .args(["-o", &format!("remount,size={bytes}")])
            .arg(&self.0)
            .status()
            .unwrap();
        assert!(status.success());
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_tmpfs_that_fills_up_fails_clearly_and_the_next_run_with_space_completes() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "clean", &[]);
    let reference = tree(&wd.join("clean"));
    let size: u64 = reference.iter().map(|(_, b)| b.len() as u64).sum();
    // Half the dataset's size: tmpfs counts whole pages, so it fills part-way through.
    let disk = Tmpfs::mount(&wd.join("full"), size / 2);
    if !tool_or_skip(
        "tmpfs",
        disk.is_some(),
        "mounting one needs root; the /dev/full test injects the same fault",
    ) {
        return;
    }
    let disk = disk.unwrap();
    let args = materialize_args("full", &[]);
    let err = wd.fails(&args);
    assert_contains!(err.to_lowercase(), "no space left on device");
    assert_contains!(err, "full/train-");
    assert_eq!(err.matches("os error 28").count(), 1, "said once: {err}");
    assert!(
        !wd.join("full/index.json").exists(),
        "no index after a failed run"
    );
    nothing_damaged(&wd.join("full"), &reference, "after the disk filled");
    assert!(
        tree(&wd.join("full")).len() == finals(&wd.join("full")).len(),
        "no temporary left behind"
    );
    disk.resize(size * 4);
    wd.ok(&args);
    assert!(tree(&wd.join("full")) == reference, "the clean run's bytes");
    wd.ok(&["verify", "full"]);
}

#[test]
fn every_file_materialize_writes_fails_cleanly_on_a_full_disk() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "clean", &[]);
    let reference = tree(&wd.join("clean"));
    // Each file materialize writes in turn, its temporary pointed at /dev/full (the fault hook of
    // docs/reliability.md): every write to it fails with ENOSPC.
    let faults = [
        "materialize.json",
        "sources.csv",
        "train-000002.tar.zst",
        "train-000002.idx.json",
        "index.keys",
        "index.json",
    ];
    for (i, fault) in faults.iter().enumerate() {
        let out = format!("f{i}");
        let args = materialize_args(&out, &[]);
        let failed = Command::new(env!("CARGO_BIN_EXE_coldforge"))
            .args(&args)
            .env("COLDFORGE_FAULT_FULL_DISK", fault)
            .current_dir(wd.path())
            .output()
            .unwrap();
        assert_eq!(failed.status.code(), Some(1), "{fault}");
        let err = String::from_utf8_lossy(&failed.stderr);
        assert_contains!(err, fault);
        assert_contains!(err.to_lowercase(), "no space left on device");
        assert!(
            !wd.join(&out).join("index.json").exists(),
            "{fault}: no index"
        );
        let left: Vec<_> = std::fs::read_dir(wd.join(&out))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .filter(|n| n.to_string_lossy().contains("tmp-coldforge"))
            .collect();
        assert!(
            left.is_empty(),
            "{fault}: the temporary is removed: {left:?}"
        );
        nothing_damaged(&wd.join(&out), &reference, fault);
        wd.ok(&args);
        assert!(
            tree(&wd.join(&out)) == reference,
            "{fault}: then the clean run's bytes"
        );
    }
}

/// Eight workers of one dataset started together on one folder (as a Slurm array's tasks are), 50 times:
/// every worker succeeds and the folder holds the single run's bytes (`sources.csv`, `materialize.json`
/// and `index.json` are written by several of them at once).
#[test]
fn eight_workers_started_together_on_one_folder_all_succeed_50_times() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "single", &[]);
    let reference = tree(&wd.join("single"));
    for round in 0..50 {
        let out = format!("r{round}");
        let workers: Vec<_> = (0..8)
            .map(|k| {
                let worker = format!("{k}/8");
                Command::new(env!("CARGO_BIN_EXE_coldforge"))
                    .args(materialize_args(&out, &["--worker", &worker, "--quiet"]))
                    .current_dir(wd.path())
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for (k, w) in workers.into_iter().enumerate() {
            let done = w.wait_with_output().unwrap();
            assert!(
                done.status.success(),
                "round {round}, worker {k}/8: {}",
                String::from_utf8_lossy(&done.stderr)
            );
        }
        assert!(
            tree(&wd.join(&out)) == reference,
            "round {round}: not the single run's bytes"
        );
        std::fs::remove_dir_all(wd.join(&out)).unwrap();
    }
}

#[test]
fn determinism_sweep_threads_and_workers_give_identical_bytes() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "reference", &["--threads", "1"]);
    let reference = tree(&wd.join("reference"));
    for threads in ["1", "2"] {
        for workers in [1, 2, 3] {
            let out = format!("t{threads}-w{workers}");
            for k in 0..workers {
                let worker = format!("{k}/{workers}");
                materialize(&wd, &out, &["--threads", threads, "--worker", &worker]);
            }
            if workers > 1 {
                wd.ok(&[
                    "--threads",
                    threads,
                    "materialize",
                    "--merge",
                    "--out",
                    &out,
                ]);
            }
            assert!(
                tree(&wd.join(&out)) == reference,
                "{threads} thread(s) × {workers} worker(s) differ from 1 thread × 1 worker"
            );
        }
    }
}

/// docs/distributed.md, "Without a shared volume": three workers each in a folder of its own, the
/// folders copied into one, `--merge`: the single run's bytes.
#[test]
fn workers_in_folders_of_their_own_copied_together_merge_to_the_single_runs_bytes() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "single", &[]);
    std::fs::create_dir_all(wd.join("joined")).unwrap();
    for k in 0..3 {
        let (own, worker) = (format!("own-{k}"), format!("{k}/3"));
        materialize(&wd, &own, &["--worker", &worker]);
        for entry in std::fs::read_dir(wd.join(&own)).unwrap() {
            let entry = entry.unwrap();
            let to = wd.join("joined").join(entry.file_name());
            // The shared files are the same bytes in every folder.
            if to.exists() {
                assert_eq!(
                    std::fs::read(&to).unwrap(),
                    std::fs::read(entry.path()).unwrap()
                );
            }
            std::fs::copy(entry.path(), to).unwrap();
        }
    }
    wd.ok(&["materialize", "--merge", "--out", "joined"]);
    assert!(tree(&wd.join("joined")) == tree(&wd.join("single")));

    // A worker's shards written by another build (its library versions differ) are refused by the
    // merge, naming the shard: each sidecar records the fingerprint of the config it was written with.
    let side = wd.join("joined/train-000001.idx.json");
    let mut sc: serde_json::Value = serde_json::from_slice(&std::fs::read(&side).unwrap()).unwrap();
    assert_eq!(sc["config"].as_str().unwrap().len(), 64, "{sc}");
    sc["config"] = "0".repeat(64).into();
    std::fs::write(&side, serde_json::to_vec(&sc).unwrap()).unwrap();
    let e = wd.fails(&["materialize", "--merge", "--out", "joined"]);
    assert!(
        e.contains("train-000001.idx.json") && e.contains("another materialize.json"),
        "{e}"
    );
}

/// A folder begun by another build (other library versions in its materialize.json, or none recorded,
/// as older builds wrote) is not continued by this one: the error names each field that differs.
#[test]
fn a_folder_of_another_build_is_refused_naming_what_differs() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "s", &["--worker", "0/2"]);
    let path = wd.join("s/materialize.json");
    let mut config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    // The build's encoder with its version: coldforge's own, or the system's libjpeg-turbo.
    let encoder = config["encoder"].as_str().unwrap();
    assert!(
        encoder == coldforge::image_io::jpeg_encoder_name()
            && (encoder.starts_with("coldforge-jpeg 1 ") || encoder.starts_with("libjpeg-turbo 2")),
        "{config}"
    );
    assert!(
        config["zstd"].as_str().unwrap().starts_with("libzstd 1."),
        "{config}"
    );
    config["encoder"] = "jpeg-encoder 0.6 (scalar), 4:2:0".into();
    config.as_object_mut().unwrap().remove("zstd");
    std::fs::write(&path, serde_json::to_vec_pretty(&config).unwrap()).unwrap();
    let e = wd.fails(&materialize_args("s", &["--worker", "1/2"]));
    assert!(
        e.contains("JPEG encoder: \"jpeg-encoder 0.6 (scalar), 4:2:0\" there")
            && e.contains("zstd: not recorded (an older coldforge) there"),
        "{e}"
    );
    assert!(!e.contains("seed:"), "only what differs: {e}");
}

/// The samples of shard `s` of folder `dir` as its sidecar lists them: (key, offset, length), in order.
fn sidecar_of(dir: &Path, s: u64) -> Vec<(String, u64, u64)> {
    let path = dir.join(format!("train-{s:06}.idx.json"));
    let sidecar: serde_json::Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    sidecar["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r[0].as_str().unwrap().to_string(),
                r[1].as_u64().unwrap(),
                r[2].as_u64().unwrap(),
            )
        })
        .collect()
}

/// A damaged copy of the shard folder `s`: one sample of shard 1 with a flipped byte, shard 2 truncated,
/// shard 3 missing, shard 4's end-of-archive frame flipped, and the key table's record of shard 5's first
/// sample pointed at its second sample (the index sends a key to a member its shard holds for another).
/// Returns the keys whose samples cannot be read: those `verify` names one by one, and those of the
/// missing shard (which it reports once, as missing).
fn damage(wd: &Workdir) -> (Vec<String>, Vec<String>) {
    let dir = wd.join("s");
    let in_shard = |s: u64| sidecar_of(&dir, s);
    let shard = |s: u64| wd.join(format!("s/train-{s:06}.tar.zst"));
    let mut bad = Vec::new();
    let (key, off, len) = in_shard(1)[3].clone();
    let mut bytes = std::fs::read(shard(1)).unwrap();
    bytes[(off + len / 2) as usize] ^= 0x10;
    std::fs::write(shard(1), bytes).unwrap();
    bad.push(key);
    let bytes = std::fs::read(shard(2)).unwrap();
    let cut = bytes.len() / 2;
    std::fs::write(shard(2), &bytes[..cut]).unwrap();
    bad.extend(
        in_shard(2)
            .into_iter()
            .filter(|(_, o, l)| o + l > cut as u64)
            .map(|e| e.0),
    );
    std::fs::remove_file(shard(3)).unwrap();
    let missing = in_shard(3).into_iter().map(|e| e.0).collect();
    let mut bytes = std::fs::read(shard(4)).unwrap();
    let last = bytes.len() - 6;
    bytes[last] ^= 0x01;
    std::fs::write(shard(4), bytes).unwrap();
    // index.keys (docs/shards.md): a 56-byte header for the format `coldforge-shards/2` and the name
    // `train`, then 24-byte records of hash (u64), shard (u32), length (u32), offset (u64), little-endian.
    let table_path = dir.join("index.keys");
    let mut table = std::fs::read(&table_path).unwrap();
    assert_eq!(&table[..8], b"CFKEYS01");
    let five = in_shard(5);
    let ((first, o0, _), (_, o1, l1)) = (five[0].clone(), five[1].clone());
    let record = table[56..]
        .chunks_exact(24)
        .position(|r| {
            u32::from_le_bytes(r[8..12].try_into().unwrap()) == 5
                && u64::from_le_bytes(r[16..24].try_into().unwrap()) == o0
        })
        .expect("shard 5's first sample has a record");
    let at = 56 + record * 24;
    table[at + 12..at + 16].copy_from_slice(&(l1 as u32).to_le_bytes());
    table[at + 16..at + 24].copy_from_slice(&o1.to_le_bytes());
    std::fs::write(&table_path, table).unwrap();
    bad.push(first);
    (bad, missing)
}

#[test]
fn damaged_shards_are_reported_precisely_and_readers_fail_clearly_or_skip() {
    let wd = Workdir::new();
    sources(&wd);
    materialize(&wd, "s", &[]);
    let (bad, missing) = damage(&wd);
    let err = wd.fails_with(3, &["verify", "s"]);
    // One line per damaged shard, its samples counted and the first named (--json lists every one).
    assert_contains!(err, "train-000001.tar.zst: ");
    assert_contains!(err, "damaged sample(s), the first");
    assert_contains!(err, ": the frame does not decompress");
    let lines = err
        .lines()
        .filter(|l| l.starts_with("train-000001.tar.zst"))
        .count();
    assert!(
        lines <= 2,
        "one line per problem of the shard, not per sample:\n{err}"
    );
    assert_contains!(err, "train-000001.tar.zst: SHA-256 differs");
    assert_contains!(err, "train-000002.tar.zst: ");
    assert_contains!(err, "bytes, the index says");
    assert_contains!(err, "past the end");
    assert_contains!(err, "train-000003.tar.zst: missing or unreadable");
    assert_contains!(err, "train-000004.tar.zst: the end-of-archive frame");
    let misled = bad.last().unwrap();
    assert_contains!(
        err,
        format!(
            "train-000005.tar.zst: 1 damaged sample(s), the first {misled}: index.keys points at shard #5 bytes"
        )
    );
    assert_contains!(err, "index.keys: its records are not the sidecars'");
    // Every damaged key is named, and nothing else is.
    let out = wd.run(&["verify", "s", "--json"]);
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut named: Vec<&str> = report["problems"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|p| p["key"].as_str())
        .collect();
    named.sort_unstable();
    named.dedup();
    let mut want: Vec<&str> = bad.iter().map(String::as_str).collect();
    want.sort_unstable();
    assert_eq!(named, want, "the samples verify blames");
    // get: each damaged sample is a clear error naming its shard and key.
    let bad: Vec<String> = bad.into_iter().chain(missing).collect();
    for key in &bad {
        let e = wd.fails(&["get", "s", key, "--out", "x.jpg"]);
        assert_contains!(e, key.as_str());
        assert_contains!(e, "coldforge verify");
    }
    // The trainer stops at the first damaged sample it meets, and says how to go on.
    let train = |out: &str, extra: &[&str]| {
        let mut args = vec![
            "train",
            "--data",
            "s",
            "--arch",
            "simple1",
            "--input",
            "16x64",
            "--epochs",
            "1",
            "--pairs-per-epoch",
            "200",
            "--batch",
            "20",
            "--seed",
            "4",
            "--out",
            out,
        ];
        args.extend_from_slice(extra);
        args.iter().map(|a| a.to_string()).collect::<Vec<_>>()
    };
    let args = train("r1", &[]);
    let e = wd.fails(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_contains!(e, "--skip-bad-samples");
    assert!(bad.iter().any(|k| e.contains(k.as_str())), "{e}");
    // Told to, it leaves the damaged samples out and lists each in skipped.csv.
    let args = train("r2", &["--skip-bad-samples"]);
    let out = wd.run(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_contains!(String::from_utf8_lossy(&out.stderr), "left out of training");
    let rows = crate::util::csv_rows_as_json(&wd.join("r2/skipped.csv"), "skipped.schema.json");
    assert!(!rows.is_empty());
    for row in &rows {
        crate::util::assert_schema_valid("skipped.schema.json", row);
        let key = row["key"].as_str().unwrap();
        assert!(
            bad.iter().any(|b| b == key),
            "skipped {key}, which is not damaged"
        );
    }
}

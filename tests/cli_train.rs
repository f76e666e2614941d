//! `coldforge train` and `evaluate`: a short run learns, runs resume and survive Ctrl-C, bad input fails.

use crate::util::{Workdir, assert_schema_valid, building_with_sets, csv_rows_as_json};

/// Training panoramas at 16 × 64 in `p/`, and 300 evaluation pairs over them in `pairs.csv`.
fn panoramas(wd: &Workdir) {
    building_with_sets(wd, "20");
    crate::util::training_panoramas(wd, "16x64");
    wd.ok(&[
        "pairs",
        "--from",
        "p/panoramas.csv",
        "--count",
        "300",
        "--seed",
        "9",
        "--out",
        "pairs.csv",
    ]);
}

const QUICK: [&str; 12] = [
    "--data",
    "p/panoramas.csv",
    "--arch",
    "simple2",
    "--input",
    "16x64",
    "--lr",
    "0.01",
    "--pairs-per-epoch",
    "160",
    "--seed",
    "3",
];

fn train(wd: &Workdir, out: &str, extra: &[&str]) -> String {
    let mut args = vec!["train", "--out", out];
    args.extend_from_slice(&QUICK);
    args.extend_from_slice(extra);
    wd.ok(&args)
}

fn auc(wd: &Workdir, run: &str) -> f64 {
    crate::util::roc_auc(wd, run, &[])
}

#[test]
fn a_short_run_lowers_the_loss_and_separates_rooms_better_than_untrained() {
    let wd = Workdir::new();
    panoramas(&wd);
    train(&wd, "untrained", &["--epochs", "0"]);
    let out = train(&wd, "run", &["--epochs", "20"]);
    assert!(out.contains("epoch 20: loss"), "{out}");
    for f in [
        "config.json",
        "model.bpk",
        "optim.bpk",
        "state.json",
        "metrics.csv",
        "loss.png",
        "checkpoints/epoch-000.bpk",
        "checkpoints/epoch-020.bpk",
    ] {
        assert!(wd.join("run").join(f).exists(), "{f}");
    }
    let config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(wd.join("run/config.json")).unwrap()).unwrap();
    assert_schema_valid("train-config.schema.json", &config);
    let rows = csv_rows_as_json(&wd.join("run/metrics.csv"), "metrics.schema.json");
    for r in &rows {
        assert_schema_valid("metrics.schema.json", r);
    }
    assert_eq!(rows.len(), 20);
    let loss = |i: usize| rows[i]["loss"].as_f64().unwrap();
    let (first, last) = (loss(0), (loss(17) + loss(18) + loss(19)) / 3.0);
    assert!(last < 0.8 * first, "loss {first} → {last}");
    let (before, after) = (auc(&wd, "untrained"), auc(&wd, "run"));
    assert!(
        after > before + 0.05,
        "ROC AUC untrained {before}, trained {after}"
    );
    let png = image::open(wd.join("run/loss.png")).unwrap();
    assert_eq!((png.width(), png.height()), coldforge::chart::SIZE);
}

#[test]
fn runs_are_reproducible_resume_and_survive_ctrl_c_and_sigterm() {
    let wd = Workdir::new();
    panoramas(&wd);
    train(&wd, "straight", &["--epochs", "3"]);
    train(&wd, "again", &["--epochs", "3", "--threads", "1"]);
    let losses = |run: &str| -> Vec<String> {
        std::fs::read_to_string(wd.join(run).join("metrics.csv"))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(1).unwrap().to_string())
            .collect()
    };
    // The same seed gives the same run, whatever the thread count.
    assert_eq!(losses("straight"), losses("again"));
    // A cosine schedule is recorded, changes the steps from the first epoch on, and is as reproducible.
    let cosine = ["--epochs", "3", "--lr-schedule", "cosine"];
    train(&wd, "cosine", &cosine);
    train(
        &wd,
        "cosine-again",
        &[&cosine[..], &["--threads", "1"]].concat(),
    );
    assert_eq!(losses("cosine"), losses("cosine-again"));
    let (constant, decayed) = (losses("straight"), losses("cosine"));
    assert!(
        constant.iter().zip(&decayed).all(|(c, d)| c != d),
        "{constant:?} {decayed:?}"
    );
    let config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(wd.join("cosine/config.json")).unwrap()).unwrap();
    assert_schema_valid("train-config.schema.json", &config);
    assert_eq!(config["lr_schedule"], "cosine");
    // Two epochs, then resumed to three: the same run.
    train(&wd, "resumed", &["--epochs", "2"]);
    assert_contains!(
        wd.ok(&["train", "--out", "resumed", "--resume", "--epochs", "3"]),
        "epoch 3: loss"
    );
    assert_eq!(losses("straight"), losses("resumed"));
    // Ctrl-C (SIGINT) or a scheduler's SIGTERM (a Slurm time limit, a Kubernetes eviction) part-way, at
    // a seeded moment after the first epoch's checkpoint: a checkpoint, exit 0, and a resume that ends
    // where the straight run does.
    let mut rng = coldforge::seed::rng(20);
    for (signal, run) in [(2, "stopped-int"), (15, "stopped-term")] {
        let mut args: Vec<String> = ["train", "--out", run, "--epochs", "3"]
            .map(String::from)
            .to_vec();
        args.extend(QUICK.map(String::from));
        let child = std::process::Command::new(env!("CARGO_BIN_EXE_coldforge"))
            .args(&args)
            .current_dir(wd.path())
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let t = std::time::Instant::now();
        while !wd.join(run).join("checkpoints/epoch-001.bpk").exists() && t.elapsed().as_secs() < 60
        {
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let delay = rand::Rng::random_range(&mut rng, 0..200);
        std::thread::sleep(std::time::Duration::from_millis(delay));
        crate::util::send_signal(&child, signal);
        let out = child.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "signal {signal} after {delay} ms: a clean exit, not {:?}",
            out.status
        );
        let stdout = String::from_utf8_lossy(&out.stdout);
        let state: serde_json::Value =
            serde_json::from_slice(&std::fs::read(wd.join(run).join("state.json")).unwrap())
                .unwrap();
        if stdout.contains("interrupted") {
            assert!(
                state["epochs_done"].as_u64().unwrap() < 3
                    || state["steps_done"].as_u64().unwrap() > 0
            );
            wd.ok(&["train", "--out", run, "--resume"]);
        }
        assert_eq!(auc(&wd, run), auc(&wd, "straight"), "signal {signal}");
    }
}

#[test]
fn bad_settings_fail_with_a_reason() {
    let wd = Workdir::new();
    panoramas(&wd);
    let fails = |extra: &[&str]| {
        let mut args = vec!["train", "--out", "x", "--data", "p/panoramas.csv"];
        args.extend_from_slice(extra);
        wd.fails(&args)
    };
    assert_contains!(fails(&["--arch", "vgg17"]), "unknown architecture `vgg17`");
    assert_contains!(
        fails(&["--arch", "alexnet", "--input", "32x128"]),
        "too small for alexnet"
    );
    assert_contains!(
        wd.usage_error(&[
            "train",
            "--out",
            "x",
            "--data",
            "p/panoramas.csv",
            "--head",
            "500-0-5"
        ]),
        "head `500-0-5`"
    );
    assert_contains!(
        fails(&["--pretrained", "w.pth"]),
        "simple2 has no torchvision feature layout"
    );
    train(&wd, "r", &["--epochs", "0"]);
    let mut again = vec!["train", "--out", "r"];
    again.extend_from_slice(&QUICK);
    assert_contains!(wd.fails(&again), "already holds a run");
    assert_contains!(
        wd.fails(&["train", "--out", "empty", "--resume"]),
        "holds no run to continue"
    );
    assert_contains!(
        wd.fails(&[
            "evaluate",
            "--model",
            "r",
            "--pairs",
            "missing.csv",
            "--data",
            "p/panoramas.csv"
        ]),
        "missing.csv"
    );
}

#[test]
fn the_plan_makes_augmented_samples_on_the_fly_and_shards_train_too() {
    let wd = Workdir::new();
    panoramas(&wd);
    let out = wd.ok(&[
        "train",
        "--data",
        "p/panoramas.csv",
        "--plan",
        "small",
        "--arch",
        "simple1",
        "--input",
        "16x64",
        "--epochs",
        "1",
        "--pairs-per-epoch",
        "32",
        "--out",
        "planned",
    ]);
    // The pool is every source × the plan's 12 variants.
    assert_contains!(out, "× plan small");
    assert_contains!(out, "epoch 1: loss");
    crate::util::small_shards(&wd);
    let out = wd.ok(&[
        "train",
        "--data",
        "sh",
        "--arch",
        "simple1",
        "--input",
        "16x64",
        "--epochs",
        "1",
        "--pairs-per-epoch",
        "32",
        "--out",
        "sharded",
    ]);
    assert_contains!(out, "epoch 1: loss");
    let rows = csv_rows_as_json(&wd.join("sharded/metrics.csv"), "metrics.schema.json");
    assert_eq!(rows[0]["pairs"], 32);
}

#[test]
fn k_b_is_the_buildings_in_pairs_and_in_train_whatever_data_they_are_given() {
    let wd = Workdir::new();
    building_with_sets(&wd, "6");
    crate::util::training_panoramas(&wd, "16x64");
    let json = |p: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(wd.join(p)).unwrap()).unwrap()
    };
    let building = json("s/sets.json")["k_b"].as_f64().unwrap();
    let unwrap = json("p/unwrap.json");
    assert_schema_valid("unwrap.schema.json", &unwrap);
    assert_eq!(unwrap["k_b"].as_f64(), Some(building));
    crate::util::small_shards(&wd);
    assert_eq!(json("sh/materialize.json")["k_b"].as_f64(), Some(building));
    assert_schema_valid("index.schema.json", &json("sh/index.json"));
    // Training set 1 spans less than the building: the images at hand would give a smaller K_b.
    for (data, origin) in [
        ("s/training1.csv", "sets.json"),
        ("p/panoramas.csv", "unwrap.json"),
        ("sh", "materialize.json"),
    ] {
        let pairs = wd.ok(&[
            "pairs", "--from", data, "--task", "pose", "--count", "10", "--out", "x.csv", "--json",
        ]);
        let pairs: serde_json::Value = serde_json::from_str(&pairs).unwrap();
        assert_eq!(pairs["k_b"].as_f64(), Some(building), "pairs --from {data}");
        assert_contains!(pairs["k_b_from"].as_str().unwrap(), origin);
        if data.ends_with("training1.csv") {
            continue; // a set manifest has no panoramas to train on
        }
        let run = format!("kb-{}", data.replace(['/', '.'], "-"));
        let out = wd.ok(&[
            "train", "--data", data, "--task", "pose", "--arch", "simple1", "--input", "16x64",
            "--epochs", "0", "--out", &run,
        ]);
        assert_contains!(out, &format!("K_b = {building} m"));
        let config = json(&format!("{run}/config.json"));
        assert_schema_valid("train-config.schema.json", &config);
        assert_eq!(
            config["k_b"].as_f64(),
            Some(building),
            "train --data {data}"
        );
        assert_contains!(config["k_b_origin"].as_str().unwrap(), origin);
    }
    wd.ok(&[
        "train", "--data", "sh", "--task", "pose", "--kb", "40", "--arch", "simple1", "--input",
        "16x64", "--epochs", "0", "--out", "given",
    ]);
    let config = json("given/config.json");
    assert_eq!(config["k_b"].as_f64(), Some(40.0));
    assert_eq!(config["k_b_origin"], "given");
}

#[test]
fn init_starts_from_another_runs_weights_and_refuses_a_mismatch() {
    let wd = Workdir::new();
    panoramas(&wd);
    wd.ok(&[
        "train",
        "--out",
        "cls",
        "--objective",
        "classify",
        "--data",
        "p/panoramas.csv",
        "--arch",
        "simple2",
        "--input",
        "16x64",
        "--head",
        "32-32",
        "--epochs",
        "1",
        "--pairs-per-epoch",
        "64",
        "--imagenet",
    ]);
    let out = train(
        &wd,
        "from-cls",
        &["--init", "cls", "--head", "32-32-5", "--epochs", "1"],
    );
    assert_contains!(out, "init: ");
    assert_contains!(out, "the last layer drawn afresh");
    let config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(wd.join("from-cls/config.json")).unwrap()).unwrap();
    assert_schema_valid("train-config.schema.json", &config);
    assert_eq!(config["init"], "cls");
    assert_eq!(
        config["imagenet"], true,
        "normalised as the starting run was"
    );
    // Another head below the last layer, another extractor, a folder that is not a run: refused.
    let e = wd.fails(&[
        "train",
        "--out",
        "x",
        "--data",
        "p/panoramas.csv",
        "--arch",
        "simple2",
        "--input",
        "16x64",
        "--head",
        "64-32-5",
        "--init",
        "cls",
    ]);
    assert_contains!(
        e,
        "--init cls: it trained simple2 at 16x64, pool none, head 32-32-"
    );
    assert_contains!(e, "every head layer but the last must match");
    let e = wd.fails(&[
        "train",
        "--out",
        "x",
        "--data",
        "p/panoramas.csv",
        "--arch",
        "simple1",
        "--input",
        "16x64",
        "--head",
        "32-32-5",
        "--init",
        "cls",
    ]);
    assert_contains!(e, "this run is simple1");
    let e = wd.fails(&[
        "train",
        "--out",
        "x",
        "--data",
        "p/panoramas.csv",
        "--input",
        "16x64",
        "--init",
        "p",
    ]);
    assert_contains!(e, "not a run folder");
    assert!(!wd.join("x").exists(), "nothing written for a refused run");
}

#[test]
fn export_writes_safetensors_and_an_architecture_file_and_refuses_bad_requests() {
    let wd = Workdir::new();
    panoramas(&wd);
    train(&wd, "r", &["--epochs", "1", "--pool", "2x8"]);
    let out = wd.ok(&["export", "--model", "r", "--out", "r.safetensors"]);
    assert_contains!(out, "simple2");
    let spec: serde_json::Value =
        serde_json::from_slice(&std::fs::read(wd.join("r.json")).unwrap()).unwrap();
    assert_schema_valid("export.schema.json", &spec);
    assert_eq!(spec["pool"], serde_json::json!([2, 8]));
    // The head's first layer in PyTorch's [out, in]: 500 outputs from 32 channels × 2 × 8 cells.
    let tensors = spec["tensors"].as_array().unwrap();
    let head0 = tensors
        .iter()
        .find(|t| t["name"] == "head.0.weight")
        .unwrap();
    assert_eq!(head0["shape"], serde_json::json!([500, 512]));
    assert!(
        tensors
            .iter()
            .any(|t| t["name"] == "backbone.seq.features.0.weight")
    );
    // Checkpoint 0 (the initial weights) differs from the trained ones.
    wd.ok(&[
        "export",
        "--model",
        "r",
        "--epoch",
        "0",
        "--out",
        "r0.safetensors",
    ]);
    assert_ne!(
        std::fs::read(wd.join("r0.safetensors")).unwrap(),
        std::fs::read(wd.join("r.safetensors")).unwrap()
    );
    assert_contains!(
        wd.fails(&["export", "--model", "r", "--out", "r.pt"]),
        "NAME.safetensors"
    );
    assert_contains!(
        wd.fails(&[
            "export",
            "--model",
            "r",
            "--epoch",
            "7",
            "--out",
            "x.safetensors"
        ]),
        "no checkpoint of epoch 7"
    );
    assert_contains!(
        wd.fails(&["export", "--model", "nowhere", "--out", "x.safetensors"]),
        "not a run folder"
    );
}

#[test]
fn the_memory_estimate_holds_to_measured_peaks_and_refuses_what_cannot_fit() {
    let wd = Workdir::new();
    // bench train measures each configuration's peak resident memory in a process of its own and
    // reports train's estimate beside it.
    let mut measured = 0;
    for pool in ["4x16", "none"] {
        let out = wd.ok(&[
            "--json",
            "bench",
            "train",
            "--arch",
            "simple1,simple2,alexnet",
            "--input",
            "32x128,64x256",
            "--batch",
            "8",
            "--steps",
            "1",
            "--pool",
            pool,
        ]);
        let report: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_schema_valid("bench-train.schema.json", &report);
        for item in report["items"].as_array().unwrap() {
            let Some(peak) = item["peak_rss_mib"].as_f64() else {
                continue; // alexnet at 32x128: too small, reported as skipped
            };
            assert!(
                item["gpu"].is_null() && item["gpu_reserved_mib"].is_null(),
                "{item}"
            );
            let estimate = item["estimated_mib"].as_f64().unwrap();
            assert!(
                (estimate - peak).abs() <= 0.2 * peak,
                "{} at {} pool {pool}: estimated {estimate:.0} MiB, measured {peak:.0} MiB",
                item["arch"],
                item["input"]
            );
            measured += 1;
        }
    }
    assert_eq!(measured, 10);
    // A step that cannot fit is refused before anything is allocated or written, saying what to lower.
    panoramas(&wd);
    // The arguments of a Simple 1 run (the file's `train` helper trains Simple 2 and must succeed).
    fn simple1<'a>(extra: &[&'a str]) -> Vec<&'a str> {
        let mut args = vec![
            "train",
            "--out",
            "x",
            "--data",
            "p/panoramas.csv",
            "--arch",
            "simple1",
        ];
        args.extend_from_slice(extra);
        args
    }
    let err = wd.fails(&simple1(&["--input", "100000x100000"]));
    assert_contains!(
        err,
        "a training step of simple1 at 100000x100000 with batch 16 needs about"
    );
    // Unpooled, the head's first layer is what grows most with the input.
    assert_contains!(err, "give --pool (e.g. 4x16) or lower --input");
    let err = wd.fails(&simple1(&["--input", "100000x100000", "--pool", "4x16"]));
    assert_contains!(err, "lower --input or --batch");
    let err = wd.fails(&simple1(&["--input", "2048x8192", "--max-memory", "24GiB"]));
    assert_contains!(err, "more than the 24.0 GiB --max-memory");
    assert!(
        !wd.join("x").exists(),
        "nothing is written for a refused run"
    );
    assert_contains!(
        wd.usage_error(&simple1(&["--max-memory", "lots"])),
        "--max-memory lots: give a size such as 8GiB"
    );
    // A run that fits says what it will take.
    let out = wd.ok(&simple1(&[
        "--input",
        "16x64",
        "--epochs",
        "0",
        "--max-memory",
        "1GiB",
    ]));
    assert_contains!(out, "memory: a step needs about");
}

/// QUICK with another number of pairs per epoch.
fn quick_with_pairs(pairs: &str) -> Vec<&str> {
    QUICK.map(|a| if a == "160" { pairs } else { a }).to_vec()
}

/// metrics.csv's columns that do not depend on the machine's speed: epoch, loss, pairs.
fn metrics_without_timing(wd: &Workdir, run: &str) -> Vec<String> {
    std::fs::read_to_string(wd.join(run).join("metrics.csv"))
        .unwrap()
        .lines()
        .map(|l| l.split(',').take(3).collect::<Vec<_>>().join(","))
        .collect()
}

/// Starts `coldforge train` of `run` (a new run, or `--resume` once its config.json is there).
fn start_or_resume(wd: &Workdir, run: &str, pairs: &str, epochs: &str) -> std::process::Child {
    let mut args: Vec<String> = vec!["train".into(), "--out".into(), run.into()];
    if wd.join(run).join("config.json").exists() {
        args.push("--resume".into());
    } else {
        args.extend(quick_with_pairs(pairs).iter().map(|s| s.to_string()));
        args.extend(["--epochs".to_string(), epochs.to_string()]);
    }
    std::process::Command::new(env!("CARGO_BIN_EXE_coldforge"))
        .args(&args)
        .current_dir(wd.path())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap()
}

/// Case 7 of "Nothing silently wrong": an epoch interrupted part-way (Ctrl-C) and resumed has the
/// metrics row a straight run writes (its pairs and mean loss over the whole epoch), not its second
/// part's.
#[test]
fn an_epoch_resumed_part_way_has_the_straight_runs_metrics_row() {
    let wd = Workdir::new();
    panoramas(&wd);
    let mut args = vec!["train", "--out", "straight", "--epochs", "2"];
    args.extend(quick_with_pairs("960"));
    wd.ok(&args);
    let straight = metrics_without_timing(&wd, "straight");
    assert_eq!(straight.len(), 3, "{straight:?}");
    let mut rng = coldforge::seed::rng(47);
    let mut mid_epoch = 0;
    for attempt in 0..4 {
        let run = format!("stopped-{attempt}");
        let child = start_or_resume(&wd, &run, "960", "2");
        let t = std::time::Instant::now();
        while !wd.join(&run).join("checkpoints/epoch-000.bpk").exists()
            && t.elapsed().as_secs() < 60
        {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let delay = rand::Rng::random_range(&mut rng, 0..250);
        std::thread::sleep(std::time::Duration::from_millis(delay));
        crate::util::send_signal(&child, 2);
        assert!(child.wait_with_output().unwrap().status.success());
        let state: serde_json::Value = serde_json::from_slice(
            &std::fs::read(wd.join(&run).join("state.json"))
                .unwrap_or_else(|_| br#"{"epochs_done": 2, "steps_done": 0}"#.to_vec()),
        )
        .unwrap();
        if state["steps_done"].as_u64().unwrap_or(0) > 0 {
            mid_epoch += 1;
        }
        wd.ok(&["train", "--out", &run, "--resume"]);
        assert_eq!(
            metrics_without_timing(&wd, &run),
            straight,
            "stopped after {delay} ms"
        );
        assert_eq!(
            std::fs::read(wd.join(&run).join("model.bpk")).unwrap(),
            std::fs::read(wd.join("straight/model.bpk")).unwrap()
        );
    }
    assert!(
        mid_epoch > 0,
        "no attempt stopped part-way through an epoch"
    );
}

/// Case 19: `train` killed (SIGKILL: no chance to save) at random moments and resumed each time ends
/// with the straight run's weights and metrics.csv — never an epoch trained twice or a row appended
/// twice.
#[test]
fn train_killed_at_random_moments_and_resumed_equals_a_straight_run() {
    let wd = Workdir::new();
    panoramas(&wd);
    let mut args = vec!["train", "--out", "straight", "--epochs", "3"];
    args.extend(quick_with_pairs("480"));
    let started = std::time::Instant::now();
    wd.ok(&args);
    let whole = started.elapsed().as_millis() as u64;
    let mut rng = coldforge::seed::rng(19);
    let mut kills = 0;
    for _ in 0..12 {
        let mut child = start_or_resume(&wd, "killed", "480", "3");
        let delay = rand::Rng::random_range(&mut rng, 0..whole.max(50));
        std::thread::sleep(std::time::Duration::from_millis(delay));
        if child.try_wait().unwrap().is_some() {
            break;
        }
        crate::util::send_signal(&child, 9);
        child.wait().unwrap();
        kills += 1;
    }
    // Finish it (a run whose first start was killed before its config.json is started again).
    let mut child = start_or_resume(&wd, "killed", "480", "3");
    assert!(child.wait().unwrap().success());
    assert!(kills > 0);
    assert_eq!(
        metrics_without_timing(&wd, "killed"),
        metrics_without_timing(&wd, "straight"),
        "after {kills} kill(s)"
    );
    assert_eq!(
        std::fs::read(wd.join("killed/model.bpk")).unwrap(),
        std::fs::read(wd.join("straight/model.bpk")).unwrap(),
        "after {kills} kill(s)"
    );
    for e in 0..=3 {
        let name = format!("checkpoints/epoch-{e:03}.bpk");
        assert_eq!(
            std::fs::read(wd.join("killed").join(&name)).unwrap(),
            std::fs::read(wd.join("straight").join(&name)).unwrap(),
            "{name}"
        );
    }
    assert!(!wd.join("killed/.commit-staging").exists());
}

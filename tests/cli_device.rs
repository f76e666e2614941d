//! `--device`: the GPU backends behind cargo features. A build without one refuses it, naming the feature;
//! a `--features wgpu` build (CI: Debian's software Vulkan driver, lavapipe) trains Simple 1 at 32×128 as
//! the CPU does within float tolerance, and checkpoints, resume across devices, evaluate, localize and
//! bench train hold on it.

use crate::util::Workdir;

#[test]
fn a_device_this_build_lacks_is_refused_naming_the_feature() {
    let wd = Workdir::new();
    let built = [
        ("cuda", cfg!(feature = "cuda")),
        ("wgpu", cfg!(feature = "wgpu")),
    ];
    for (device, _) in built.into_iter().filter(|(_, built)| !built) {
        let feature = format!("--features {device}");
        // Refused before anything is read or written: the data need not exist.
        let err = wd.fails(&[
            "train",
            "--data",
            "nothing.csv",
            "--out",
            "run",
            "--device",
            device,
        ]);
        assert!(err.contains(&feature), "{err}");
        assert!(!wd.join("run").exists());
        let err = wd.fails(&[
            "bench", "train", "--arch", "simple1", "--input", "32x128", "--device", device,
        ]);
        assert!(err.contains(&feature), "{err}");
    }
    let err = wd.usage_error(&["bench", "train", "--device", "gpu"]);
    assert!(err.contains("cpu") && err.contains("wgpu"), "{err}");
}

#[cfg(feature = "wgpu")]
mod wgpu {
    use crate::util::{Workdir, assert_schema_valid, building_with_sets, tool_or_skip};
    use serde_json::Value;

    /// Whether a Vulkan adapter is there (`vulkaninfo` lists one), else the test skips — unless
    /// COLDFORGE_REQUIRE_VULKAN is set (CI installs mesa-vulkan-drivers and sets it).
    fn vulkan() -> bool {
        let found = std::process::Command::new("vulkaninfo")
            .arg("--summary")
            .output()
            .is_ok_and(|o| {
                o.status.success() && String::from_utf8_lossy(&o.stdout).contains("deviceName")
            });
        tool_or_skip(
            "vulkan",
            found,
            "Debian: apt-get install mesa-vulkan-drivers vulkan-tools (a software Vulkan driver)",
        )
    }

    /// The per-epoch losses of a run's metrics.csv.
    fn losses(wd: &Workdir, run: &str) -> Vec<f64> {
        std::fs::read_to_string(wd.join(run).join("metrics.csv"))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
            .collect()
    }

    /// The largest relative difference of two loss curves.
    fn worst(a: &[f64], b: &[f64]) -> f64 {
        assert_eq!(a.len(), b.len(), "{a:?} {b:?}");
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs() / x.abs().max(1e-6))
            .fold(0.0, f64::max)
    }

    const SIMPLE1: [&str; 14] = [
        "--data",
        "p/panoramas.csv",
        "--arch",
        "simple1",
        "--input",
        "32x128",
        "--lr",
        "0.01",
        "--batch",
        "8",
        "--pairs-per-epoch",
        "8",
        "--seed",
        "5",
    ];

    fn train(wd: &Workdir, out: &str, device: &str, extra: &[&str]) -> String {
        let mut args = vec!["train", "--out", out, "--device", device];
        args.extend_from_slice(&SIMPLE1);
        args.extend_from_slice(extra);
        wd.ok(&args)
    }

    fn auc(wd: &Workdir, run: &str, device: &str) -> f64 {
        crate::util::roc_auc(wd, run, &["--device", device])
    }

    /// One test, so that the kernels compiled and tuned by its first run serve the rest (burn caches them
    /// per user).
    #[test]
    fn simple1_trains_on_wgpu_as_on_the_cpu_and_the_run_around_it_holds() {
        if !vulkan() {
            return;
        }
        let mut wd = Workdir::new();
        // The kernels' run-time tuning kept to its minimum: on a software driver each candidate kernel
        // is compiled and timed on the CPU, which at burn's default level takes many minutes at first.
        wd.set_env("CUBECL_AUTOTUNE_LEVEL", "minimal");
        building_with_sets(&wd, "20");
        crate::util::training_panoramas(&wd, "32x128");
        wd.ok(&[
            "pairs",
            "--from",
            "p/panoramas.csv",
            "--count",
            "200",
            "--seed",
            "9",
            "--out",
            "pairs.csv",
        ]);
        // One step per epoch: epoch 1's loss is the first step's, from the same weights and batch.
        train(&wd, "cpu", "cpu", &["--epochs", "4"]);
        let out = train(&wd, "gpu", "wgpu", &["--epochs", "4"]);
        assert!(out.contains("epoch 4: loss"), "{out}");
        let config: Value =
            serde_json::from_slice(&std::fs::read(wd.join("gpu/config.json")).unwrap()).unwrap();
        assert_schema_valid("train-config.schema.json", &config);
        assert_eq!(config["backend"], "wgpu");
        for f in [
            "model.bpk",
            "optim.bpk",
            "checkpoints/epoch-004.bpk",
            "loss.png",
        ] {
            assert!(wd.join("gpu").join(f).exists(), "{f}");
        }
        let (cpu, gpu) = (losses(&wd, "cpu"), losses(&wd, "gpu"));
        // The tolerances of docs/train.md, "Devices".
        assert!(
            worst(&cpu[..1], &gpu[..1]) < 1e-4,
            "first step {cpu:?} {gpu:?}"
        );
        assert!(worst(&cpu, &gpu) < 1e-2, "four steps {cpu:?} {gpu:?}");
        // Two epochs on the GPU, resumed on the CPU to four: the CPU run within the same tolerance.
        train(&wd, "moved", "wgpu", &["--epochs", "2"]);
        wd.ok(&[
            "train", "--out", "moved", "--resume", "--epochs", "4", "--device", "cpu",
        ]);
        assert!(worst(&cpu, &losses(&wd, "moved")) < 1e-2);
        let config: Value =
            serde_json::from_slice(&std::fs::read(wd.join("moved/config.json")).unwrap()).unwrap();
        assert_eq!(config["backend"], "flex");
        // Evaluation of one run's weights on either device.
        let (on_cpu, on_gpu) = (auc(&wd, "gpu", "cpu"), auc(&wd, "gpu", "wgpu"));
        assert!((on_cpu - on_gpu).abs() < 0.01, "{on_cpu} {on_gpu}");
        // Localization: the GPU's descriptors are cached apart from the CPU's, and find the same places.
        let localize = |out: &str, device: &str| -> Value {
            serde_json::from_str(&wd.ok(&[
                "localize",
                "--model",
                "gpu",
                "--map",
                "p/panoramas.csv",
                "--test",
                "p/panoramas.csv",
                "--out",
                out,
                "--device",
                device,
                "--json",
            ]))
            .unwrap()
        };
        let (a, b) = (localize("loc-cpu", "cpu"), localize("loc-gpu", "wgpu"));
        assert_schema_valid("localize.schema.json", &b);
        assert_eq!(b["methods"][0]["map_descriptors"], "computed");
        assert_eq!(wd.join("gpu/descriptors").read_dir().unwrap().count(), 2);
        let share = |r: &Value| r["methods"][0]["overall"]["room_share"].as_f64().unwrap();
        assert!((share(&a) - share(&b)).abs() < 0.02, "{a} {b}");
        // bench train on the device.
        let out = wd.ok(&[
            "--json", "bench", "train", "--arch", "simple1", "--input", "32x128", "--batch", "8",
            "--steps", "1", "--device", "wgpu",
        ]);
        let v: Value = serde_json::from_str(&out).unwrap();
        assert_schema_valid("bench-train.schema.json", &v);
        assert_eq!(v["settings"]["backend"], "wgpu");
        assert_eq!(v["items"][0]["backend"], "wgpu", "{v}");
        assert!(v["items"][0]["step_s"].as_f64().unwrap() > 0.0, "{v}");
        // The adapter's name and its pools' memory (lavapipe names itself llvmpipe).
        assert!(
            v["items"][0]["gpu"].as_str().is_some_and(|n| !n.is_empty()),
            "{v}"
        );
        assert!(
            v["items"][0]["gpu_reserved_mib"].as_f64().unwrap() > 0.0,
            "{v}"
        );
        gpu_bench_runs_end_to_end(&wd);
    }

    /// scripts/gpu-bench (the run prepared for a machine with an NVIDIA GPU, which CI never has) with
    /// small settings on this adapter, so that it does not rot unseen: the step table, the agreement and
    /// the loader run all come out. PyTorch's side is not checked (CI's python has no torch; the
    /// script reports that step as failed and goes on).
    fn gpu_bench_runs_end_to_end(wd: &Workdir) {
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/gpu-bench");
        let out = std::process::Command::new("bash")
            .args([script, env!("CARGO_BIN_EXE_coldforge"), "wgpu", "gb"])
            .current_dir(wd.path())
            .envs([
                ("CUBECL_AUTOTUNE_LEVEL", "minimal"),
                ("GPU_BENCH_ARCHS", "simple1"),
                ("GPU_BENCH_INPUT", "32x128"),
                ("GPU_BENCH_BATCHES", "8"),
                ("GPU_BENCH_STEPS", "1"),
                ("GPU_BENCH_PAIRS", "16"),
                ("GPU_BENCH_FRAMES", "20"),
                ("GPU_BENCH_LOADER_ARCH", "simple1"),
                ("GPU_BENCH_LOADER_INPUT", "32x128"),
                ("GPU_BENCH_TORCH", "cpu"),
            ])
            .output()
            .expect("bash runs");
        let log = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success() && log.contains("gpu-bench: "), "{log}");
        let read = |f: &str| std::fs::read_to_string(wd.join("gb").join(f)).unwrap();
        let v: Value = serde_json::from_str(&read("ours-b8-simple1.json")).unwrap();
        assert_schema_valid("bench-train.schema.json", &v);
        assert!(v["items"][0]["gpu"].is_string(), "{v}");
        let steps = read("steps.txt");
        assert!(steps.contains("| simple1, 32x128 | 8 | "), "{steps}");
        let agreement = read("agreement.txt");
        assert!(
            agreement.contains("within 1e-4: True") && agreement.contains("within 1e-2: True"),
            "{agreement}"
        );
        assert_eq!(read("loader-metrics.csv").lines().count(), 3, "{log}");
        assert!(read("log.txt").contains("done"));
    }
}

//! Behaviour every subcommand shares: help, exit codes, flag errors.

use crate::util::Workdir;

#[test]
fn help_lists_subcommands_and_exits_zero() {
    let wd = Workdir::new();
    let out = wd.ok(&["--help"]);
    assert_contains!(out, "synth");
    assert_contains!(out, "demo");
    for sub in [
        "synth",
        "ingest",
        "sets",
        "calibrate",
        "unwrap",
        "apply",
        "preview",
        "demo",
    ] {
        let help = wd.ok(&[sub, "--help"]);
        assert_contains!(help, "Example");
    }
    assert_contains!(wd.ok(&["bench", "unwrap", "--help"]), "Example");
    assert_contains!(wd.ok(&["bench", "effects", "--help"]), "Example");
}

/// README, "Exit codes": 0 success, 1 error, 2 usage error, 3 damage found by `verify` (its test is
/// in cli_materialize and reliability).
#[test]
fn exit_codes_tell_usage_errors_from_errors() {
    let wd = Workdir::new();
    let err = wd.usage_error(&["synth", "--bogus"]);
    assert_contains!(err, "--bogus");
    assert_contains!(wd.usage_error(&["frobnicate"]), "frobnicate");
    assert_contains!(wd.usage_error(&["synth", "--frames", "many"]), "many");
    assert_contains!(
        wd.usage_error(&["--progress-every", "0", "synth", "--out", "x"]),
        "above 0"
    );
    let err = wd.usage_error(&["--threads", "0", "synth", "--out", "x", "--frames", "1"]);
    assert_contains!(err, "--threads");
    // Well-formed, but the work fails: an error.
    assert_contains!(wd.fails(&["verify", "no-such-folder"]), "no-such-folder");
    wd.ok(&["--version"]);
}

/// A job's log (stderr not a terminal) gets a plain progress line every --progress-every seconds and a
/// last one when the task ends; --quiet silences them.
#[test]
fn progress_is_plain_lines_in_a_log_and_quiet_silences_it() {
    let wd = Workdir::new();
    let run = |extra: &[&str], out: &str| {
        let mut args = extra.to_vec();
        args.extend(["synth", "--out", out, "--frames", "40"]);
        let o = wd.run(&args);
        assert!(o.status.success());
        String::from_utf8(o.stderr).unwrap()
    };
    let log = run(&["--progress-every", "0.001"], "a");
    let lines: Vec<&str> = log.lines().filter(|l| l.starts_with("synth")).collect();
    assert!(lines.len() >= 2, "{log}");
    // 40 frames of each of the six sequences: `synth: 36/240 (15.0 %), 70.2/s, ETA 2.9s`, …, and the
    // last `synth: 240/240 (100.0 %), 71.3/s, done in 3.4s`.
    let first = lines[0];
    assert!(
        first.contains("/240 (") && first.contains("/s, ETA "),
        "{first}"
    );
    let last = lines[lines.len() - 1];
    assert!(
        last.contains(": 240/240 (100.0 %)") && last.contains("done in"),
        "{last}"
    );
    // At the default interval (30 s) a line comes only every 30 s and at the end of a task that has
    // printed one: a run shorter than 30 s prints none, a longer one (a slow machine) at most one per
    // 30 s and the last.
    let started = std::time::Instant::now();
    let log = run(&[], "b");
    let seconds = started.elapsed().as_secs_f64();
    let lines = log.lines().filter(|l| l.starts_with("synth")).count();
    if seconds < 30.0 {
        assert_eq!(lines, 0, "{log}");
    } else {
        assert!(lines <= (seconds / 30.0) as usize + 1, "{seconds} s: {log}");
    }
    assert!(!run(&["--quiet", "--progress-every", "0.001"], "c").contains("synth:"));
}

#[test]
fn the_schema_check_catches_violations() {
    let good = serde_json::json!({"cx": 320.5, "cy": 240.0, "r_inner": 40.0, "r_outer": 200.0,
        "height": 128, "width": 512, "theta0_deg": 0.0, "masks": []});
    crate::util::assert_schema_valid("calibration.schema.json", &good);
    let mut bad = good.clone();
    bad.as_object_mut().unwrap().remove("r_outer");
    bad["height"] = serde_json::json!(-3);
    let caught = std::panic::catch_unwind(|| {
        crate::util::assert_schema_valid("calibration.schema.json", &bad)
    });
    assert!(
        caught.is_err(),
        "a missing field and a negative height must fail validation"
    );
}

#[test]
fn a_closed_stdout_pipe_ends_a_command_quietly_with_exit_0() {
    // `coldforge synth … | head -1`: the reader is gone before the table is printed.
    let wd = Workdir::new();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_coldforge"))
        .args(["synth", "--out", "b", "--frames", "2"])
        .current_dir(wd.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}: {stderr}", out.status);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(wd.join("b/synth.json").exists(), "the work itself was done");
}

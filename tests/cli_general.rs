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

#[test]
fn unknown_flag_is_a_user_error() {
    let wd = Workdir::new();
    let err = wd.fails(&["synth", "--bogus"]);
    assert_contains!(err, "--bogus");
}

#[test]
fn zero_threads_is_refused() {
    let wd = Workdir::new();
    let err = wd.fails(&["--threads", "0", "synth", "--out", "x", "--frames", "1"]);
    assert_contains!(err, "--threads");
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

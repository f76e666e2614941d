//! Behaviour every subcommand shares: help, exit codes, flag errors.

use crate::util::Workdir;

#[test]
fn help_lists_subcommands_and_exits_zero() {
    let wd = Workdir::new();
    let out = wd.ok(&["--help"]);
    assert_contains!(out, "synth");
    assert_contains!(out, "demo");
    for sub in ["synth", "demo"] {
        let help = wd.ok(&[sub, "--help"]);
        assert_contains!(help, "Example:");
    }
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

//! Replays every committed fuzz input (`tests/fuzz/corpus/TARGET/*`, the cargo-fuzz corpora minimised,
//! and the crashes found, kept as regressions) through the same harness the fuzz targets run, so a
//! parser that panics on any of them fails `cargo test` on stable, no fuzzer needed.

#[path = "fuzz/harness.rs"]
mod harness;

use std::path::PathBuf;

fn corpus(target: &str) -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz/corpus")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

#[test]
fn every_target_has_a_corpus_and_replays_it_without_a_panic() {
    let mut failures = Vec::new();
    for (target, run) in harness::TARGETS {
        let files = corpus(target);
        assert!(
            files.len() >= 3,
            "target {target}: only {} corpus files",
            files.len()
        );
        for file in files {
            let data = std::fs::read(&file).unwrap();
            if std::panic::catch_unwind(|| run(&data)).is_err() {
                failures.push(file.display().to_string());
            }
        }
    }
    assert!(failures.is_empty(), "inputs that panic: {failures:#?}");
}

#[test]
fn the_fuzz_package_lists_every_target_of_the_harness() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz");
    let manifest = std::fs::read_to_string(root.join("Cargo.toml")).unwrap();
    for (target, _) in harness::TARGETS {
        assert!(
            manifest.contains(&format!("name = \"{target}\"")),
            "tests/fuzz/Cargo.toml has no [[bin]] {target}"
        );
        let source = std::fs::read_to_string(root.join(format!("fuzz_targets/{target}.rs")))
            .unwrap_or_else(|e| panic!("fuzz_targets/{target}.rs: {e}"));
        assert!(
            source.contains("harness::"),
            "{target} does not call the harness"
        );
    }
}

//! Test helpers: a scratch folder and a way to run the real binary in it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A scratch folder under the target directory, removed when dropped.
pub struct Workdir {
    dir: tempfile::TempDir,
    env: Vec<(String, String)>,
}

impl Workdir {
    /// A new empty folder.
    pub fn new() -> Workdir {
        let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
        std::fs::create_dir_all(&base).unwrap();
        Workdir {
            dir: tempfile::Builder::new()
                .prefix("coldforge-")
                .tempdir_in(base)
                .unwrap(),
            env: Vec::new(),
        }
    }

    /// Sets `name=value` in the environment of every command run in this folder from now on.
    #[cfg_attr(not(feature = "wgpu"), allow(dead_code))] // the wgpu device test's
    pub fn set_env(&mut self, name: &str, value: &str) {
        self.env.push((name.to_string(), value.to_string()));
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        self.dir.path()
    }

    /// A path inside the folder.
    pub fn join(&self, p: impl AsRef<Path>) -> PathBuf {
        self.dir.path().join(p)
    }

    /// Runs `coldforge ARGS` in the folder.
    pub fn run(&self, args: &[&str]) -> Output {
        Command::new(env!("CARGO_BIN_EXE_coldforge"))
            .args(args)
            .envs(self.env.iter().map(|(k, v)| (k, v)))
            .current_dir(self.path())
            .output()
            .expect("the binary runs")
    }

    /// Runs and asserts success; returns stdout.
    pub fn ok(&self, args: &[&str]) -> String {
        let out = self.run(args);
        assert!(
            out.status.success(),
            "coldforge {args:?} failed ({:?}):\n{}",
            out.status.code(),
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    }

    /// Runs and asserts an error (exit 1); returns stderr.
    pub fn fails(&self, args: &[&str]) -> String {
        self.fails_with(1, args)
    }

    /// Runs and asserts a usage error (exit 2: a wrong option or value); returns stderr.
    pub fn usage_error(&self, args: &[&str]) -> String {
        self.fails_with(2, args)
    }

    /// Runs and asserts exit `code` (README, "Exit codes"); returns stderr.
    pub fn fails_with(&self, code: i32, args: &[&str]) -> String {
        let out = self.run(args);
        assert_eq!(
            out.status.code(),
            Some(code),
            "coldforge {args:?} should exit {code}; stdout:\n{}\nstderr:\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        let err = String::from_utf8(out.stderr).unwrap();
        assert!(!err.contains("panicked"), "{err}");
        err
    }
}

/// All files under `dir`, relative, sorted, with their bytes.
pub fn tree(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut files: Vec<(PathBuf, Vec<u8>)> = walkdir::WalkDir::new(dir)
        .into_iter()
        .map(|e| e.unwrap())
        .filter(|e| e.file_type().is_file())
        .map(|e| {
            (
                e.path().strip_prefix(dir).unwrap().to_path_buf(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    files.sort();
    files
}

/// Every sample key of the shard folder `dir`, as its shards' sidecars (`NAME-XXXXXX.idx.json`) list
/// them, sorted.
pub fn sidecar_keys(dir: &Path) -> Vec<String> {
    let mut keys = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.to_string_lossy().ends_with(".idx.json") {
            let sidecar: serde_json::Value =
                serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
            for row in sidecar["samples"].as_array().unwrap() {
                keys.push(row[0].as_str().unwrap().to_string());
            }
        }
    }
    keys.sort();
    keys
}

/// Asserts that `haystack` contains `needle`, printing both otherwise.
macro_rules! assert_contains {
    ($haystack:expr, $needle:expr) => {{
        let (h, n) = (&$haystack, &$needle);
        assert!(
            h.contains(n.as_ref() as &str),
            "expected to find {:?} in:\n{}",
            n,
            h
        );
    }};
}

/// Validates `instance` against `schemas/NAME`, with every schema of `schemas/` available to `$ref`.
/// Panics listing every violation.
pub fn assert_schema_valid(name: &str, instance: &serde_json::Value) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("schemas");
    let load = |p: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
    };
    let mut options = jsonschema::options();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let schema = load(&entry.unwrap().path());
        let id = schema["$id"]
            .as_str()
            .expect("every schema has an $id")
            .to_string();
        options = options.with_resource(id, jsonschema::Resource::from_contents(schema).unwrap());
    }
    let validator = options.build(&load(&dir.join(name))).unwrap();
    let errors: Vec<String> = validator
        .iter_errors(instance)
        .map(|e| format!("{} at {}", e, e.instance_path))
        .collect();
    assert!(errors.is_empty(), "{name}: {errors:#?}");
}

/// Every row of a CSV as a JSON object, typed by the schema: columns the schema declares `number` or
/// `integer` become numbers (or stay text when they do not parse, so validation reports them).
pub fn csv_rows_as_json(path: &Path, schema: &str) -> Vec<serde_json::Value> {
    let schema: serde_json::Value = serde_json::from_slice(
        &std::fs::read(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("schemas")
                .join(schema),
        )
        .unwrap(),
    )
    .unwrap();
    let mut reader = csv::Reader::from_path(path).unwrap();
    let headers = reader.headers().unwrap().clone();
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            let mut obj = serde_json::Map::new();
            for (h, v) in headers.iter().zip(r.iter()) {
                let ty = schema["properties"][h]["type"].as_str().unwrap_or("string");
                let value = match ty {
                    "integer" => v
                        .parse::<i64>()
                        .map(serde_json::Value::from)
                        .unwrap_or_else(|_| v.into()),
                    "number" => v
                        .parse::<f64>()
                        .map(serde_json::Value::from)
                        .unwrap_or_else(|_| v.into()),
                    _ => v.into(),
                };
                obj.insert(h.to_string(), value);
            }
            serde_json::Value::Object(obj)
        })
        .collect()
}

/// `coldforge sets` with the paper preset, from `m/` into `s/`.
pub const PAPER_SETS: [&str; 7] = [
    "sets",
    "--manifests",
    "m",
    "--preset",
    "paper",
    "--out",
    "s",
];

/// A synthetic building with `frames` frames per sequence in `b/`, ingested into `m/`, with the paper's
/// sets in `s/`.
pub fn building_with_sets(wd: &Workdir, frames: &str) {
    wd.ok(&["synth", "--out", "b", "--frames", frames]);
    wd.ok(&["ingest", "b", "--out", "m"]);
    wd.ok(&PAPER_SETS);
}

/// The paper's training set 1 of a `building_with_sets` folder unwrapped at `size` into `p/`.
pub fn training_panoramas(wd: &Workdir, size: &str) {
    wd.ok(&[
        "unwrap",
        "--manifest",
        "s/training1.csv",
        "--calib",
        "b/synth.json",
        "--out",
        "p",
        "--size",
        size,
    ]);
}

/// `training_panoramas` × the `small` plan (12 variants) materialized into `sh/`.
pub fn small_shards(wd: &Workdir) {
    wd.ok(&[
        "materialize",
        "--plan",
        "small",
        "--set",
        "p/panoramas.csv",
        "--out",
        "sh",
    ]);
}

/// Whether a test may run that needs an outside tool: `found` says whether the tool is there. Without it
/// the test is skipped with a message naming what to install — unless `COLDFORGE_REQUIRE_<TOOL>` is set
/// (scripts/test and CI set it for what they provide), when a missing tool fails the test.
pub fn tool_or_skip(tool: &str, found: bool, install: &str) -> bool {
    if found {
        return true;
    }
    let require = format!("COLDFORGE_REQUIRE_{}", tool.to_uppercase());
    assert!(
        std::env::var_os(&require).is_none(),
        "{require} is set, but {tool} is missing: {install}"
    );
    eprintln!("skipping: {tool} is missing ({install})");
    false
}

/// The Python interpreter the tests run scripts with: `COLDFORGE_PYTHON` (scripts/test sets it to the
/// project's .venv, which has requirements-test.txt), never `python3` from PATH. None (the test skips)
/// when it is not set, unless COLDFORGE_REQUIRE_PYTHON is.
pub fn python() -> Option<PathBuf> {
    let python = std::env::var_os("COLDFORGE_PYTHON").map(PathBuf::from);
    tool_or_skip(
        "python",
        python.is_some(),
        "run the tests with scripts/test, which makes .venv and sets COLDFORGE_PYTHON",
    )
    .then(|| python.unwrap())
}

/// Runs the Python script `script` (a path from the repository root) with `args` on `python`,
/// requiring it to succeed (its output in the failure message); its standard output.
pub fn run_python(python: &Path, script: &str, args: &[&Path]) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(script);
    let out = Command::new(python).arg(&path).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{} {script} failed (scripts/test installs requirements-test.txt into .venv):\n{}{}",
        python.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Sends signal `signal` (2 SIGINT, 15 SIGTERM) to a child process.
pub fn send_signal(child: &std::process::Child, signal: i32) {
    unsafe extern "C" {
        #[link_name = "kill"]
        fn libc_kill(pid: i32, sig: i32) -> i32;
    }
    // SAFETY: kill(2) with the child's pid and a signal number; no memory is touched.
    let sent = unsafe { libc_kill(child.id() as i32, signal) };
    assert_eq!(sent, 0, "kill({}, {signal})", child.id());
}

/// The ROC AUC `coldforge evaluate` gives run `run` on `pairs.csv` over `p/panoramas.csv` (with `extra`
/// arguments, e.g. a device), its JSON checked against the schema.
pub fn roc_auc(wd: &Workdir, run: &str, extra: &[&str]) -> f64 {
    let mut args = vec![
        "evaluate",
        "--model",
        run,
        "--pairs",
        "pairs.csv",
        "--data",
        "p/panoramas.csv",
        "--json",
    ];
    args.extend_from_slice(extra);
    let v: serde_json::Value = serde_json::from_str(&wd.ok(&args)).unwrap();
    assert_schema_valid("eval.schema.json", &v);
    v["result"]["roc_auc"].as_f64().unwrap()
}

//! `coldforge bench index`: finding one sample in a shard folder of 100 M samples. Writes a key table of
//! that many records (`index.keys`) beside one real shard of a few samples, then times lookups: in this
//! process (the table opened, present and absent keys found) and as `coldforge get` in a process of its
//! own, with its wall time and peak memory, once with the files in the page cache and once with them
//! evicted from it first.
//!
//! With `pairs` > 0 it also writes the folder's `materialize.json`, `index.json` and `sources.csv` for as many sources of the
//! paper's plan (352 variants each) as make at least `records` samples, and times `coldforge pairs
//! --from` over it in a process of its own: the pair sampler's pool is built from those two files alone.
//!
//! The other records are synthetic — evenly spread hashes, all pointing at the shard's first sample — so
//! the table costs seconds to write rather than the hours 100 M real samples would take; a lookup walks
//! the same binary search over the same number of records either way.

use crate::dataset::keys::{self, Header, Record};
use crate::progress::Progress;
use crate::shard::{self, Codec, Container};
use crate::{Error, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A command the benchmark times as a child process of its own (its wall time and peak memory): the
/// caller, which knows the command line, makes the process.
#[derive(Debug, Clone, Copy)]
pub enum Child<'a> {
    /// `coldforge get`: sample `key` of the folder `dir` into the file `out`, quietly.
    Get {
        /// The shard folder.
        dir: &'a Path,
        /// The key.
        key: &'a str,
        /// The file written.
        out: &'a Path,
    },
    /// `coldforge pairs`: `count` pairs over the folder `from` into the pair list `out`, quietly.
    Pairs {
        /// The shard folder.
        from: &'a Path,
        /// Pairs.
        count: usize,
        /// The pair list.
        out: &'a Path,
    },
}

/// Makes the process of a [`Child`].
pub type Launch<'a> = dyn Fn(&Child<'_>) -> std::process::Command + 'a;

/// What to measure.
#[derive(Debug, Clone)]
pub struct Options {
    /// Records in the key table (the folder's samples).
    pub records: u64,
    /// Real samples in the one shard (each is looked up).
    pub real: usize,
    /// Absent keys looked up in this process.
    pub absent: usize,
    /// Runs of `coldforge get` per cache state.
    pub get_runs: usize,
    /// Whether the commands are run as child processes (the caller gives them: see [`run`]).
    pub children: bool,
    /// Where to write the folder (None: a temporary folder in `scratch`, removed afterwards).
    pub out: Option<PathBuf>,
    /// Pairs drawn by `coldforge pairs --from` over the simulated folder (0: not run; needs
    /// `children`).
    pub pairs: usize,
}

/// `bench index`'s report.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// "index".
    pub bench: &'static str,
    /// Records in the key table.
    pub records: u64,
    /// The key table's size (bytes).
    pub table_bytes: u64,
    /// Seconds to write the table.
    pub write_s: f64,
    /// Median time to open the table (µs).
    pub open_us: f64,
    /// Median time to find and read a present sample, table already open (µs).
    pub read_us: f64,
    /// Slowest of those reads (µs).
    pub read_max_us: f64,
    /// Median time to find that an absent key is absent (µs).
    pub absent_us: f64,
    /// `coldforge get` in a fresh process, files in the page cache: median wall time (ms).
    pub get_warm_ms: Option<f64>,
    /// The same with the table and the shard evicted from the page cache first (ms).
    pub get_evicted_ms: Option<f64>,
    /// The largest peak resident memory of those `get` processes (MiB).
    pub get_peak_rss_mib: Option<f64>,
    /// This process's peak resident memory (MiB): the writer streams, so it stays small too.
    pub bench_peak_rss_mib: Option<f64>,
    /// `coldforge pairs --from` over the simulated folder's index.json and sources.csv (None: not run).
    pub pairs: Option<PairsRun>,
}

/// `coldforge pairs --from` over the simulated folder, in a process of its own.
#[derive(Debug, Clone, Serialize)]
pub struct PairsRun {
    /// Sources in index.json and sources.csv.
    pub sources: usize,
    /// Their samples (sources × the plan's variants).
    pub samples: usize,
    /// Pairs drawn and written.
    pub pairs: usize,
    /// Wall time of the process (ms).
    pub wall_ms: f64,
    /// Its peak resident memory (MiB).
    pub peak_rss_mib: f64,
}

/// Writes `materialize.json`, `index.json` and `sources.csv` for `sources` sources of the paper's plan (rooms and positions
/// on a grid), shards listed but not written: what `Pool::from_shards` reads.
fn write_pair_inputs(dir: &Path, sources: usize) -> Result<usize> {
    use crate::dataset::{Config, Index, SOURCE_COLUMNS, SOURCES_FILE};
    const ROOMS: usize = 9;
    let keys: Vec<String> = (0..sources).map(|i| format!("src-{i:07}")).collect();
    let config = Config {
        format: crate::dataset::FORMAT.into(),
        name: "bench".into(),
        plan: crate::plan::Plan::paper(),
        seed: 1,
        codec: Codec::Jpg,
        quality: 95,
        encoder: crate::image_io::jpeg_encoder_name().into(),
        zstd: crate::shard::zstd_library(),
        shard_size: 4096,
        zstd_level: 3,
        zstd_literals: crate::shard::Literals::for_codec(Codec::Jpg),
        container: Container::TarZst,
        classes: (0..ROOMS).map(|r| format!("room-{r}")).collect(),
        sources: keys.clone(),
        k_b: None,
        order: crate::dataset::OrderKind::Feistel,
        unwrap: None,
    };
    let total = config.total();
    crate::files::write_json(&dir.join("materialize.json"), &config)?;
    let shards = (0..config.shards())
        .map(|s| shard::ShardInfo {
            name: config.shard_name(s),
            samples: config.shard_range(s).len(),
            bytes: 0,
            sha256: String::new(),
        })
        .collect();
    crate::files::write_json(
        &dir.join("index.json"),
        &Index {
            config,
            total,
            shards,
        },
    )?;
    let rows = keys.iter().enumerate().map(|(i, key)| {
        let room = i % ROOMS;
        let (x, y) = (
            room as f64 * 20.0 + (i / ROOMS % 100) as f64 * 0.1,
            (i / ROOMS / 100) as f64 * 0.01,
        );
        [
            key.clone(),
            "training".into(),
            "bench".into(),
            "cloudy".into(),
            format!("room-{room}"),
            x.to_string(),
            y.to_string(),
            "0".into(),
        ]
    });
    crate::manifest::write_csv(&dir.join(SOURCES_FILE), &SOURCE_COLUMNS, rows)?;
    Ok(total)
}

/// Runs `command` to its end, returning its wall time (ms) and its own peak resident memory (MiB, from
/// `wait4`).
fn measured(mut command: std::process::Command) -> Result<(f64, f64)> {
    use std::io::Read as _;
    let t = Instant::now();
    let mut child = command
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .map_err(|e| Error::invalid(format!("bench index: cannot start {command:?}: {e}")))?;
    let mut stderr = String::new();
    if let Some(mut pipe) = child.stderr.take() {
        // A read error only loses the message, not the result.
        let _ = pipe.read_to_string(&mut stderr);
    }
    let (mut status, pid) = (0, child.id() as libc::pid_t);
    // SAFETY: waits for our own child and fills the status and the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    let ms = t.elapsed().as_secs_f64() * 1e3;
    if rc != pid || !libc::WIFEXITED(status) || libc::WEXITSTATUS(status) != 0 {
        return Err(Error::invalid(format!(
            "bench index: {command:?} failed: {stderr}"
        )));
    }
    Ok((ms, usage.ru_maxrss as f64 / 1024.0))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Drops `path`'s pages from the page cache (clean pages only; no privileges needed).
fn evict(path: &Path) -> Result<()> {
    use std::os::fd::AsRawFd as _;
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    // SAFETY: a valid open descriptor; the call only advises the kernel.
    let rc = unsafe { libc::posix_fadvise(f.as_raw_fd(), 0, 0, libc::POSIX_FADV_DONTNEED) };
    if rc != 0 {
        return Err(Error::io(path, std::io::Error::from_raw_os_error(rc)));
    }
    Ok(())
}

/// The real shard: `real` samples of the built-in panorama, keys `bench-NNNNNNNNN-v000`.
fn write_real_shard(dir: &Path, header: &Header, real: usize) -> Result<Vec<(String, Record)>> {
    let (pano, _) = super::inputs::panorama(None)?;
    let image = header.codec.encode(&pano, 95)?;
    let keys: Vec<String> = (0..real).map(|i| format!("bench-{i:09}-v000")).collect();
    let frames = keys
        .iter()
        .map(|key| {
            let meta = serde_json::json!({ "key": key }).to_string();
            shard::sample_frame(
                header.container,
                key,
                header.codec.ext(),
                &image,
                meta.as_bytes(),
                None,
                shard::Zstd {
                    level: 3,
                    literals: shard::Literals::for_codec(header.codec),
                },
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let (_, _, spans) = shard::write_shard(
        &dir.join(header.shard_name(0)),
        header.container,
        frames.iter().map(Vec::as_slice),
    )?;
    Ok(keys
        .into_iter()
        .zip(spans)
        .map(|(key, (offset, length))| {
            let record = Record {
                hash: keys::key_hash(&key),
                shard: 0,
                offset,
                length: length as u32,
            };
            (key, record)
        })
        .collect())
}

/// The table's records in order: `synthetic` evenly spread hashes (the `i`-th in the `i`-th of as many
/// equal stretches of the hash range, at a seeded place within it) merged with the real ones.
fn records(
    synthetic: u64,
    mut real: Vec<Record>,
    filler: Record,
    progress: &dyn Progress,
) -> impl Iterator<Item = Record> + '_ {
    use rand::Rng as _;
    real.sort_unstable();
    let step = (u64::MAX / synthetic.max(1)).max(1);
    let mut rng = crate::seed::rng(crate::seed::derive(1, "bench-index", 0));
    let mut fake = (0..synthetic)
        .map(move |i| Record {
            hash: i * step + rng.random_range(0..step),
            ..filler
        })
        .peekable();
    let mut real = real.into_iter().peekable();
    let mut done = 0u64;
    std::iter::from_fn(move || {
        let next = match (fake.peek(), real.peek()) {
            (Some(f), Some(r)) if r <= f => real.next(),
            (Some(_), _) => fake.next(),
            (None, _) => real.next(),
        };
        done += 1;
        if done.is_multiple_of(1 << 20) {
            progress.advance(1 << 20);
        }
        next
    })
}

/// Runs the benchmark.
///
/// # Errors
/// Fewer records than real samples, no real sample; a write failure; a lookup that fails or finds the
/// wrong sample (a bug); a `get` child that fails.
pub fn run(
    o: &Options,
    scratch: &Path,
    progress: &dyn Progress,
    launch: Option<&Launch<'_>>,
) -> Result<Report> {
    if o.real == 0 || o.records < o.real as u64 {
        return Err(Error::invalid(format!(
            "bench index: ⟨records⟩ ({}) must be at least the real samples ({}), which must be at least 1",
            o.records, o.real
        )));
    }
    let temp;
    let dir = match &o.out {
        Some(d) => {
            std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
            d.clone()
        }
        None => {
            temp = tempfile::Builder::new()
                .prefix("bench-index-")
                .tempdir_in(scratch)
                .map_err(|e| Error::io(scratch, e))?;
            temp.path().to_path_buf()
        }
    };
    let header = Header {
        records: o.records,
        shards: 1,
        container: Container::TarZst,
        codec: Codec::Jpg,
        format: crate::dataset::FORMAT.into(),
        name: "bench".into(),
    };
    let real = write_real_shard(&dir, &header, o.real)?;
    let t = Instant::now();
    progress.start("writing the key table", o.records);
    keys::write_sorted(
        &dir,
        &header,
        records(
            o.records - o.real as u64,
            real.iter().map(|(_, r)| *r).collect(),
            real[0].1,
            progress,
        ),
    )?;
    progress.finish();
    let write_s = t.elapsed().as_secs_f64();
    let table_path = dir.join(keys::KEYS_FILE);
    let table_bytes = std::fs::metadata(&table_path)
        .map_err(|e| Error::io(&table_path, e))?
        .len();

    let mut open = Vec::new();
    for _ in 0..20 {
        let t = Instant::now();
        std::hint::black_box(keys::KeyTable::open(&dir)?);
        open.push(t.elapsed().as_secs_f64() * 1e6);
    }
    let table = keys::KeyTable::open(&dir)?;
    let mut reads = Vec::new();
    for (key, _) in &real {
        let t = Instant::now();
        let (_, json) = table.read(key)?;
        reads.push(t.elapsed().as_secs_f64() * 1e6);
        let meta: serde_json::Value = serde_json::from_slice(&json)
            .map_err(|e| Error::invalid(format!("bench index: sample {key}: {e}")))?;
        if meta["key"] != key.as_str() {
            return Err(Error::invalid(format!(
                "bench index: looking up {key} found {}",
                meta["key"]
            )));
        }
    }
    let mut absent = Vec::new();
    for i in 0..o.absent.max(1) {
        let key = format!("absent-{i:09}-v000");
        let t = Instant::now();
        let found = table.candidates(&key)?;
        absent.push(t.elapsed().as_secs_f64() * 1e6);
        // A synthetic record may share the hash (odds ~records/2^64); the shard then rejects it.
        if !found.is_empty() && table.read(&key).is_ok() {
            return Err(Error::invalid(format!("bench index: found absent {key}")));
        }
    }
    let read_max_us = reads.iter().copied().fold(0.0, f64::max);

    let (mut get_warm_ms, mut get_evicted_ms, mut get_peak_rss_mib) = (None, None, None);
    if let Some(launch) = launch.filter(|_| o.children && o.get_runs > 0) {
        let out = dir.join("got.jpg");
        let shard = dir.join(header.shard_name(0));
        let get = |key: &str, cold: bool| -> Result<(f64, f64)> {
            if cold {
                evict(&table_path)?;
                evict(&shard)?;
            }
            measured(launch(&Child::Get {
                dir: &dir,
                key,
                out: &out,
            }))
        };
        let runs = o.get_runs;
        let keys: Vec<&str> = (0..runs).map(|i| real[i % real.len()].0.as_str()).collect();
        let warm: Vec<(f64, f64)> = keys.iter().map(|k| get(k, false)).collect::<Result<_>>()?;
        let evicted: Vec<(f64, f64)> = keys.iter().map(|k| get(k, true)).collect::<Result<_>>()?;
        get_peak_rss_mib = warm
            .iter()
            .chain(&evicted)
            .map(|&(_, rss)| rss)
            .reduce(f64::max);
        get_warm_ms = Some(median(warm.iter().map(|&(ms, _)| ms).collect()));
        get_evicted_ms = Some(median(evicted.iter().map(|&(ms, _)| ms).collect()));
    }
    let pairs = match launch {
        Some(launch) if o.children && o.pairs > 0 => {
            let variants = crate::plan::Plan::paper().variants();
            let sources = (o.records as usize).div_ceil(variants);
            progress.start("writing index.json and sources.csv", 1);
            let samples = write_pair_inputs(&dir, sources)?;
            progress.finish();
            let out = dir.join("pairs.csv");
            let (wall_ms, peak_rss_mib) = measured(launch(&Child::Pairs {
                from: &dir,
                count: o.pairs,
                out: &out,
            }))?;
            Some(PairsRun {
                sources,
                samples,
                pairs: o.pairs,
                wall_ms,
                peak_rss_mib,
            })
        }
        _ => None,
    };
    Ok(Report {
        bench: "index",
        records: o.records,
        table_bytes,
        write_s,
        open_us: median(open),
        read_us: median(reads),
        read_max_us,
        absent_us: median(absent),
        get_warm_ms,
        get_evicted_ms,
        get_peak_rss_mib,
        bench_peak_rss_mib: super::peak_rss_mib(),
        pairs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_table_finds_every_real_sample_and_no_absent_one() {
        let scratch = tempfile::tempdir().unwrap();
        let r = run(
            &Options {
                records: 5000,
                real: 3,
                absent: 50,
                get_runs: 0,
                children: false,
                out: None,
                pairs: 0,
            },
            scratch.path(),
            &crate::progress::Silent,
            None,
        )
        .unwrap();
        let header = 8 + 8 + 4 + 1 + 1 + 2 + 18 + 2 + "bench".len() as u64;
        assert_eq!(r.table_bytes, header.div_ceil(8) * 8 + 5000 * 24);
        assert!(r.get_warm_ms.is_none());
    }

    #[test]
    fn the_synthetic_records_are_in_order_and_counted() {
        let filler = Record {
            hash: 0,
            shard: 0,
            offset: 0,
            length: 1,
        };
        let real = vec![
            Record { hash: 7, ..filler },
            Record {
                hash: u64::MAX,
                ..filler
            },
        ];
        let all: Vec<Record> = records(1000, real, filler, &crate::progress::Silent).collect();
        assert_eq!(all.len(), 1002);
        assert!(all.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!(all.last().unwrap().hash, u64::MAX);
    }
}

//! `materialize`: plan × set → sharded archives, deterministic, resumable and splittable across workers.
//!
//! Every (source, variant) pair is a sample; a seeded permutation spreads them over shards so each shard
//! mixes sources, rooms and variants. Shard `s` holds samples `perm[s·size .. (s+1)·size]`, so its bytes
//! depend only on the plan, the seed and the sources: worker K of N writes the shards `s ≡ K (mod N)`, a
//! resumed run skips shards already complete, and either gives the bytes one uninterrupted run would.
//! Each shard is renamed into place only when complete, then gets a sidecar `NAME-XXXXXX.idx.json` of its
//! samples' locations (a shard is done only with both); `index.json` is assembled from the sidecars last,
//! atomically.

use crate::manifest::FrameRecord;
use crate::plan::Plan;
use crate::shard::{self, Codec, Location, SampleMeta, ShardInfo};
use crate::{Error, Result, seed};
use indicatif::ProgressBar;
use rand::Rng as _;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A source image with what its samples inherit.
#[derive(Debug, Clone)]
pub struct Source {
    /// Its frame.
    pub frame: FrameRecord,
    /// Its set name.
    pub set: String,
    /// The panorama.
    pub image: image::RgbImage,
}

/// What a dataset is: everything its bytes depend on (`materialize.json`, checked on every run).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Format tag.
    pub format: String,
    /// Shard name prefix.
    pub name: String,
    /// The plan.
    pub plan: Plan,
    /// The plan seed.
    pub seed: u64,
    /// Image codec.
    pub codec: Codec,
    /// JPEG quality.
    pub quality: u8,
    /// The JPEG encoder of the build that wrote the shards (another one writes other bytes).
    pub encoder: String,
    /// Samples per shard.
    pub shard_size: usize,
    /// zstd level of the sample frames.
    pub zstd_level: i32,
    /// Source keys, in order.
    pub sources: Vec<String>,
}

impl Config {
    /// Samples in all.
    pub fn total(&self) -> usize {
        self.sources.len() * self.plan.variants()
    }

    /// Shards in all.
    pub fn shards(&self) -> usize {
        self.total().div_ceil(self.shard_size.max(1))
    }

    /// The file name of shard `s`.
    pub fn shard_name(&self, s: usize) -> String {
        format!("{}-{s:06}.tar.zst", self.name)
    }

    /// The seeded order of all samples: `order[j]` = source × variants + variant.
    pub fn order(&self) -> Vec<u32> {
        let total = self.total();
        let mut order: Vec<u32> = (0..total as u32).collect();
        let mut rng = seed::rng(seed::derive(self.seed, "shard-order", total as u64));
        for i in (1..total).rev() {
            order.swap(i, rng.random_range(0..=i));
        }
        order
    }
}

/// A shard's sidecar: its summary and its samples' (key, offset, length).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sidecar {
    /// The shard.
    pub shard: ShardInfo,
    /// Its samples, in file order.
    pub samples: Vec<(String, u64, u64)>,
}

/// `index.json` (`schemas/index.schema.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Index {
    /// The dataset.
    pub config: Config,
    /// Samples in all.
    pub total: usize,
    /// The shards, in order.
    pub shards: Vec<ShardInfo>,
    /// Every key: shard index, byte offset and length of its frame.
    pub samples: BTreeMap<String, Location>,
}

/// What a run did.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Shards written now.
    pub written: usize,
    /// Shards found complete and kept.
    pub kept: usize,
    /// Samples written now.
    pub samples_written: usize,
    /// Whether index.json was written.
    pub indexed: bool,
}

/// The sample key of variant `v` of `source`.
pub fn sample_key(source: &str, v: usize) -> String {
    format!("{source}-v{v:03}")
}

/// The source key of a sample key (`SOURCE-vNNN`), or None for another shape.
pub fn source_of(key: &str) -> Option<&str> {
    let (source, v) = key.rsplit_once("-v")?;
    (!source.is_empty() && !v.is_empty() && v.bytes().all(|b| b.is_ascii_digit())).then_some(source)
}

/// The file in a shard folder giving each source's set, sequence, room and pose
/// (`schemas/sources.schema.json`): what a sample inherits, for readers that need labels without opening
/// every sample (the pair sampler, the trainer).
pub const SOURCES_FILE: &str = "sources.csv";

/// The columns of [`SOURCES_FILE`].
pub const SOURCE_COLUMNS: [&str; 8] = ["key", "set", "seq", "condition", "room", "x", "y", "yaw"];

/// Writes [`SOURCES_FILE`] (atomically; the same bytes on every run, and every worker, over the same
/// sources).
fn write_sources(out: &Path, sources: &[Source]) -> Result<()> {
    let path = out.join(SOURCES_FILE);
    let mut w = csv::Writer::from_writer(Vec::new());
    let failed = |e: csv::Error| Error::format(&path, None, format!("cannot write: {e}"));
    w.write_record(SOURCE_COLUMNS).map_err(failed)?;
    for s in sources {
        let f = &s.frame;
        w.write_record([
            f.key.as_str(),
            &s.set,
            &f.seq,
            f.condition.as_str(),
            &f.room,
            &f.x.to_string(),
            &f.y.to_string(),
            &f.yaw.to_string(),
        ])
        .map_err(failed)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| Error::format(&path, None, e.to_string()))?;
    crate::synth::write_atomic(&path, &bytes)
}

fn sidecar_path(out: &Path, config: &Config, s: usize) -> PathBuf {
    out.join(format!("{}-{s:06}.idx.json", config.name))
}

/// Checks or writes `materialize.json`: a folder holds one dataset.
fn claim(out: &Path, config: &Config) -> Result<()> {
    let path = out.join("materialize.json");
    if path.exists() {
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
        let old: Config = serde_json::from_str(&text)
            .map_err(|e| Error::format(&path, Some(e.line() as u64), e.to_string()))?;
        if &old != config {
            return Err(Error::invalid(format!(
                "{} holds another dataset (its materialize.json differs: plan, seed, codec, encoder, shard size or sources); use another --out or remove it",
                out.display()
            )));
        }
        return Ok(());
    }
    crate::synth::write_atomic(
        &path,
        &serde_json::to_vec_pretty(config).expect("a config serializes"),
    )
}

/// The encoded image of variant `v` of `source`, computed alone, as it is stored.
///
/// # Errors
/// A plan or encoder failure.
pub fn regenerate(config: &Config, source: &Source, v: usize) -> Result<Vec<u8>> {
    let (w, h) = source.image.dimensions();
    let recipe = config
        .plan
        .recipe(config.seed, &source.frame.key, v, w, h)
        .map_err(Error::invalid)?;
    config
        .codec
        .encode(&recipe.apply(&source.image), config.quality)
}

/// One sample's frame.
fn make_sample(config: &Config, sources: &[Source], i: u32) -> Result<(String, Vec<u8>)> {
    let variants = config.plan.variants();
    let (src, v) = (&sources[i as usize / variants], i as usize % variants);
    let (w, h) = src.image.dimensions();
    let recipe = config
        .plan
        .recipe(config.seed, &src.frame.key, v, w, h)
        .map_err(Error::invalid)?;
    let img = recipe.apply(&src.image);
    let key = sample_key(&src.frame.key, v);
    let meta = SampleMeta {
        key: key.clone(),
        source: src.frame.key.clone(),
        room: src.frame.room.clone(),
        x: src.frame.x,
        y: src.frame.y,
        yaw: src.frame.yaw,
        set: src.set.clone(),
        recipe_text: recipe.to_string(),
        recipe,
        plan: config.plan.name.clone(),
        seed: config.seed,
        variant: v,
    };
    let json = serde_json::to_vec(&meta).expect("metadata serializes");
    let data = config.codec.encode(&img, config.quality)?;
    Ok((
        key.clone(),
        shard::sample_frame(&key, config.codec.ext(), &data, &json, config.zstd_level)?,
    ))
}

/// Writes the shards of `worker` (k, n) — all of them for (0, 1) — skipping complete ones, and, when every
/// shard is there, `index.json`.
///
/// # Errors
/// Another dataset in `out`, a source or encoder failure, a write failure (naming the file).
pub fn materialize(
    out: &Path,
    config: &Config,
    sources: &[Source],
    worker: (usize, usize),
    progress: &ProgressBar,
) -> Result<Report> {
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    claim(out, config)?;
    write_sources(out, sources)?;
    let order = config.order();
    let (k, n) = worker;
    let mine: Vec<usize> = (0..config.shards()).filter(|s| s % n == k).collect();
    progress.set_length((mine.len() * config.shard_size).min(config.total()) as u64);
    let mut report = Report {
        written: 0,
        kept: 0,
        samples_written: 0,
        indexed: false,
    };
    // Writing a shard (hashing, writing, syncing) runs on its own thread while the next shard's samples
    // are made, so both cores stay busy; at most one shard waits to be written.
    std::thread::scope(|scope| -> Result<()> {
        let mut pending: Option<std::thread::ScopedJoinHandle<'_, Result<()>>> = None;
        for s in mine {
            let range = s * config.shard_size..((s + 1) * config.shard_size).min(config.total());
            let (shard_path, side) = (out.join(config.shard_name(s)), sidecar_path(out, config, s));
            if shard_path.exists() && side.exists() {
                report.kept += 1;
                progress.inc(range.len() as u64);
                continue;
            }
            let samples: Vec<(String, Vec<u8>)> = order[range.clone()]
                .par_iter()
                .map(|&i| {
                    let r = make_sample(config, sources, i);
                    progress.inc(1);
                    r
                })
                .collect::<Result<_>>()?;
            if let Some(previous) = pending.take() {
                previous.join().expect("the shard writer does not panic")?;
            }
            report.written += 1;
            report.samples_written += samples.len();
            let name = config.shard_name(s);
            pending =
                Some(scope.spawn(move || write_with_sidecar(&shard_path, &side, name, &samples)));
        }
        if let Some(last) = pending.take() {
            last.join().expect("the shard writer does not panic")?;
        }
        Ok(())
    })?;
    if (0..config.shards())
        .all(|s| out.join(config.shard_name(s)).exists() && sidecar_path(out, config, s).exists())
    {
        write_index(out, config)?;
        report.indexed = true;
    }
    Ok(report)
}

/// Writes a shard and then its sidecar. The shard goes into place (from a temporary name) complete; a
/// shard counts as done only with its sidecar, so a run killed between the two rewrites it, identically.
fn write_with_sidecar(
    shard_path: &Path,
    side: &Path,
    name: String,
    samples: &[(String, Vec<u8>)],
) -> Result<()> {
    let (bytes, sha256, spans) =
        shard::write_shard(shard_path, samples.iter().map(|(_, f)| f.as_slice()))?;
    let sidecar = Sidecar {
        shard: ShardInfo {
            name,
            samples: samples.len(),
            bytes,
            sha256,
        },
        samples: samples
            .iter()
            .zip(&spans)
            .map(|((key, _), &(o, l))| (key.clone(), o, l))
            .collect(),
    };
    crate::synth::write_atomic(
        side,
        &serde_json::to_vec(&sidecar).expect("a sidecar serializes"),
    )
}

/// Assembles `index.json` from the sidecars (the `--merge` of a distributed run).
///
/// # Errors
/// A missing or unreadable sidecar (naming the shard), duplicate keys, a write failure.
pub fn write_index(out: &Path, config: &Config) -> Result<Index> {
    let mut shards = Vec::with_capacity(config.shards());
    let mut samples = BTreeMap::new();
    for s in 0..config.shards() {
        let side = sidecar_path(out, config, s);
        let text = std::fs::read_to_string(&side).map_err(|e| {
            Error::invalid(format!(
                "shard {} is not complete ({}: {e}); run the missing workers first",
                config.shard_name(s),
                side.display()
            ))
        })?;
        let sc: Sidecar = serde_json::from_str(&text)
            .map_err(|e| Error::format(&side, Some(e.line() as u64), e.to_string()))?;
        for (key, offset, length) in sc.samples {
            if samples.insert(key.clone(), (s, offset, length)).is_some() {
                return Err(Error::format(
                    &side,
                    None,
                    format!("key {key} appears twice"),
                ));
            }
        }
        shards.push(sc.shard);
    }
    let index = Index {
        config: config.clone(),
        total: samples.len(),
        shards,
        samples,
    };
    crate::synth::write_atomic(
        &out.join("index.json"),
        &serde_json::to_vec(&index).expect("an index serializes"),
    )?;
    Ok(index)
}

/// Reads `index.json`.
///
/// # Errors
/// A missing or malformed index (naming the field).
pub fn read_index(dir: &Path) -> Result<Index> {
    let path = dir.join("index.json");
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    parse_index(&text, &path)
}

/// Parses index text, naming `path` in its errors, and checks that it holds together
/// ([`Index::check`]), so that readers can trust its shard numbers.
///
/// # Errors
/// Bad JSON or fields (with line), or an index that contradicts itself.
pub fn parse_index(text: &str, path: &Path) -> Result<Index> {
    let index: Index = serde_json::from_str(text).map_err(|e| {
        Error::format(
            path,
            Some(e.line() as u64),
            format!("not a shard index: {e}"),
        )
    })?;
    index.check().map_err(|m| {
        Error::format(
            path,
            None,
            format!("{m}; the index is damaged: rebuild it with `coldforge materialize --merge`"),
        )
    })?;
    Ok(index)
}

impl Index {
    /// Reads sample `key` of the shard folder `dir` (one seek, one frame): its image bytes and metadata,
    /// checked to be the member the index promises.
    ///
    /// # Errors
    /// A key the index lacks; a missing, truncated or damaged shard, or an index that does not match it
    /// (naming the shard and key).
    pub fn read(&self, dir: &Path, key: &str) -> Result<(Vec<u8>, Vec<u8>)> {
        let &(s, offset, length) = self.samples.get(key).ok_or_else(|| {
            Error::invalid(format!(
                "{}: no sample with key `{key}` in index.json ({} samples)",
                dir.display(),
                self.total
            ))
        })?;
        // `check` (run on every index read) made sure the shard number is in range.
        let path = dir.join(&self.shards[s].name);
        let fail = |m: String| {
            Error::image(
                &path,
                format!(
                    "sample {key}: {m} (`coldforge verify {}` lists every damaged sample)",
                    dir.display()
                ),
            )
        };
        let (name, image, json) = shard::read_sample(&path, offset, length).map_err(fail)?;
        let want = format!("{key}.{}", self.config.codec.ext());
        if name != want {
            return Err(fail(format!(
                "the index points at member {name}, not {want}: index and shard do not match"
            )));
        }
        Ok((image, json))
    }

    /// Checks that the index agrees with itself: its totals, its shard list against its config (count
    /// and names), and every sample's shard number and span within its shard's recorded size.
    ///
    /// # Errors
    /// The first contradiction, naming the shard or key.
    pub fn check(&self) -> std::result::Result<(), String> {
        if self.config.shard_size == 0 {
            return Err("config.shard_size is 0".into());
        }
        if self.total != self.samples.len() {
            return Err(format!(
                "`total` is {}, but `samples` lists {}",
                self.total,
                self.samples.len()
            ));
        }
        if self.shards.len() != self.config.shards() {
            return Err(format!(
                "it lists {} shards, but its config makes {}",
                self.shards.len(),
                self.config.shards()
            ));
        }
        for (s, info) in self.shards.iter().enumerate() {
            if info.name != self.config.shard_name(s) {
                return Err(format!(
                    "shard #{s} is named {}, expected {}",
                    info.name,
                    self.config.shard_name(s)
                ));
            }
        }
        let listed: usize = self.shards.iter().map(|i| i.samples).sum();
        if listed != self.total {
            return Err(format!(
                "its shards hold {listed} samples in all, but `total` is {}",
                self.total
            ));
        }
        for (key, &(s, offset, length)) in &self.samples {
            let Some(info) = self.shards.get(s) else {
                return Err(format!(
                    "sample {key} is in shard #{s}, but there are {} shards",
                    self.shards.len()
                ));
            };
            if length == 0
                || offset
                    .checked_add(length)
                    .is_none_or(|end| end > info.bytes)
            {
                return Err(format!(
                    "sample {key} spans bytes {offset}+{length}, outside {} ({} bytes)",
                    info.name, info.bytes
                ));
            }
        }
        Ok(())
    }
}

/// Reads `materialize.json` (for `--merge`).
///
/// # Errors
/// A missing or malformed file.
pub fn read_config(dir: &Path) -> Result<Config> {
    let path = dir.join("materialize.json");
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    serde_json::from_str(&text)
        .map_err(|e| Error::format(&path, Some(e.line() as u64), e.to_string()))
}

/// One problem `verify` found.
#[derive(Debug, Clone, Serialize)]
pub struct Problem {
    /// The shard.
    pub shard: String,
    /// The key, where one sample is concerned.
    pub key: Option<String>,
    /// What is wrong.
    pub problem: String,
}

/// Checks every shard against the index: present, size, SHA-256, sample count; every sample's frame
/// decompresses, its members are `KEY.<ext>` and `KEY.json`, its image decodes, its metadata parses and
/// names its key. Returns every problem found.
pub fn verify(dir: &Path, index: &Index, progress: &ProgressBar) -> Vec<Problem> {
    use sha2::Digest;
    let mut by_shard: Vec<Vec<(&String, u64, u64)>> = vec![Vec::new(); index.shards.len()];
    let mut problems = Vec::new();
    for (key, &(s, o, l)) in &index.samples {
        match by_shard.get_mut(s) {
            Some(v) => v.push((key, o, l)),
            None => problems.push(Problem {
                shard: format!("#{s}"),
                key: Some(key.clone()),
                problem: "the index names a shard that does not exist".into(),
            }),
        }
    }
    progress.set_length(index.samples.len() as u64);
    let per_shard: Vec<Vec<Problem>> = index
        .shards
        .par_iter()
        .zip(by_shard.par_iter())
        .map(|(info, keys)| {
            let path = dir.join(&info.name);
            let p = |key: Option<&String>, problem: String| Problem {
                shard: info.name.clone(),
                key: key.cloned(),
                problem,
            };
            let mut found = Vec::new();
            let bytes = match std::fs::read(&path) {
                Ok(b) => b,
                Err(e) => return vec![p(None, format!("missing or unreadable: {e}"))],
            };
            if bytes.len() as u64 != info.bytes {
                found.push(p(
                    None,
                    format!("{} bytes, the index says {}", bytes.len(), info.bytes),
                ));
            }
            let sha = format!("{:x}", sha2::Sha256::digest(&bytes));
            if sha != info.sha256 {
                found.push(p(
                    None,
                    "SHA-256 differs from the index: the shard is damaged or was replaced".into(),
                ));
            }
            if keys.len() != info.samples {
                found.push(p(
                    None,
                    format!(
                        "the index lists {} samples for it, its summary {}",
                        keys.len(),
                        info.samples
                    ),
                ));
            }
            found.extend(check_tiling(&bytes, keys).into_iter().map(|m| p(None, m)));
            for &(key, o, l) in keys {
                progress.inc(1);
                let check = || -> std::result::Result<(), String> {
                    let (img_name, img, json) =
                        shard::read_sample_from(std::io::Cursor::new(&bytes), o, l)?;
                    let want = format!("{key}.{}", index.config.codec.ext());
                    if img_name != want {
                        return Err(format!(
                            "the index points at member {img_name}, not {want}: index and shard do not match"
                        ));
                    }
                    index
                        .config
                        .codec
                        .decode(&img)
                        .map_err(|e| format!("image does not decode: {e}"))?;
                    let meta: SampleMeta = serde_json::from_slice(&json)
                        .map_err(|e| format!("metadata does not match its schema: {e}"))?;
                    if &meta.key != key {
                        return Err(format!("metadata names key {}", meta.key));
                    }
                    Ok(())
                };
                if let Err(e) = check() {
                    found.push(p(Some(key), e));
                }
            }
            found
        })
        .collect();
    problems.extend(per_shard.into_iter().flatten());
    problems
}

/// Checks that a shard is its samples' frames back to back from byte 0, then the end-of-archive frame,
/// so that damage outside every sample (between frames, or in the end frame) is found too.
fn check_tiling(bytes: &[u8], keys: &[(&String, u64, u64)]) -> Vec<String> {
    let mut spans: Vec<(u64, u64)> = keys.iter().map(|&(_, o, l)| (o, l)).collect();
    spans.sort_unstable();
    let mut problems = Vec::new();
    let mut end = 0u64;
    for (o, l) in spans {
        if o != end {
            problems.push(format!(
                "bytes {end}..{o} belong to no sample of the index (the index and the shard disagree)"
            ));
        }
        end = end.max(o.saturating_add(l));
    }
    let size = bytes.len() as u64;
    let tail = bytes.get(end as usize..).unwrap_or_default();
    let ok = zstd::decode_all(tail).is_ok_and(|t| t.len() == 1024 && t.iter().all(|&b| b == 0));
    if end <= size && !ok {
        problems.push(format!(
            "the end-of-archive frame (bytes {end}..{size}) is missing or damaged"
        ));
    }
    problems
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiling_finds_gaps_and_a_damaged_end_frame() {
        let end = shard::end_frame().unwrap();
        let (a, b) = (String::from("a"), String::from("b"));
        let mut file = vec![7u8; 30];
        file.extend(&end);
        assert!(check_tiling(&file, &[(&a, 0, 10), (&b, 10, 20)]).is_empty());
        let gap = check_tiling(&file, &[(&a, 0, 10), (&b, 12, 18)]);
        assert_eq!(gap.len(), 1, "{gap:?}");
        assert!(gap[0].starts_with("bytes 10..12 belong to no sample"));
        let last = file.len() - 3;
        file[last] ^= 1;
        let damaged = check_tiling(&file, &[(&a, 0, 10), (&b, 10, 20)]);
        assert!(damaged[0].contains("end-of-archive frame"), "{damaged:?}");
    }

    #[test]
    fn order_is_a_seeded_permutation() {
        let config = Config {
            format: "x".into(),
            name: "t".into(),
            plan: Plan::paper(),
            seed: 5,
            codec: Codec::Png,
            quality: 95,
            encoder: shard::jpeg_encoder_name().into(),
            shard_size: 100,
            zstd_level: 3,
            sources: (0..7).map(|k| format!("s{k}")).collect(),
        };
        let o = config.order();
        let mut sorted = o.clone();
        sorted.sort();
        assert_eq!(sorted, (0..7 * 352).collect::<Vec<u32>>());
        assert_eq!(o, config.order());
        assert_ne!(
            o,
            Config {
                seed: 6,
                ..config.clone()
            }
            .order()
        );
        assert_eq!(config.shards(), 25);
        // The first shard mixes sources.
        let first: std::collections::BTreeSet<u32> = o[..100].iter().map(|i| i / 352).collect();
        assert!(first.len() >= 5);
    }
}

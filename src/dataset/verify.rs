//! `verify`: every shard of a folder against its index, down to each sample's image and metadata.

use super::keys::{KEYS_FILE, KeyTable, key_hash};
use super::{Index, Sidecar};
use crate::progress::Progress;
use crate::shard::{self, Container, SampleMeta};
use rayon::prelude::*;
use serde::Serialize;
use std::path::Path;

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

/// Checks every shard against the index: present, size, SHA-256, sample count; its sidecar: its summary
/// is the index's and it lists the samples the dataset puts in the shard, in order; every sample it
/// lists: its frame decompresses, its members are `KEY.<ext>`, `KEY.json` and (where the index has
/// classes) `KEY.cls`, its image decodes, its metadata parses and names its key, its class is its room's;
/// and the key table: its header matches the index, its records are sorted and are exactly the sidecars'
/// (compared by an order-free sum of each record's hash). Streams: a shard and its sidecar at a time per
/// thread, the key table in blocks. Returns every problem found.
pub fn verify(dir: &Path, index: &Index, progress: &dyn Progress) -> Vec<Problem> {
    verify_until(
        dir,
        index,
        progress,
        &std::sync::atomic::AtomicBool::new(false),
    )
    .unwrap_or_default()
}

/// [`verify`], stopping early once `stop` is set (a caller that was interrupted): then None, as the
/// shards left unread were not checked.
pub fn verify_until(
    dir: &Path,
    index: &Index,
    progress: &dyn Progress,
    stop: &std::sync::atomic::AtomicBool,
) -> Option<Vec<Problem>> {
    use sha2::Digest;
    use std::sync::atomic::Ordering;
    progress.start("verify", index.total as u64);
    // Which samples each shard holds (4 bytes a sample): a sidecar must list exactly those.
    let order = index.config.order();
    // Each sample is also looked up in the key table, so a record that does not point at it is named
    // with its key (a lookup costs a few µs; decoding the sample costs far more).
    let table = KeyTable::open(dir).ok();
    let per_shard: Vec<(Vec<Problem>, u64)> = index
        .shards
        .par_iter()
        .enumerate()
        .map(|(s, info)| {
            if stop.load(Ordering::Relaxed) {
                return (Vec::new(), 0);
            }
            let path = dir.join(&info.name);
            let p = |key: Option<&String>, problem: String| Problem {
                shard: info.name.clone(),
                key: key.cloned(),
                problem,
            };
            let mut found = Vec::new();
            let side_path = dir.join(index.config.sidecar_name(s));
            let sidecar: Option<Sidecar> = match crate::files::read_json(&side_path) {
                Ok(sc) => Some(sc),
                Err(e) => {
                    found.push(p(
                        None,
                        format!(
                            "its sidecar, which lists its samples, cannot be read ({e}); `coldforge materialize` with the folder's arguments writes the shard and its sidecar again"
                        ),
                    ));
                    None
                }
            };
            let keys: Vec<(String, u64, u64)> = sidecar
                .as_ref()
                .map(|sc| sc.samples.clone())
                .unwrap_or_default();
            if let Some(sc) = &sidecar
                && sc.shard != *info
            {
                found.push(p(
                    None,
                    "its sidecar's summary (samples, size, SHA-256) differs from index.json's".into(),
                ));
            }
            let fingerprint = keys.iter().fold(0u64, |sum, (key, o, l)| {
                sum.wrapping_add(record_fingerprint(key_hash(key), s as u64, *o, *l))
            });
            let bytes = match std::fs::read(&path) {
                Ok(b) => b,
                Err(e) => {
                    found.push(p(None, format!("missing or unreadable: {e}")));
                    progress.advance(info.samples as u64);
                    return (found, fingerprint);
                }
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
            if sidecar.is_some() && keys.len() != info.samples {
                found.push(p(
                    None,
                    format!(
                        "its sidecar lists {} samples, the index {}",
                        keys.len(),
                        info.samples
                    ),
                ));
            }
            let expected = order.slice(index.config.shard_range(s));
            if let Some((key, want)) = keys
                .iter()
                .zip(expected.iter())
                .map(|((key, ..), &i)| (key, index.config.key_of(i)))
                .find(|(key, want)| *key != want)
            {
                found.push(p(
                    Some(key),
                    format!(
                        "its sidecar lists {key} where the dataset puts {want}: the shard and its sidecar belong to another dataset; remove both and rerun `coldforge materialize`"
                    ),
                ));
            }
            if sidecar.is_some() {
                found.extend(
                    check_tiling(&bytes, &keys, index.config.container)
                        .into_iter()
                        .map(|m| p(None, m)),
                );
            }
            for (key, o, l) in &keys {
                progress.advance(1);
                if let Some(table) = &table
                    && let Some(m) = check_lookup(table, key, s, *o, *l)
                {
                    found.push(p(Some(key), m));
                }
                if let Err(e) = check_sample(index, &bytes, key, *o, *l) {
                    found.push(p(Some(key), e.into()));
                }
            }
            (found, fingerprint)
        })
        .collect();
    progress.finish();
    let mut problems = Vec::new();
    let mut fingerprint = 0u64;
    for (found, f) in per_shard {
        problems.extend(found);
        fingerprint = fingerprint.wrapping_add(f);
    }
    problems.extend(check_key_table(dir, index, fingerprint));
    problems.extend(check_config(dir, index));
    problems.extend(check_strays(dir, index));
    (!stop.load(Ordering::Relaxed)).then_some(problems)
}

/// Shard files in the folder that index.json does not list (of another run, or put there by hand): a
/// reader of the folder never sees them, so they are named rather than passed over.
fn check_strays(dir: &Path, index: &Index) -> Vec<Problem> {
    let listed: std::collections::HashSet<&str> =
        index.shards.iter().map(|s| s.name.as_str()).collect();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut strays: Vec<String> = entries
        .flatten()
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.ends_with(".tar.zst") || n.ends_with(".tar"))
        .filter(|n| !listed.contains(n.as_str()))
        .collect();
    strays.sort();
    strays
        .into_iter()
        .map(|name| Problem {
            shard: name,
            key: None,
            problem: "a shard file index.json does not list (another run's, or put there by hand): no reader of the folder sees it; remove it, or rebuild the index with `coldforge materialize --merge`".into(),
        })
        .collect()
}

/// `materialize.json`, which readers of the folder (its keys, the pair sampler, the trainer) open:
/// present, readable and the dataset index.json describes.
fn check_config(dir: &Path, index: &Index) -> Option<Problem> {
    let problem = match super::read_config(dir) {
        Ok(config) if config == index.config => return None,
        Ok(config) => format!(
            "differs from index.json's dataset in {}",
            index.config.differences(&config).join("; ")
        ),
        Err(e) => format!("{e}"),
    };
    Some(Problem {
        shard: "materialize.json".into(),
        key: None,
        problem: format!(
            "{problem}: readers of the folder (keys, pairs, train) need it; `coldforge materialize` with the folder's arguments writes it again"
        ),
    })
}

/// Whether the key table finds `key` where its sidecar puts it (shard `s`, bytes `offset`+`length`);
/// what is wrong otherwise.
fn check_lookup(table: &KeyTable, key: &str, s: usize, offset: u64, length: u64) -> Option<String> {
    let found = match table.candidates(key) {
        Ok(f) => f,
        Err(e) => return Some(format!("cannot look it up in {KEYS_FILE}: {e}")),
    };
    let here = |r: &super::keys::Record| {
        r.shard as usize == s && r.offset == offset && u64::from(r.length) == length
    };
    if found.iter().any(here) {
        return None;
    }
    let told = match found.first() {
        None => "has no record of it".to_string(),
        Some(r) => format!(
            "points at shard #{} bytes {}+{}",
            r.shard, r.offset, r.length
        ),
    };
    Some(format!(
        "{KEYS_FILE} {told}, but its sidecar puts it at bytes {offset}+{length} here: `get` and the trainer would not find it; rebuild the table with `coldforge materialize --merge`"
    ))
}

/// A record's share of the order-free sum that compares the key table with the sidecars.
fn record_fingerprint(hash: u64, shard: u64, offset: u64, length: u64) -> u64 {
    use sha2::Digest;
    let mut h = sha2::Sha256::new();
    for v in [hash, shard, offset, length] {
        h.update(v.to_le_bytes());
    }
    u64::from_le_bytes(h.finalize()[..8].try_into().expect("8 bytes"))
}

/// Checks the key table against the index (its header) and the sidecars (`fingerprint`, their records'
/// sum), reading it in blocks.
fn check_key_table(dir: &Path, index: &Index, fingerprint: u64) -> Vec<Problem> {
    let p = |problem: String| Problem {
        shard: KEYS_FILE.into(),
        key: None,
        problem,
    };
    let rebuild = format!(
        "rebuild it with `coldforge materialize --merge --out {}`",
        dir.display()
    );
    let table = match KeyTable::open(dir) {
        Ok(t) => t,
        Err(e) => return vec![p(e.to_string())],
    };
    let h = table.header();
    if h.records != index.total as u64
        || h.shards as usize != index.shards.len()
        || h.container != index.config.container
        || h.codec != index.config.codec
        || h.name != index.config.name
    {
        return vec![p(format!(
            "its header ({} samples in {} shards named {}, {} {}) does not match index.json; {rebuild}",
            h.records,
            h.shards,
            h.name,
            h.container.ext(),
            h.codec.ext()
        ))];
    }
    let (mut sum, mut previous, mut sorted) = (0u64, None, true);
    let streamed = table.for_each(|r| {
        sum = sum.wrapping_add(record_fingerprint(
            r.hash,
            u64::from(r.shard),
            r.offset,
            u64::from(r.length),
        ));
        sorted &= previous.is_none_or(|q| q <= r);
        previous = Some(r);
    });
    match streamed {
        Err(e) => vec![p(e.to_string())],
        Ok(()) if !sorted => vec![p(format!(
            "its records are out of order, so lookups miss; {rebuild}"
        ))],
        Ok(()) if sum != fingerprint => vec![p(format!(
            "its records are not the sidecars' (a record differs, is missing or is extra); {rebuild}"
        ))],
        Ok(()) => Vec::new(),
    }
}

/// Checks one sample of a shard held in memory.
fn check_sample(
    index: &Index,
    bytes: &[u8],
    key: &str,
    offset: u64,
    length: u64,
) -> std::result::Result<(), crate::error::Reason> {
    let sample = shard::read_sample_from(
        std::io::Cursor::new(bytes),
        index.config.container,
        offset,
        length,
    )?;
    let want = format!("{key}.{}", index.config.codec.ext());
    if sample.image_name != want {
        return Err(format!(
            "the index points at member {}, not {want}: index and shard do not match",
            sample.image_name
        )
        .into());
    }
    index
        .config
        .codec
        .decode(&sample.image)
        .map_err(|e| format!("image does not decode: {e}"))?;
    let meta: SampleMeta = serde_json::from_slice(&sample.json)
        .map_err(|e| format!("metadata does not match its schema: {e}"))?;
    if meta.key != key {
        return Err(format!("metadata names key {}", meta.key).into());
    }
    let want = index.config.class_of(&meta.room);
    if sample.class != want {
        return Err(format!(
            "its .cls member is {:?}, but room {} is class {want:?} of index.json",
            sample.class, meta.room
        )
        .into());
    }
    Ok(())
}

/// Checks that a shard is its samples' frames back to back from byte 0, then the end-of-archive frame,
/// so that damage outside every sample (between frames, or in the end frame) is found too.
fn check_tiling(bytes: &[u8], keys: &[(String, u64, u64)], container: Container) -> Vec<String> {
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
    let ok = match container {
        Container::TarZst => {
            zstd::decode_all(tail).is_ok_and(|t| t.len() == 1024 && t.iter().all(|&b| b == 0))
        }
        Container::Tar => tail.len() == 1024 && tail.iter().all(|&b| b == 0),
    };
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
    use crate::shard;

    #[test]
    fn tiling_finds_gaps_and_a_damaged_end_frame() {
        for container in [Container::TarZst, Container::Tar] {
            let end = shard::end_frame(container).unwrap();
            let (a, b) = (|| String::from("a"), || String::from("b"));
            let mut file = vec![7u8; 30];
            file.extend(&end);
            let spans = [(a(), 0, 10), (b(), 10, 20)];
            assert!(check_tiling(&file, &spans, container).is_empty());
            let gap = check_tiling(&file, &[(a(), 0, 10), (b(), 12, 18)], container);
            assert_eq!(gap.len(), 1, "{gap:?}");
            assert!(gap[0].starts_with("bytes 10..12 belong to no sample"));
            let last = file.len() - 3;
            file[last] ^= 1;
            let damaged = check_tiling(&file, &spans, container);
            assert!(damaged[0].contains("end-of-archive frame"), "{damaged:?}");
        }
    }
}

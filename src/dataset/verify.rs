//! `verify`: every shard of a folder against its index, down to each sample's image and metadata.

use super::Index;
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

/// Checks every shard against the index: present, size, SHA-256, sample count; every sample's frame
/// decompresses, its members are `KEY.<ext>`, `KEY.json` and (where the index has classes) `KEY.cls`,
/// its image decodes, its metadata parses and names its key, its class is its room's. Returns every
/// problem found.
pub fn verify(dir: &Path, index: &Index, progress: &dyn Progress) -> Vec<Problem> {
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
    progress.start("verify", index.samples.len() as u64);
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
            found.extend(
                check_tiling(&bytes, keys, index.config.container)
                    .into_iter()
                    .map(|m| p(None, m)),
            );
            for &(key, o, l) in keys {
                progress.advance(1);
                let check = || -> std::result::Result<(), String> {
                    let sample = shard::read_sample_from(
                        std::io::Cursor::new(&bytes),
                        index.config.container,
                        o,
                        l,
                    )?;
                    let want = format!("{key}.{}", index.config.codec.ext());
                    if sample.image_name != want {
                        return Err(format!(
                            "the index points at member {}, not {want}: index and shard do not match",
                            sample.image_name
                        ));
                    }
                    index
                        .config
                        .codec
                        .decode(&sample.image)
                        .map_err(|e| format!("image does not decode: {e}"))?;
                    let meta: SampleMeta = serde_json::from_slice(&sample.json)
                        .map_err(|e| format!("metadata does not match its schema: {e}"))?;
                    if &meta.key != key {
                        return Err(format!("metadata names key {}", meta.key));
                    }
                    let want = index.config.class_of(&meta.room);
                    if sample.class != want {
                        return Err(format!(
                            "its .cls member is {:?}, but room {} is class {want:?} of index.json",
                            sample.class, meta.room
                        ));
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
    progress.finish();
    problems.extend(per_shard.into_iter().flatten());
    problems
}

/// Checks that a shard is its samples' frames back to back from byte 0, then the end-of-archive frame,
/// so that damage outside every sample (between frames, or in the end frame) is found too.
fn check_tiling(bytes: &[u8], keys: &[(&String, u64, u64)], container: Container) -> Vec<String> {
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
            let (a, b) = (String::from("a"), String::from("b"));
            let mut file = vec![7u8; 30];
            file.extend(&end);
            let spans = [(&a, 0, 10), (&b, 10, 20)];
            assert!(check_tiling(&file, &spans, container).is_empty());
            let gap = check_tiling(&file, &[(&a, 0, 10), (&b, 12, 18)], container);
            assert_eq!(gap.len(), 1, "{gap:?}");
            assert!(gap[0].starts_with("bytes 10..12 belong to no sample"));
            let last = file.len() - 3;
            file[last] ^= 1;
            let damaged = check_tiling(&file, &spans, container);
            assert!(damaged[0].contains("end-of-archive frame"), "{damaged:?}");
        }
    }
}

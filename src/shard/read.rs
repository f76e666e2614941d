//! Reading one sample of a shard: its span read and bounded, its frame decompressed and split into
//! its members.

use super::*;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// The most a sample frame may decompress to (256 MiB: a 128×512 PNG is well under 1 MiB); a damaged
/// or hostile frame claiming more is refused instead of filling memory.
pub const MAX_SAMPLE_BYTES: u64 = 256 << 20;

pub(super) fn decompress_bounded(
    frame: &[u8],
) -> std::result::Result<Vec<u8>, crate::error::Reason> {
    let failed = |e: std::io::Error| format!("the frame does not decompress: {e}");
    let decoder = zstd::Decoder::new(frame).map_err(failed)?;
    let mut out = Vec::new();
    decoder
        .take(MAX_SAMPLE_BYTES + 1)
        .read_to_end(&mut out)
        .map_err(failed)?;
    if out.len() as u64 > MAX_SAMPLE_BYTES {
        return Err(format!("the frame decompresses to more than {MAX_SAMPLE_BYTES} bytes").into());
    }
    Ok(out)
}

/// A sample read back: its image member's name and bytes, its metadata, and its class number where the
/// shard has a `KEY.cls` member (folders written before it have none).
#[derive(Debug, Clone, PartialEq)]
pub struct SampleBytes {
    /// The image member's name (`KEY.<ext>`).
    pub image_name: String,
    /// The encoded image.
    pub image: Vec<u8>,
    /// `KEY.json`.
    pub json: Vec<u8>,
    /// `KEY.cls`, parsed.
    pub class: Option<u32>,
}

/// Reads the sample stored at `offset..offset+length` of a shard and splits its tar members.
///
/// # Errors
/// A read failure, a frame that does not decompress (a flipped byte fails its checksum), or members that
/// are not `KEY.<ext>`, `KEY.json` (and `KEY.cls`).
pub fn read_sample(
    shard: &Path,
    container: Container,
    offset: u64,
    length: u64,
) -> std::result::Result<SampleBytes, crate::error::Reason> {
    let f = std::fs::File::open(shard).map_err(|e| format!("cannot open: {e}"))?;
    read_sample_from(f, container, offset, length)
}

/// [`read_sample`] over any seekable reader (a file, or bytes in memory).
///
/// # Errors
/// As [`read_sample`]; a span past the end is refused before anything is allocated for it.
pub fn read_sample_from(
    mut input: impl Read + Seek,
    container: Container,
    offset: u64,
    length: u64,
) -> std::result::Result<SampleBytes, crate::error::Reason> {
    let size = input
        .seek(SeekFrom::End(0))
        .map_err(|e| format!("cannot seek: {e}"))?;
    if offset.checked_add(length).is_none_or(|end| end > size) {
        return Err(format!(
            "the index puts the sample at bytes {offset}+{length}, past the end ({size} bytes): the shard is truncated or replaced"
        ).into());
    }
    if length > MAX_SAMPLE_BYTES {
        return Err(format!(
            "the index gives the sample {length} bytes, more than a sample may hold ({MAX_SAMPLE_BYTES})"
        ).into());
    }
    input
        .seek(SeekFrom::Start(offset))
        .map_err(|e| format!("cannot seek: {e}"))?;
    let mut frame = vec![0u8; usize::try_from(length).map_err(|_| "length too large")?];
    input
        .read_exact(&mut frame)
        .map_err(|e| format!("cannot read {length} bytes at {offset}: {e}"))?;
    split_frame(&frame, container)
}

/// The tar members of one stored sample.
///
/// # Errors
/// A frame that does not decompress (a flipped byte fails its checksum), decompresses to more than a
/// sample may hold, or whose members are not `KEY.<ext>` then `KEY.json` (then `KEY.cls`, a number).
pub fn split_frame(
    frame: &[u8],
    container: Container,
) -> std::result::Result<SampleBytes, crate::error::Reason> {
    let tar = container.open(frame)?;
    let mut archive = tar::Archive::new(&tar[..]);
    let mut members = Vec::new();
    for entry in archive.entries().map_err(|e| format!("not a tar: {e}"))? {
        let mut entry = entry.map_err(|e| format!("bad tar member: {e}"))?;
        let name = entry
            .path()
            .map_err(|e| format!("bad member name: {e}"))?
            .to_string_lossy()
            .into_owned();
        let mut data = Vec::new();
        entry
            .read_to_end(&mut data)
            .map_err(|e| format!("cannot read member {name}: {e}"))?;
        members.push((name, data));
    }
    let mut members = members.into_iter();
    let (Some((image_name, image)), Some((json_name, json))) = (members.next(), members.next())
    else {
        return Err("fewer than 2 members: a sample is KEY.<ext> then KEY.json".into());
    };
    let stem = image_name.split_once('.').map_or("", |(k, _)| k);
    if stem.is_empty() || json_name != format!("{stem}.json") {
        return Err(
            format!("members {image_name}, {json_name} are not KEY.<ext> then KEY.json").into(),
        );
    }
    let class = match members.next() {
        None => None,
        Some((name, text)) if name == format!("{stem}.cls") => Some(
            std::str::from_utf8(&text)
                .ok()
                .and_then(|t| t.parse::<u32>().ok())
                .ok_or_else(|| format!("member {name} is not a class number"))?,
        ),
        Some((name, _)) => return Err(format!("unexpected member {name} after {json_name}").into()),
    };
    if let Some((name, _)) = members.next() {
        return Err(format!("unexpected member {name}: a sample has at most 3").into());
    }
    Ok(SampleBytes {
        image_name,
        image,
        json,
        class,
    })
}

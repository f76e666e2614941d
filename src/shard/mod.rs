//! Sharded archives in WebDataset layout (docs/formats.md): each shard one POSIX tar holding, per sample,
//! `KEY.<ext>`, `KEY.json` and `KEY.cls` (the room's class number). In the default container
//! ([`Container::TarZst`]) every sample is its own zstd frame, so a sample can be read by seeking to its
//! frame, and a final frame holds the tar's end-of-archive blocks; in the plain one ([`Container::Tar`])
//! the same members lie uncompressed, one seek per sample too.

use crate::augment::Recipe;
use crate::{Error, Result};
use image::ImageEncoder as _;
use serde::{Deserialize, Serialize};
use sha2::Digest;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

mod frame;

/// How sample images are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Codec {
    /// Baseline JPEG (4:2:0) at the index's quality.
    Jpg,
    /// PNG (fast compression).
    Png,
    /// NumPy `.npy`: raw uint8 H × W × 3 (compressed by the shard's zstd).
    Npy,
}

impl Codec {
    /// The member extension.
    pub fn ext(self) -> &'static str {
        match self {
            Codec::Jpg => "jpg",
            Codec::Png => "png",
            Codec::Npy => "npy",
        }
    }

    /// Encodes an image.
    ///
    /// # Errors
    /// An encoder failure.
    pub fn encode(self, img: &image::RgbImage, quality: u8) -> Result<Vec<u8>> {
        match self {
            Codec::Jpg => crate::image_io::encode_jpeg(img, quality),
            Codec::Png => {
                let mut out = Vec::with_capacity(img.as_raw().len() / 2);
                image::codecs::png::PngEncoder::new_with_quality(
                    &mut out,
                    image::codecs::png::CompressionType::Fast,
                    image::codecs::png::FilterType::Adaptive,
                )
                .write_image(
                    img.as_raw(),
                    img.width(),
                    img.height(),
                    image::ExtendedColorType::Rgb8,
                )
                .map_err(|e| Error::invalid(format!("PNG encoding failed: {e}")))?;
                Ok(out)
            }
            Codec::Npy => Ok(npy(img)),
        }
    }

    /// [`Codec::encode`] of `img` turned by `roll` columns (`numpy.roll(img, roll, axis=1)`, `roll`
    /// below the width): the same bytes, and for JPEG in the default build no turned copy.
    ///
    /// # Errors
    /// As [`Codec::encode`].
    pub fn encode_rolled(self, img: &image::RgbImage, roll: u32, quality: u8) -> Result<Vec<u8>> {
        match self {
            Codec::Jpg => crate::image_io::encode_jpeg_rolled(img, roll, quality),
            _ => self.encode(&crate::augment::geometric::rolled(img, roll), quality),
        }
    }

    /// Decodes an image of this codec.
    ///
    /// # Errors
    /// Bytes that are not a valid image of the codec.
    pub fn decode(self, bytes: &[u8]) -> std::result::Result<image::RgbImage, String> {
        match self {
            Codec::Jpg | Codec::Png => {
                let format = if self == Codec::Jpg {
                    image::ImageFormat::Jpeg
                } else {
                    image::ImageFormat::Png
                };
                image::load_from_memory_with_format(bytes, format)
                    .map(|i| i.to_rgb8())
                    .map_err(|e| e.to_string())
            }
            Codec::Npy => from_npy(bytes),
        }
    }
}

/// A `.npy` (format 1.0) of an RGB image: uint8, shape (H, W, 3), C order.
pub fn npy(img: &image::RgbImage) -> Vec<u8> {
    let mut header = format!(
        "{{'descr': '|u1', 'fortran_order': False, 'shape': ({}, {}, 3), }}",
        img.height(),
        img.width()
    );
    // Pad with spaces so that magic + length + header + newline is a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + img.as_raw().len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(img.as_raw());
    out
}

fn from_npy(bytes: &[u8]) -> std::result::Result<image::RgbImage, String> {
    if bytes.len() < 10 || &bytes[..8] != b"\x93NUMPY\x01\x00" {
        return Err("not a .npy 1.0 file".into());
    }
    let hlen = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
    let header = std::str::from_utf8(bytes.get(10..10 + hlen).ok_or("truncated .npy header")?)
        .map_err(|_| "bad .npy header")?;
    let shape = header
        .split("'shape': (")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .ok_or("no shape in the .npy header")?;
    let dims: Vec<u32> = shape
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().parse().map_err(|_| "bad shape"))
        .collect::<std::result::Result<_, _>>()?;
    let [h, w, 3] = dims[..] else {
        return Err(format!("shape ({shape}) is not (H, W, 3)"));
    };
    if !header.contains("'|u1'") {
        return Err("dtype is not uint8".into());
    }
    let data = &bytes[10 + hlen..];
    image::RgbImage::from_raw(w, h, data.to_vec())
        .ok_or_else(|| format!("{} data bytes for shape ({h}, {w}, 3)", data.len()))
}

/// How a shard file holds its samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Container {
    /// `NAME-XXXXXX.tar.zst`: every sample its own zstd frame (with its checksum); the tar's end blocks
    /// a last frame. `zstd -dc` gives one plain tar.
    #[default]
    #[serde(rename = "tar.zst")]
    TarZst,
    /// `NAME-XXXXXX.tar`: a plain POSIX tar, for readers that take no compression (wids, DALI, `tar`).
    /// JPEG and PNG payloads hardly compress, so it costs little room (docs/shards.md).
    #[serde(rename = "tar")]
    Tar,
}

impl Container {
    /// The shard file's extension.
    pub fn ext(self) -> &'static str {
        match self {
            Container::TarZst => "tar.zst",
            Container::Tar => "tar",
        }
    }

    /// Whether this is the default container (which `materialize.json` leaves unwritten, as older
    /// folders have it).
    pub fn is_default(&self) -> bool {
        *self == Container::default()
    }

    /// One sample's tar bytes as the container stores them.
    fn seal(self, tar: Vec<u8>, zstd: Zstd) -> Result<Vec<u8>> {
        match self {
            Container::TarZst => compress(&tar, zstd),
            Container::Tar => Ok(tar),
        }
    }

    /// The tar bytes of one stored sample (bounded: a frame may not claim more than a sample holds).
    fn open(self, frame: &[u8]) -> std::result::Result<std::borrow::Cow<'_, [u8]>, String> {
        match self {
            Container::TarZst => decompress_bounded(frame).map(std::borrow::Cow::Owned),
            Container::Tar => Ok(std::borrow::Cow::Borrowed(frame)),
        }
    }
}

/// How zstd treats the literals of a sample frame (the bytes it finds no match for: nearly all of an
/// image payload). A setting of the dataset, recorded in `materialize.json`, since it can change bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Literals {
    /// zstd tries Huffman coding on each block's literals and keeps it where it saves room (raw
    /// pixels: `npy`). What an absent field means: folders written before the setting existed.
    #[default]
    #[serde(rename = "auto")]
    Auto,
    /// Stored as they are: JPEG and PNG payloads are entropy-coded already, so the Huffman attempt
    /// costs time (about a tenth of a sample's work) and, on the paper plan's images, never pays.
    /// `png` datasets, and `jpg` ones begun before [`Literals::Stored`].
    #[serde(rename = "raw")]
    Raw,
    /// The image payload not searched for matches either: stored in raw blocks of the frame, the zero
    /// runs of its tar header in RLE blocks, and only the members after it compressed by zstd (the
    /// frame is still one standard zstd frame). The match search over a JPEG payload found almost
    /// nothing and cost about a tenth of a sample's work (docs/shards.md); `jpg` datasets.
    #[serde(rename = "stored")]
    Stored,
}

impl Literals {
    /// The setting for payloads of `codec`: stored for JPEG (zstd's match search over it found almost
    /// nothing), raw for PNG (where it still found about 2 %: docs/shards.md), zstd's choice for raw
    /// pixels.
    pub fn for_codec(codec: Codec) -> Literals {
        match codec {
            Codec::Jpg => Literals::Stored,
            Codec::Png => Literals::Raw,
            Codec::Npy => Literals::Auto,
        }
    }

    /// Whether this is the default (which `materialize.json` leaves unwritten, as older folders have it).
    pub fn is_default(&self) -> bool {
        *self == Literals::default()
    }

    /// Whether a folder begun with `self` may be finished by a build whose setting for the same codec
    /// is `now`, with `self` kept: the same, or what an older build wrote in its place (`auto` before
    /// the setting existed, `raw` before `stored`).
    pub fn finishes_as_begun(self, now: Literals) -> bool {
        self == now || self.is_default() || (self == Literals::Raw && now == Literals::Stored)
    }
}

/// The zstd settings of sample frames: level and literal handling.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Zstd {
    /// The compression level.
    pub level: i32,
    /// How literals are stored.
    pub literals: Literals,
}

/// A sample's metadata, `KEY.json` (`schemas/sample.schema.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleMeta {
    /// The sample's key.
    pub key: String,
    /// The source image's key.
    pub source: String,
    /// Room label.
    pub room: String,
    /// Pose x (m).
    pub x: f64,
    /// Pose y (m).
    pub y: f64,
    /// Heading (rad).
    pub yaw: f64,
    /// The set the source came from.
    pub set: String,
    /// The drawn recipe.
    pub recipe: Recipe,
    /// The same recipe as text.
    pub recipe_text: String,
    /// Plan name.
    pub plan: String,
    /// Plan seed.
    pub seed: u64,
    /// Variant index within the plan.
    pub variant: usize,
}

/// Where a sample lies: shard index, byte offset and length of its zstd frame.
pub type Location = (usize, u64, u64);

/// A shard's summary in the index.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardInfo {
    /// File name (`NAME-000000.tar.zst`).
    pub name: String,
    /// Samples in it.
    pub samples: usize,
    /// File size.
    pub bytes: u64,
    /// SHA-256 of the file, hex.
    pub sha256: String,
}

/// Appends a tar member to `out`: its ustar header, its data, zeros to the next multiple of 512 bytes
/// of the data (so members written one after another each start 512-byte aligned).
fn tar_member(out: &mut Vec<u8>, name: &str, data: &[u8]) -> Result<()> {
    tar_header(out, name, data.len())?;
    out.extend_from_slice(data);
    out.resize(out.len() + data.len().next_multiple_of(512) - data.len(), 0);
    Ok(())
}

/// The 512-byte ustar header of a regular file `name` of `size` bytes (mode 0644, owner 0, time 0).
///
/// # Errors
/// A name the ustar header cannot hold (over 100 bytes; keys are bounded by
/// [`crate::manifest::MAX_KEY_BYTES`], so only a caller that skipped that check meets it).
fn tar_header(out: &mut Vec<u8>, name: &str, size: usize) -> Result<()> {
    let mut header = tar::Header::new_ustar();
    header.set_path(name).map_err(|e| {
        Error::invalid(format!(
            "tar member `{name}` ({} bytes): {e}; sample keys must be at most {} bytes",
            name.len(),
            crate::manifest::MAX_KEY_BYTES
        ))
    })?;
    header.set_size(size as u64);
    header.set_mode(0o644);
    header.set_mtime(0);
    header.set_uid(0);
    header.set_gid(0);
    header.set_entry_type(tar::EntryType::Regular);
    header.set_cksum();
    out.extend_from_slice(header.as_bytes());
    Ok(())
}

/// One sample as `container` stores it: its tar members `KEY.<ext>`, `KEY.json` and, when a class is
/// given, `KEY.cls` (the class number as decimal text, as WebDataset readers expect it); in the zstd
/// container one frame with its content size and checksum.
///
/// # Errors
/// A compressor failure.
pub fn sample_frame(
    container: Container,
    key: &str,
    ext: &str,
    image: &[u8],
    meta_json: &[u8],
    class: Option<u32>,
    zstd: Zstd,
) -> Result<Vec<u8>> {
    let image_name = format!("{key}.{ext}");
    // The members after the image (each header, data, padding to 512 bytes).
    let rest = |tar: &mut Vec<u8>| -> Result<()> {
        tar_member(tar, &format!("{key}.json"), meta_json)?;
        if let Some(c) = class {
            tar_member(tar, &format!("{key}.cls"), c.to_string().as_bytes())?;
        }
        Ok(())
    };
    if container == Container::TarZst && zstd.literals == Literals::Stored {
        // The image's bytes go into the frame as they are, never copied into a tar buffer.
        let mut head = Vec::with_capacity(512);
        tar_header(&mut head, &image_name, image.len())?;
        let mut tail = Vec::with_capacity(3 * 512 + meta_json.len());
        tail.resize(image.len().next_multiple_of(512) - image.len(), 0);
        rest(&mut tail)?;
        return frame::payload_stored(&head, image, &tail, zstd.level);
    }
    let mut tar = Vec::with_capacity(3 * 1024 + image.len() + meta_json.len());
    tar_member(&mut tar, &image_name, image)?;
    rest(&mut tar)?;
    container.seal(tar, zstd)
}

/// The zstd library that compresses the sample frames, with its version (its output at a level
/// depends on the version, not on the CPU); recorded in every dataset's config.
pub fn zstd_library() -> String {
    format!("libzstd {}", zstd::zstd_safe::version_string())
}

/// One zstd frame of `data` with `zstd`'s settings, its content size and checksum.
fn compress(data: &[u8], zstd: Zstd) -> Result<Vec<u8>> {
    use zstd::zstd_safe::{CCtx, CParameter, ParamSwitch, ResetDirective};
    thread_local! {
        // One context per thread: making one per sample (and clearing its tables) cost more than
        // compressing some samples.
        static CONTEXT: std::cell::RefCell<Option<CCtx<'static>>> = const { std::cell::RefCell::new(None) };
    }
    let err =
        |code: usize| Error::invalid(format!("zstd: {}", zstd::zstd_safe::get_error_name(code)));
    CONTEXT.with_borrow_mut(|slot| {
        let cctx = slot.get_or_insert_with(CCtx::create);
        cctx.reset(ResetDirective::SessionAndParameters)
            .map_err(err)?;
        cctx.set_parameter(CParameter::CompressionLevel(zstd.level))
            .map_err(err)?;
        if zstd.literals == Literals::Raw {
            cctx.set_parameter(CParameter::LiteralCompressionMode(ParamSwitch::Disable))
                .map_err(err)?;
        }
        cctx.set_parameter(CParameter::ChecksumFlag(true))
            .map_err(err)?;
        cctx.set_parameter(CParameter::ContentSizeFlag(true))
            .map_err(err)?;
        cctx.set_pledged_src_size(Some(data.len() as u64))
            .map_err(err)?;
        // Streamed, as shards were always written: a one-shot compression of an input over one
        // block (128 KiB) matches differently, so it would write other bytes.
        let mut out = Vec::with_capacity(zstd::zstd_safe::compress_bound(data.len()) + 64);
        let mut input = zstd::zstd_safe::InBuffer::around(data);
        let mut output = zstd::zstd_safe::OutBuffer::around(&mut out);
        while input.pos < data.len() {
            cctx.compress_stream(&mut output, &mut input).map_err(err)?;
        }
        while cctx.end_stream(&mut output).map_err(err)? != 0 {}
        Ok(out)
    })
}

/// The last frame of every shard: the tar's two zero blocks, as `container` stores them.
///
/// # Errors
/// A compressor failure.
pub fn end_frame(container: Container) -> Result<Vec<u8>> {
    container.seal(
        vec![0u8; 1024],
        Zstd {
            level: 3,
            literals: Literals::Auto,
        },
    )
}

/// A written shard: its size, its SHA-256 (hex) and each sample frame's (offset, length).
pub type Written = (u64, String, Vec<(u64, u64)>);

/// Writes `frames` (in order) and `container`'s end frame to `path` atomically
/// ([`crate::files::AtomicFile`]). Returns the shard's size, SHA-256 and each frame's (offset, length).
///
/// # Errors
/// Any write failure, naming the file (a full disk included); the temporary file is removed.
pub fn write_shard<'a>(
    path: &Path,
    container: Container,
    frames: impl IntoIterator<Item = &'a [u8]>,
) -> Result<Written> {
    let mut w = ShardWriter::create(path, container)?;
    for f in frames {
        w.push(f)?;
    }
    w.finish()
}

/// A shard written frame by frame as its samples are made, so that its hashing and writing overlap
/// their making and little is left to do once the last one is in. Put in place by
/// [`ShardWriter::finish`]; dropped unfinished, it leaves nothing behind.
pub struct ShardWriter {
    out: crate::files::AtomicFile,
    container: Container,
    /// Frames not yet written to the file: gathered up to [`Self::BUFFER`] bytes, a larger frame
    /// written as it is.
    buffer: Vec<u8>,
    hasher: sha2::Sha256,
    /// Bytes pushed.
    offset: u64,
    spans: Vec<(u64, u64)>,
}

impl ShardWriter {
    /// Bytes gathered before a write to the file.
    const BUFFER: usize = 1 << 20;

    /// Starts the shard at `path` (under a temporary name until [`Self::finish`]).
    ///
    /// # Errors
    /// The folder cannot be written (naming it).
    pub fn create(path: &Path, container: Container) -> Result<ShardWriter> {
        Ok(ShardWriter {
            out: crate::files::AtomicFile::create(path)?,
            container,
            buffer: Vec::with_capacity(Self::BUFFER),
            hasher: sha2::Sha256::new(),
            offset: 0,
            spans: Vec::new(),
        })
    }

    /// Appends a sample's frame.
    ///
    /// # Errors
    /// A write failure, naming the temporary file.
    pub fn push(&mut self, frame: &[u8]) -> Result<()> {
        self.put(frame)?;
        self.spans
            .push((self.offset - frame.len() as u64, frame.len() as u64));
        Ok(())
    }

    fn put(&mut self, bytes: &[u8]) -> Result<()> {
        self.hasher.update(bytes);
        self.offset += bytes.len() as u64;
        if self.buffer.len() + bytes.len() > Self::BUFFER {
            self.write_buffer()?;
        }
        if bytes.len() >= Self::BUFFER {
            // A frame as large as the buffer (raw pixels of a large image) is written as it is,
            // not copied.
            self.write(bytes)
        } else {
            self.buffer.extend_from_slice(bytes);
            Ok(())
        }
    }

    fn write_buffer(&mut self) -> Result<()> {
        self.write(&self.buffer)?;
        self.buffer.clear();
        Ok(())
    }

    fn write(&self, bytes: &[u8]) -> Result<()> {
        let mut file = self.out.file();
        file.write_all(bytes)
            .map_err(|e| Error::io(self.out.temp_path(), e))
    }

    /// Appends the container's end frame, syncs the shard and puts it in place. Returns its size,
    /// SHA-256 and each sample frame's (offset, length).
    ///
    /// # Errors
    /// A write or sync failure, naming the file; the temporary is removed.
    pub fn finish(mut self) -> Result<Written> {
        self.put(&end_frame(self.container)?)?;
        self.write_buffer()?;
        let (out, hasher, spans) = (self.out, self.hasher, self.spans);
        out.commit()?;
        Ok((self.offset, format!("{:x}", hasher.finalize()), spans))
    }
}

/// The most a sample frame may decompress to (256 MiB: a 128×512 PNG is well under 1 MiB); a damaged
/// or hostile frame claiming more is refused instead of filling memory.
pub const MAX_SAMPLE_BYTES: u64 = 256 << 20;

fn decompress_bounded(frame: &[u8]) -> std::result::Result<Vec<u8>, String> {
    let failed = |e: std::io::Error| format!("the frame does not decompress: {e}");
    let decoder = zstd::Decoder::new(frame).map_err(failed)?;
    let mut out = Vec::new();
    decoder
        .take(MAX_SAMPLE_BYTES + 1)
        .read_to_end(&mut out)
        .map_err(failed)?;
    if out.len() as u64 > MAX_SAMPLE_BYTES {
        return Err(format!(
            "the frame decompresses to more than {MAX_SAMPLE_BYTES} bytes"
        ));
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
) -> std::result::Result<SampleBytes, String> {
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
) -> std::result::Result<SampleBytes, String> {
    let size = input
        .seek(SeekFrom::End(0))
        .map_err(|e| format!("cannot seek: {e}"))?;
    if offset.checked_add(length).is_none_or(|end| end > size) {
        return Err(format!(
            "the index puts the sample at bytes {offset}+{length}, past the end ({size} bytes): the shard is truncated or replaced"
        ));
    }
    if length > MAX_SAMPLE_BYTES {
        return Err(format!(
            "the index gives the sample {length} bytes, more than a sample may hold ({MAX_SAMPLE_BYTES})"
        ));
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
pub fn split_frame(frame: &[u8], container: Container) -> std::result::Result<SampleBytes, String> {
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
        return Err(format!(
            "members {image_name}, {json_name} are not KEY.<ext> then KEY.json"
        ));
    }
    let class = match members.next() {
        None => None,
        Some((name, text)) if name == format!("{stem}.cls") => Some(
            std::str::from_utf8(&text)
                .ok()
                .and_then(|t| t.parse::<u32>().ok())
                .ok_or_else(|| format!("member {name} is not a class number"))?,
        ),
        Some((name, _)) => return Err(format!("unexpected member {name} after {json_name}")),
    };
    if let Some((name, _)) = members.next() {
        return Err(format!("unexpected member {name}: a sample has at most 3"));
    }
    Ok(SampleBytes {
        image_name,
        image,
        json,
        class,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Frames small and larger than the writer's buffer, in any mix, lie one after another with the
    /// end frame last, at the offsets returned, under the SHA-256 returned.
    #[test]
    fn the_recorded_zstd_is_the_locked_one() {
        let zstd = zstd_library();
        let sys = crate::image_io::locked_version("zstd-sys");
        // zstd-sys's version carries the libzstd it bundles: 2.0.x+zstd.1.5.y.
        assert!(
            sys.ends_with(&format!("+zstd.{}", &zstd["libzstd ".len()..])),
            "{zstd} {sys}"
        );
    }

    #[test]
    fn the_shard_writer_lays_out_frames_of_every_size_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s-000000.tar");
        let big = ShardWriter::BUFFER;
        let frames: Vec<Vec<u8>> = [10, 2 * big + 1, 5, big - 3, big, 7, 0]
            .iter()
            .enumerate()
            .map(|(k, &n)| (0..n).map(|i| (i * 31 + k * 7) as u8).collect())
            .collect();
        let (bytes, sha256, spans) =
            write_shard(&path, Container::Tar, frames.iter().map(Vec::as_slice)).unwrap();
        let written = std::fs::read(&path).unwrap();
        let mut want: Vec<u8> = frames.concat();
        want.extend(end_frame(Container::Tar).unwrap());
        assert!(written == want);
        assert_eq!(bytes, want.len() as u64);
        assert_eq!(sha256, format!("{:x}", sha2::Sha256::digest(&want)));
        let mut at = 0;
        for (f, &(o, l)) in frames.iter().zip(&spans) {
            assert_eq!((o, l), (at, f.len() as u64));
            at += l;
        }
        assert_eq!(spans.len(), frames.len());
    }

    #[test]
    fn a_reused_context_writes_the_frames_a_new_stream_wrote() {
        // The frames shards were written with before the context was kept per thread: a stream
        // with the size pledged, its checksum and content size.
        fn streamed(data: &[u8], level: i32) -> Vec<u8> {
            let mut enc = zstd::Encoder::new(Vec::new(), level).unwrap();
            enc.include_checksum(true).unwrap();
            enc.include_contentsize(true).unwrap();
            enc.set_pledged_src_size(Some(data.len() as u64)).unwrap();
            enc.write_all(data).unwrap();
            enc.finish().unwrap()
        }
        let mut state = 7u64;
        for (i, len) in [0usize, 1, 600, 22_000, 140_000, 300_000]
            .into_iter()
            .enumerate()
        {
            // Half compressible text, half noise, like a tar of a JPEG and its JSON.
            let data: Vec<u8> = (0..len)
                .map(|j| {
                    state = state
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    if j % 1024 < 512 {
                        b"key-0001.json {\"room\": 3}"[j % 25]
                    } else {
                        (state >> 56) as u8
                    }
                })
                .collect();
            for level in [1, 3, 9, 19] {
                let auto = Zstd {
                    level,
                    literals: Literals::Auto,
                };
                assert_eq!(
                    compress(&data, auto).unwrap(),
                    streamed(&data, level),
                    "case {i}, level {level}"
                );
            }
        }
    }

    #[test]
    fn jpg_encodes_close_to_the_image_and_deterministically() {
        let img = image::RgbImage::from_fn(128, 32, |x, y| {
            image::Rgb([(x * 2) as u8, (y * 8) as u8, 128])
        });
        let a = Codec::Jpg.encode(&img, 95).unwrap();
        assert_eq!(a, Codec::Jpg.encode(&img, 95).unwrap());
        let back = Codec::Jpg.decode(&a).unwrap();
        let err: f64 = back
            .as_raw()
            .iter()
            .zip(img.as_raw())
            .map(|(&p, &q)| (f64::from(p) - f64::from(q)).abs())
            .sum::<f64>()
            / img.as_raw().len() as f64;
        // q95 with 4:2:0 chroma on a colour ramp: a few grey levels at most.
        assert!(
            err < 4.0,
            "{} mean error {err}",
            crate::image_io::jpeg_encoder_name()
        );
    }

    #[test]
    fn a_turned_encode_is_the_encode_of_the_turned_image_for_every_codec() {
        let img = image::RgbImage::from_fn(37, 10, |x, y| {
            image::Rgb([(x * 7) as u8, (y * 23) as u8, (x * y) as u8])
        });
        for codec in [Codec::Jpg, Codec::Png, Codec::Npy] {
            for roll in [0, 1, 18, 36] {
                let turned = crate::augment::geometric::roll(&img, roll);
                assert_eq!(
                    codec.encode_rolled(&img, roll, 95).unwrap(),
                    codec.encode(&turned, 95).unwrap(),
                    "{codec:?} turned {roll}"
                );
            }
        }
    }

    #[test]
    fn npy_round_trips_and_has_an_aligned_header() {
        let img = image::RgbImage::from_fn(5, 3, |x, y| image::Rgb([x as u8, y as u8, 7]));
        let bytes = npy(&img);
        let hlen = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
        assert_eq!((10 + hlen) % 64, 0);
        assert_eq!(from_npy(&bytes).unwrap(), img);
        assert!(from_npy(b"junk").is_err());
    }

    /// The literals-block types (0 raw, 1 RLE, 2 Huffman, 3 Huffman with the previous table) of each
    /// compressed block of one zstd frame, read from the format's headers (RFC 8878, 3.1.1).
    fn literal_block_types(frame: &[u8]) -> Vec<u8> {
        assert_eq!(frame[..4], [0x28, 0xB5, 0x2F, 0xFD], "zstd magic");
        let fhd = frame[4];
        let single_segment = fhd & 0x20 != 0;
        let fcs = match fhd >> 6 {
            0 => usize::from(single_segment),
            1 => 2,
            2 => 4,
            _ => 8,
        };
        let dict = [0, 1, 2, 4][usize::from(fhd & 3)];
        let mut at = 5 + usize::from(!single_segment) + dict + fcs;
        let mut types = Vec::new();
        loop {
            let h = u32::from(frame[at])
                | u32::from(frame[at + 1]) << 8
                | u32::from(frame[at + 2]) << 16;
            let (last, kind, size) = (h & 1 == 1, (h >> 1) & 3, (h >> 3) as usize);
            at += 3;
            match kind {
                2 => {
                    types.push(frame[at] & 3);
                    at += size;
                }
                1 => at += 1,
                _ => at += size,
            }
            if last {
                return types;
            }
        }
    }

    #[test]
    fn raw_literals_store_what_huffman_coding_would_have_compressed() {
        // Text literals Huffman-code well: auto codes them, raw leaves them; both decode to the data.
        let mut state = 11u64;
        let data: Vec<u8> = (0..40_000)
            .map(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                b"abcdefgh"[(state >> 61) as usize]
            })
            .collect();
        let frame = |literals| compress(&data, Zstd { level: 3, literals }).unwrap();
        let (auto, raw) = (frame(Literals::Auto), frame(Literals::Raw));
        for f in [&auto, &raw] {
            assert_eq!(zstd::decode_all(&f[..]).unwrap(), data);
        }
        assert!(
            literal_block_types(&auto).iter().any(|&t| t >= 2),
            "{:?}",
            literal_block_types(&auto)
        );
        let raw_types = literal_block_types(&raw);
        assert!(
            !raw_types.is_empty() && raw_types.iter().all(|&t| t <= 1),
            "{raw_types:?}"
        );
        assert!(raw.len() > auto.len());
        assert_eq!(Literals::for_codec(Codec::Jpg), Literals::Stored);
        assert_eq!(Literals::for_codec(Codec::Png), Literals::Raw);
        assert_eq!(Literals::for_codec(Codec::Npy), Literals::Auto);
    }

    #[test]
    fn a_shard_reads_back_by_offset_and_as_one_tar_in_either_container() {
        for (container, literals) in [
            (Container::TarZst, Literals::Raw),
            (Container::TarZst, Literals::Stored),
            (Container::Tar, Literals::Stored),
        ] {
            let d = tempfile::tempdir().unwrap();
            let path = d.path().join(format!("t-000000.{}", container.ext()));
            let frames: Vec<Vec<u8>> = (0..3)
                .map(|k| {
                    let class = (k != 0).then_some(k as u32 + 40);
                    sample_frame(
                        container,
                        &format!("k{k}"),
                        "jpg",
                        &[k as u8; 700],
                        b"{}",
                        class,
                        Zstd { level: 3, literals },
                    )
                    .unwrap()
                })
                .collect();
            let (bytes, sha, spans) =
                write_shard(&path, container, frames.iter().map(Vec::as_slice)).unwrap();
            assert_eq!(std::fs::metadata(&path).unwrap().len(), bytes);
            assert_eq!(sha.len(), 64);
            let s = read_sample(&path, container, spans[1].0, spans[1].1).unwrap();
            assert_eq!(
                (s.image_name.as_str(), s.image, s.json, s.class),
                ("k1.jpg", vec![1u8; 700], b"{}".to_vec(), Some(41))
            );
            assert_eq!(
                read_sample(&path, container, spans[0].0, spans[0].1)
                    .unwrap()
                    .class,
                None
            );
            // The whole file is one tar (through one zstd stream in the zstd container), ending in
            // exactly the two zero blocks.
            let raw = std::fs::read(&path).unwrap();
            let all = match container {
                Container::TarZst => zstd::decode_all(&raw[..]).unwrap(),
                Container::Tar => raw.clone(),
            };
            assert!(all.ends_with(&[0u8; 1024]));
            let names: Vec<String> = tar::Archive::new(&all[..])
                .entries()
                .unwrap()
                .map(|e| e.unwrap().path().unwrap().to_string_lossy().into_owned())
                .collect();
            assert_eq!(
                names,
                [
                    "k0.jpg", "k0.json", "k1.jpg", "k1.json", "k1.cls", "k2.jpg", "k2.json",
                    "k2.cls"
                ]
            );
            // A sample read as the other container fails instead of giving wrong bytes.
            let other = match container {
                Container::TarZst => Container::Tar,
                Container::Tar => Container::TarZst,
            };
            assert!(read_sample(&path, other, spans[1].0, spans[1].1).is_err());
            if container == Container::TarZst {
                // A flipped byte inside a frame is caught by its checksum.
                let mut raw = raw;
                raw[(spans[2].0 + spans[2].1 / 2) as usize] ^= 0x40;
                std::fs::write(&path, raw).unwrap();
                assert!(read_sample(&path, container, spans[2].0, spans[2].1).is_err());
            }
        }
    }

    #[test]
    fn members_must_be_image_json_then_an_optional_class_number() {
        let frame = |parts: &[(&str, &[u8])]| -> Vec<u8> {
            let mut out = Vec::new();
            parts
                .iter()
                .for_each(|(n, d)| tar_member(&mut out, n, d).unwrap());
            out
        };
        let ok = frame(&[("a.png", b"x"), ("a.json", b"{}"), ("a.cls", b"7")]);
        assert_eq!(split_frame(&ok, Container::Tar).unwrap().class, Some(7));
        for (bad, why) in [
            (frame(&[("a.png", b"x")]), "fewer than 2"),
            (
                frame(&[("a.png", b"x"), ("b.json", b"{}")]),
                "not KEY.<ext> then KEY.json",
            ),
            (
                frame(&[("a.png", b"x"), ("a.json", b"{}"), ("a.cls", b"seven")]),
                "not a class number",
            ),
            (
                frame(&[("a.png", b"x"), ("a.json", b"{}"), ("a.txt", b"7")]),
                "unexpected member a.txt",
            ),
            (
                frame(&[
                    ("a.png", b"x"),
                    ("a.json", b"{}"),
                    ("a.cls", b"7"),
                    ("a.txt", b""),
                ]),
                "at most 3",
            ),
        ] {
            let e = split_frame(&bad, Container::Tar).unwrap_err();
            assert!(e.contains(why), "{e}");
        }
    }
}

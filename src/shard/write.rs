//! Writing shards: ustar members, a sample's frame (zstd or plain), the end frame, and `ShardWriter`,
//! which writes a shard frame by frame through `files::AtomicFile` with its SHA-256 and offsets.

use super::*;
use crate::{Error, Result};
use sha2::Digest;
use std::io::Write;
use std::path::Path;

/// Appends a tar member to `out`: its ustar header, its data, zeros to the next multiple of 512 bytes
/// of the data (so members written one after another each start 512-byte aligned).
pub(super) fn tar_member(out: &mut Vec<u8>, name: &str, data: &[u8]) -> Result<()> {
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
pub(super) fn tar_header(out: &mut Vec<u8>, name: &str, size: usize) -> Result<()> {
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
pub(super) fn compress(data: &[u8], zstd: Zstd) -> Result<Vec<u8>> {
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
    pub(super) const BUFFER: usize = 1 << 20;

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

//! A sample's zstd frame with its image payload stored as it is: the frame format (RFC 8878) lets a
//! frame mix block kinds, so the payload goes in raw blocks, the zero runs of the tar header before
//! it in RLE blocks, and only the members after it (padding, `KEY.json`, `KEY.cls`) are compressed by
//! libzstd. A JPEG payload is entropy-coded already: libzstd's match search over it found almost
//! nothing yet cost about a tenth of a sample's work. Any zstd decoder reads these frames.
//!
//! The blocks libzstd writes for the members after the payload are copied from a frame of their own.
//! That is exact: a frame's compression state (repeat offsets, entropy tables) changes only in
//! compressed blocks, and the copied blocks are the frame's only compressed ones, so they are decoded
//! from the same state they were written from; their matches reach back only into their own bytes.

use crate::{Error, Result};

/// The zstd frame magic number.
const MAGIC: u32 = 0xFD2F_B528;

/// The largest block content the format allows.
const MAX_BLOCK: usize = 128 * 1024;

/// Zero runs at least this long become RLE blocks: a run costs 4 bytes that way (and 3 more for the
/// raw block after it), against its own length stored raw.
const MIN_ZERO_RUN: usize = 8;

/// Block kinds (the two bits after a block header's last-block bit).
const RAW: u32 = 0;
const RLE: u32 = 1;
const COMPRESSED: u32 = 2;

/// One zstd frame of `head ++ payload ++ tail` with its content size and checksum: `head` as raw and
/// RLE blocks (its zero runs), `payload` as raw blocks, `tail` compressed by libzstd at `level`.
///
/// # Errors
/// A compressor failure, or a frame from libzstd this code does not know how to read (naming what).
pub(super) fn payload_stored(
    head: &[u8],
    payload: &[u8],
    tail: &[u8],
    level: i32,
) -> Result<Vec<u8>> {
    // Literals left to zstd: these are text and tar headers.
    let tail_frame = if tail.is_empty() {
        Vec::new()
    } else {
        super::compress(
            tail,
            super::Zstd {
                level,
                literals: super::Literals::Auto,
            },
        )?
    };
    let size = head.len() + payload.len() + tail.len();
    let mut out = Vec::with_capacity(size - tail.len() + tail_frame.len() + 64);
    frame_header(&mut out, size as u64);
    let mut blocks = Blocks { out, last: None };
    blocks.sparse(head);
    blocks.raw(payload);
    if !tail.is_empty() {
        blocks.copy_from(&tail_frame)?;
    }
    let mut out = blocks.finish();
    let mut hash = xxhash_rust::xxh64::Xxh64::new(0);
    hash.update(head);
    hash.update(payload);
    hash.update(tail);
    // The format keeps the low 32 bits of the content's XXH64.
    out.extend_from_slice(&(hash.digest() as u32).to_le_bytes());
    Ok(out)
}

/// The frame header: single segment (the window is the whole content, so no window descriptor), the
/// content size in the smallest field that holds it, a content checksum, no dictionary.
fn frame_header(out: &mut Vec<u8>, size: u64) {
    out.extend_from_slice(&MAGIC.to_le_bytes());
    const SINGLE_SEGMENT: u8 = 1 << 5;
    const CHECKSUM: u8 = 1 << 2;
    let flags = SINGLE_SEGMENT | CHECKSUM;
    if size < 256 {
        out.extend_from_slice(&[flags, size as u8]);
    } else if size < 65_536 + 256 {
        // The two-byte field holds the size less 256.
        out.push(flags | 1 << 6);
        out.extend_from_slice(&((size - 256) as u16).to_le_bytes());
    } else if let Ok(size) = u32::try_from(size) {
        out.push(flags | 2 << 6);
        out.extend_from_slice(&size.to_le_bytes());
    } else {
        out.push(flags | 3 << 6);
        out.extend_from_slice(&size.to_le_bytes());
    }
}

/// Blocks being appended to a frame; the last one written gets the last-block flag at the end.
struct Blocks {
    out: Vec<u8>,
    /// Where the newest block header starts.
    last: Option<usize>,
}

impl Blocks {
    /// A block of `kind` whose header says `size` (an RLE block's size is its run; its body one byte).
    fn push(&mut self, kind: u32, size: usize, body: &[u8]) {
        debug_assert!(size <= MAX_BLOCK);
        self.last = Some(self.out.len());
        let header = (size as u32) << 3 | kind << 1;
        self.out.extend_from_slice(&header.to_le_bytes()[..3]);
        self.out.extend_from_slice(body);
    }

    /// `bytes` as raw blocks with its zero runs of [`MIN_ZERO_RUN`] or more as RLE blocks.
    fn sparse(&mut self, bytes: &[u8]) {
        let mut raw_from = 0;
        let mut at = 0;
        while at < bytes.len() {
            if bytes[at] != 0 {
                at += 1;
                continue;
            }
            let run = bytes[at..].iter().take_while(|&&b| b == 0).count();
            if run >= MIN_ZERO_RUN {
                self.raw(&bytes[raw_from..at]);
                let mut left = run;
                while left > 0 {
                    let n = left.min(MAX_BLOCK);
                    self.push(RLE, n, &[0]);
                    left -= n;
                }
                raw_from = at + run;
            }
            at += run;
        }
        self.raw(&bytes[raw_from..]);
    }

    /// `bytes` as raw blocks (none when empty).
    fn raw(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(MAX_BLOCK) {
            self.push(RAW, chunk.len(), chunk);
        }
    }

    /// The blocks of a frame of libzstd's (no dictionary; its checksum, of those bytes alone, left
    /// out), copied as they are but for the last-block flag.
    fn copy_from(&mut self, frame: &[u8]) -> Result<()> {
        let unexpected = |what: &str| {
            Error::invalid(format!(
                "zstd: libzstd wrote a frame this build does not read ({what}); report it with `coldforge --version` and the zstd library's version"
            ))
        };
        if frame.get(..4) != Some(&MAGIC.to_le_bytes()[..]) {
            return Err(unexpected("no frame magic"));
        }
        let &flags = frame.get(4).ok_or_else(|| unexpected("no frame header"))?;
        if flags & 0b11 != 0 {
            return Err(unexpected("a dictionary"));
        }
        let checksum = if flags >> 2 & 1 == 1 { 4 } else { 0 };
        let single_segment = flags >> 5 & 1 == 1;
        let size_field = match flags >> 6 {
            0 => usize::from(single_segment),
            1 => 2,
            2 => 4,
            _ => 8,
        };
        let mut at = 5 + usize::from(!single_segment) + size_field;
        loop {
            let header = frame
                .get(at..at + 3)
                .ok_or_else(|| unexpected("a block header past the end"))?;
            let header = u32::from_le_bytes([header[0], header[1], header[2], 0]);
            let (last, kind, size) = (header & 1 == 1, header >> 1 & 3, (header >> 3) as usize);
            let body_len = match kind {
                RAW | COMPRESSED => size,
                RLE => 1,
                _ => return Err(unexpected("a reserved block type")),
            };
            let body = frame
                .get(at + 3..at + 3 + body_len)
                .ok_or_else(|| unexpected("a block past the end"))?;
            self.push(kind, size, body);
            at += 3 + body_len;
            if last {
                break;
            }
        }
        if at + checksum != frame.len() {
            return Err(unexpected("bytes after the last block"));
        }
        Ok(())
    }

    /// The frame's bytes so far, with the last block marked (an empty raw block when there is none).
    fn finish(mut self) -> Vec<u8> {
        match self.last {
            Some(at) => self.out[at] |= 1,
            None => self.out.extend_from_slice(&[1, 0, 0]),
        }
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise(n: usize, seed: u64) -> Vec<u8> {
        let mut s = seed | 1;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 40) as u8
            })
            .collect()
    }

    /// A tar-like header: text, zero runs of many lengths (some shorter than an RLE block pays for).
    fn header_like() -> Vec<u8> {
        let mut h = b"bench-00000-v235.jpg".to_vec();
        for (run, text) in [
            (80, "0000644"),
            (1, "0000000"),
            (3, "x"),
            (7, "ustar"),
            (8, "00"),
            (9, "y"),
        ] {
            h.extend(std::iter::repeat_n(0, run));
            h.extend_from_slice(text.as_bytes());
        }
        h.resize(512, 0);
        h
    }

    fn tail_like() -> Vec<u8> {
        let mut t = vec![0u8; 300];
        t.extend_from_slice(b"bench-00000-v235.json");
        t.resize(812, 0);
        t.extend_from_slice(
            br#"{"key":"bench-00000-v235","room":"CR-A","x":1.5,"recipe":"brightness(50)"}"#,
        );
        t.resize(1536, 0);
        t
    }

    /// libzstd's decoder (which checks the content size and the checksum) gives back the content.
    fn decodes_to(frame: &[u8], want: &[u8]) {
        assert_eq!(
            zstd::zstd_safe::get_frame_content_size(frame).ok(),
            Some(Some(want.len() as u64))
        );
        let got = zstd::stream::decode_all(frame).expect("the frame decodes");
        assert!(
            got == want,
            "{} bytes back, {} wanted",
            got.len(),
            want.len()
        );
    }

    #[test]
    fn frames_decode_to_their_content_whatever_the_parts() {
        let big = noise(300_000, 7); // more than two blocks' worth
        let cases: Vec<(Vec<u8>, Vec<u8>, Vec<u8>)> = vec![
            (header_like(), noise(21_000, 1), tail_like()),
            (header_like(), Vec::new(), tail_like()),
            (Vec::new(), noise(100, 2), Vec::new()),
            (Vec::new(), Vec::new(), Vec::new()),
            (vec![0; 200_000], big.clone(), tail_like()), // a zero run over one block
            (header_like(), noise(MAX_BLOCK, 3), big.clone()), // a tail libzstd splits
            (vec![0; 7], vec![0; 5], vec![0; 3]),
            (noise(10, 4), noise(65_000, 5), noise(700, 6)), // sizes across the size fields
        ];
        for (head, payload, tail) in cases {
            let frame = payload_stored(&head, &payload, &tail, 3).unwrap();
            decodes_to(&frame, &[&head[..], &payload, &tail].concat());
        }
    }

    #[test]
    fn every_content_size_field_width_is_read_back() {
        // Around the one-, two- and four-byte fields' limits.
        for size in [0, 255, 256, 257, 65_791, 65_792, 65_793] {
            let payload = noise(size, size as u64);
            let frame = payload_stored(&[], &payload, &[], 3).unwrap();
            decodes_to(&frame, &payload);
        }
    }

    #[test]
    fn the_payload_is_stored_and_zero_runs_cost_a_few_bytes() {
        let (head, payload, tail) = (header_like(), noise(20_000, 9), tail_like());
        let frame = payload_stored(&head, &payload, &tail, 3).unwrap();
        // The payload's bytes appear in the frame as they are.
        assert!(frame.windows(payload.len()).any(|w| w == payload));
        // 512 header bytes, of which 103 are not zero runs, and a 1,536-byte tail mostly zeros.
        let overhead = frame.len() - payload.len();
        assert!(
            overhead < 103 + 6 * 7 + 400,
            "{overhead} bytes beside the payload"
        );
    }

    #[test]
    fn a_damaged_checksum_or_payload_fails_to_decode() {
        let (head, payload, tail) = (header_like(), noise(5_000, 11), tail_like());
        let frame = payload_stored(&head, &payload, &tail, 3).unwrap();
        let mut bad_sum = frame.clone();
        *bad_sum.last_mut().unwrap() ^= 1;
        assert!(zstd::stream::decode_all(&bad_sum[..]).is_err());
        let at = frame
            .windows(payload.len())
            .position(|w| w == payload)
            .unwrap();
        let mut bad_data = frame.clone();
        bad_data[at + 1000] ^= 0x40;
        assert!(zstd::stream::decode_all(&bad_data[..]).is_err());
    }

    #[test]
    fn frames_are_the_same_bytes_every_time() {
        let (head, payload, tail) = (header_like(), noise(30_000, 13), tail_like());
        let a = payload_stored(&head, &payload, &tail, 3).unwrap();
        let b = std::thread::spawn(move || payload_stored(&head, &payload, &tail, 3).unwrap())
            .join()
            .unwrap();
        assert_eq!(a, b);
    }
}

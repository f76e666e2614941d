//! Sharded archives in WebDataset layout (docs/formats.md): each shard one POSIX tar holding, per sample,
//! `KEY.<ext>`, `KEY.json` and `KEY.cls` (the room's class number). In the default container
//! ([`Container::TarZst`]) every sample is its own zstd frame, so a sample can be read by seeking to its
//! frame, and a final frame holds the tar's end-of-archive blocks; in the plain one ([`Container::Tar`])
//! the same members lie uncompressed, one seek per sample too.

use crate::Result;
use crate::augment::Recipe;
use image::ImageEncoder as _;
use serde::{Deserialize, Serialize};

mod codec;
mod frame;
mod read;
mod write;

pub use codec::*;
pub use read::*;
pub use write::*;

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
    fn open(
        self,
        frame: &[u8],
    ) -> std::result::Result<std::borrow::Cow<'_, [u8]>, crate::error::Reason> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use sha2::Digest;
    use std::io::Write;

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

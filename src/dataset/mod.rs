//! Shard folders (datasets): what one is (`Config`, `materialize.json`), how it is written (`write`: the
//! `materialize` driver), read (`read`: `index.json` and one sample at a time) and checked (`verify`), and
//! where its source images come from (`sources`).
//!
//! Every (source, variant) pair is a sample; a seeded permutation spreads them over shards so each shard
//! mixes sources, rooms and variants. Shard `s` holds samples `perm[s·size .. (s+1)·size]`, so its bytes
//! depend only on the plan, the seed and the sources: worker K of N writes the shards `s ≡ K (mod N)`, a
//! resumed run skips shards already complete, and either gives the bytes one uninterrupted run would.
//! Each shard is renamed into place only when complete, then gets a sidecar `NAME-XXXXXX.idx.json` of its
//! samples' locations (a shard is done only with both); `index.json` is assembled from the sidecars last,
//! atomically.

pub mod keys;
pub mod order;
pub mod read;
pub mod sources;
pub mod verify;
pub mod write;

pub use keys::{KEYS_FILE, KeyTable};
pub use read::{parse_index, read_config, read_index};
pub use sources::load_sources;
pub use verify::{Problem, verify, verify_until};
pub use write::{KEEP_SOURCES_BYTES, MaterializeReport, materialize, regenerate, write_index};

use crate::manifest::FrameRecord;
use crate::plan::Plan;
use crate::shard::{Codec, Container, ShardInfo};
pub use order::{Order, OrderKind};
use serde::{Deserialize, Serialize};

/// The format tag of `materialize.json` and `index.json`.
pub use crate::formats::SHARDS as FORMAT;

/// A source image with what its samples inherit. Its pixels are read when a shard needs them
/// ([`SourceImage`]), so a set of any size costs memory only for the sources in hand.
#[derive(Debug, Clone)]
pub struct Source {
    /// Its frame.
    pub frame: FrameRecord,
    /// Its set name.
    pub set: String,
    /// Where its panorama comes from.
    pub image: SourceImage,
}

/// Where a source's panorama comes from.
#[derive(Clone)]
pub enum SourceImage {
    /// Already in memory (benchmarks, tests).
    Decoded(std::sync::Arc<image::RgbImage>),
    /// A panorama file, decoded when read.
    Panorama(std::path::PathBuf),
    /// An omni frame, unwrapped when read.
    Omni {
        /// The frame file.
        path: std::path::PathBuf,
        /// The calibration's unwrapper, shared by every frame.
        unwrapper: std::sync::Arc<crate::omni::FrameUnwrapper>,
    },
}

impl std::fmt::Debug for SourceImage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SourceImage::Decoded(img) => write!(f, "Decoded({}x{})", img.width(), img.height()),
            SourceImage::Panorama(p) => write!(f, "Panorama({})", p.display()),
            SourceImage::Omni { path, .. } => write!(f, "Omni({})", path.display()),
        }
    }
}

impl Source {
    /// Its panorama: decoded (or unwrapped) now, or shared when already in memory.
    ///
    /// # Errors
    /// An image that cannot be read, naming the file and the source's key.
    pub fn load(&self) -> crate::Result<std::sync::Arc<image::RgbImage>> {
        Ok(match &self.image {
            SourceImage::Decoded(img) => img.clone(),
            SourceImage::Panorama(path) => {
                std::sync::Arc::new(crate::image_io::open_rgb(path).map_err(|e| {
                    crate::Error::image(path, format!("source (key {}): {e}", self.frame.key))
                })?)
            }
            SourceImage::Omni { path, unwrapper } => std::sync::Arc::new(unwrapper.open(path)?),
        })
    }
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
    /// The JPEG encoder of the build that wrote the shards, with its exact version (another one
    /// writes other bytes).
    pub encoder: String,
    /// The zstd library that compressed the sample frames, with its version; absent in folders
    /// written before it was recorded.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub zstd: String,
    /// Samples per shard.
    pub shard_size: usize,
    /// zstd level of the sample frames.
    pub zstd_level: i32,
    /// How zstd stores the frames' literals: `raw` for JPEG and PNG payloads; absent (`auto`) for
    /// `npy` and in folders written before the setting existed.
    #[serde(default, skip_serializing_if = "crate::shard::Literals::is_default")]
    pub zstd_literals: crate::shard::Literals,
    /// How the shards hold their samples (absent: the zstd container, as in older folders).
    #[serde(default, skip_serializing_if = "Container::is_default")]
    pub container: Container,
    /// The room names of the sources, sorted: a sample's `KEY.cls` member is its room's position here.
    /// Absent in folders written before the member existed (their samples have none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub classes: Vec<String>,
    /// Source keys, in order.
    pub sources: Vec<String>,
    /// The building's K_b (m), carried from the sources' sets.json or unwrap.json for the pose task
    /// ([`crate::sets::kb`]); absent when none was recorded (and in older folders). Labels, not bytes,
    /// depend on it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_b: Option<f64>,
    /// How samples are ordered across the shards ([`order`]); absent in folders written before the
    /// keyed permutation, whose whole-list shuffle it then means.
    #[serde(default, skip_serializing_if = "OrderKind::is_legacy")]
    pub order: OrderKind,
    /// How the sources' panoramas were made (calibration by content, filter, size, masks): by the
    /// calibration omni frames are unwrapped with, or as the `unwrap.json` beside a panorama manifest
    /// records. Absent when no record says (panoramas made elsewhere, older folders).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unwrap: Option<crate::omni::batch::Unwrapping>,
}

/// The settings of a new dataset (what `Config` records besides the plan and the sources).
#[derive(Debug, Clone)]
pub struct Settings {
    /// Shard name prefix (a-z, 0-9, `_`, `-`).
    pub name: String,
    /// The plan seed.
    pub seed: u64,
    /// Image codec.
    pub codec: Codec,
    /// JPEG quality.
    pub quality: u8,
    /// Samples per shard.
    pub shard_size: usize,
    /// zstd level of the sample frames.
    pub zstd_level: i32,
    /// How the shards hold their samples.
    pub container: Container,
    /// The building's K_b, recorded for the pose task (None: not known).
    pub k_b: Option<f64>,
    /// How the sources' panoramas were made ([`sources::unwrapping`]; None: not known).
    pub unwrap: Option<crate::omni::batch::Unwrapping>,
}

impl Settings {
    /// Checks the settings before any source is loaded.
    ///
    /// # Errors
    /// A shard size of 0, a name that is not a key.
    pub fn check(&self) -> crate::Result<()> {
        if self.shard_size == 0 {
            return Err(crate::Error::invalid("⟨shard_size⟩ must be at least 1"));
        }
        if !crate::manifest::is_valid_key(&self.name) {
            return Err(crate::Error::invalid(format!(
                "⟨name⟩ `{}`: use only a-z, 0-9, `_` and `-`",
                self.name
            )));
        }
        Ok(())
    }
}

impl Config {
    /// The dataset of `plan` over `sources` with `settings`, encoded by this build's JPEG encoder.
    ///
    /// # Errors
    /// A shard size of 0, a name that is not a key, more than `u32::MAX` samples.
    pub fn new(plan: Plan, sources: &[Source], settings: &Settings) -> crate::Result<Config> {
        settings.check()?;
        let config = Config {
            format: FORMAT.into(),
            name: settings.name.clone(),
            plan,
            seed: settings.seed,
            codec: settings.codec,
            quality: settings.quality,
            encoder: crate::image_io::jpeg_encoder_name().into(),
            zstd: crate::shard::zstd_library(),
            shard_size: settings.shard_size,
            zstd_level: settings.zstd_level,
            zstd_literals: crate::shard::Literals::for_codec(settings.codec),
            container: settings.container,
            classes: sources
                .iter()
                .map(|s| s.frame.room.clone())
                .collect::<std::collections::BTreeSet<_>>()
                .into_iter()
                .collect(),
            sources: sources.iter().map(|s| s.frame.key.clone()).collect(),
            k_b: settings.k_b,
            order: OrderKind::Feistel,
            unwrap: settings.unwrap.clone(),
        };
        // Sample numbers are u32 (the shard order of 977,856 samples is 4 MB, not 8).
        if u32::try_from(config.total()).is_err() {
            return Err(crate::Error::invalid(format!(
                "{} sources × {} variants is {} samples, more than {} in one dataset: split the set",
                config.sources.len(),
                config.plan.variants(),
                config.total(),
                u32::MAX
            )));
        }
        Ok(config)
    }

    /// Samples in all.
    pub fn total(&self) -> usize {
        self.sources.len() * self.plan.variants()
    }

    /// Shards in all.
    pub fn shards(&self) -> usize {
        self.total().div_ceil(self.shard_size.max(1))
    }

    /// The positions in [`Config::order`] of shard `s`'s samples (empty past the last shard).
    pub fn shard_range(&self, s: usize) -> std::ops::Range<usize> {
        let total = self.total();
        (s * self.shard_size).min(total)..((s + 1) * self.shard_size).min(total)
    }

    /// The zstd settings of the sample frames.
    pub fn zstd(&self) -> crate::shard::Zstd {
        crate::shard::Zstd {
            level: self.zstd_level,
            literals: self.zstd_literals,
        }
    }

    /// The file name of shard `s` (`NAME-XXXXXX.tar.zst` or `.tar`).
    pub fn shard_name(&self, s: usize) -> String {
        format!("{}-{s:06}.{}", self.name, self.container.ext())
    }

    /// The file name of shard `s`'s sidecar (`NAME-XXXXXX.idx.json`).
    pub fn sidecar_name(&self, s: usize) -> String {
        format!("{}-{s:06}.idx.json", self.name)
    }

    /// The key of sample number `i` (source × variants + variant).
    pub fn key_of(&self, i: u32) -> String {
        let variants = self.plan.variants();
        sample_key(&self.sources[i as usize / variants], i as usize % variants)
    }

    /// Whether `key` is one of the dataset's sample keys (`SOURCE-vNNN` of a source and a variant it
    /// has).
    pub fn holds(&self, key: &str) -> bool {
        let Some(source) = source_of(key) else {
            return false;
        };
        let variant = &key[source.len() + 2..];
        variant.len() >= 3
            && variant
                .parse::<usize>()
                .is_ok_and(|v| v < self.plan.variants() && sample_key(source, v) == key)
            && self.sources.iter().any(|s| s == source)
    }

    /// Every sample key, sorted.
    pub fn keys(&self) -> Vec<String> {
        let mut keys: Vec<String> = (0..self.total() as u32).map(|i| self.key_of(i)).collect();
        keys.sort_unstable();
        keys
    }

    /// The `.cls` number of `room`: its position in [`Config::classes`] (None in older folders, and for
    /// a room the sources did not have).
    pub fn class_of(&self, room: &str) -> Option<u32> {
        let i = self
            .classes
            .binary_search_by(|c| c.as_str().cmp(room))
            .ok()?;
        u32::try_from(i).ok()
    }

    /// SHA-256 (hex) of the config as `materialize.json` holds it: each shard's sidecar records the
    /// fingerprint of the config it was written with, so that a merge of folders written apart refuses
    /// shards of another build, library version or setting.
    pub fn fingerprint(&self) -> String {
        use sha2::Digest as _;
        let bytes = serde_json::to_vec_pretty(self).expect("a config serializes");
        format!("{:x}", sha2::Sha256::digest(&bytes))
    }

    /// What differs between this config (a folder's) and `other` (this run's), a phrase per field, for
    /// the error that refuses to mix them.
    pub fn differences(&self, other: &Config) -> Vec<String> {
        fn text<T: Serialize>(v: &T) -> String {
            serde_json::to_string(v).expect("a config field serializes")
        }
        let recorded = |v: &str| {
            if v.is_empty() {
                "not recorded (an older coldforge)".to_string()
            } else {
                format!("\"{v}\"")
            }
        };
        let mut out = Vec::new();
        let mut field = |name: &str, there: String, here: String| {
            if there != here {
                out.push(format!("{name}: {there} there, {here} in this run"));
            }
        };
        field("format", text(&self.format), text(&other.format));
        field("name", text(&self.name), text(&other.name));
        if self.plan != other.plan {
            field(
                "plan",
                format!("`{}`", self.plan.name),
                format!("`{}` (or its groups differ)", other.plan.name),
            );
        }
        field("seed", text(&self.seed), text(&other.seed));
        field("codec", text(&self.codec), text(&other.codec));
        field("quality", text(&self.quality), text(&other.quality));
        field(
            "JPEG encoder",
            recorded(&self.encoder),
            recorded(&other.encoder),
        );
        field("zstd", recorded(&self.zstd), recorded(&other.zstd));
        field(
            "shard size",
            text(&self.shard_size),
            text(&other.shard_size),
        );
        field(
            "zstd level",
            text(&self.zstd_level),
            text(&other.zstd_level),
        );
        field(
            "zstd literals",
            text(&self.zstd_literals),
            text(&other.zstd_literals),
        );
        field("container", text(&self.container), text(&other.container));
        if self.sources != other.sources {
            field(
                "sources",
                format!("{} sources", self.sources.len()),
                format!("{} (other keys or order)", other.sources.len()),
            );
        }
        if self.classes != other.classes {
            field(
                "rooms",
                format!("{} classes", self.classes.len()),
                format!("{} (other names)", other.classes.len()),
            );
        }
        field("K_b", text(&self.k_b), text(&other.k_b));
        field("order", text(&self.order), text(&other.order));
        match (&self.unwrap, &other.unwrap) {
            (Some(a), Some(b)) => out.extend(
                a.differences(b)
                    .into_iter()
                    .map(|d| format!("unwrapping {d}")),
            ),
            (a, b) if a != b => field(
                "unwrapping",
                a.as_ref().map_or("not recorded".into(), |u| {
                    format!(
                        "recorded (calibration {})",
                        crate::omni::batch::short(&u.calibration_sha256)
                    )
                }),
                b.as_ref().map_or("not recorded".into(), |u| {
                    format!(
                        "recorded (calibration {})",
                        crate::omni::batch::short(&u.calibration_sha256)
                    )
                }),
            ),
            _ => {}
        }
        out
    }

    /// The seeded order of all samples: position `j` holds sample source × variants + variant
    /// ([`order`]; computed by position, or for older folders the whole shuffled list).
    pub fn order(&self) -> Order {
        Order::new(self.order, self.total(), self.seed)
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
    /// [`Config::fingerprint`] of the config the shard was written with; absent in sidecars written
    /// before it was recorded.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub config: String,
}

/// `index.json` (`schemas/index.schema.json`): the dataset and its shards. Where each sample lies is in
/// the key table beside it ([`keys`], `index.keys`), so that finding one sample reads neither this file
/// nor the other samples' entries.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Index {
    /// The dataset.
    pub config: Config,
    /// Samples in all.
    pub total: usize,
    /// The shards, in order.
    pub shards: Vec<ShardInfo>,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_is_a_seeded_permutation() {
        let config = Config {
            format: "x".into(),
            name: "t".into(),
            plan: Plan::paper(),
            seed: 5,
            codec: Codec::Png,
            quality: 95,
            encoder: crate::image_io::jpeg_encoder_name().into(),
            zstd: crate::shard::zstd_library(),
            shard_size: 100,
            zstd_level: 3,
            zstd_literals: crate::shard::Literals::Auto,
            container: Container::TarZst,
            classes: Vec::new(),
            sources: (0..7).map(|k| format!("s{k}")).collect(),
            k_b: None,
            order: OrderKind::FisherYates,
            unwrap: None,
        };
        for kind in [OrderKind::FisherYates, OrderKind::Feistel] {
            let config = Config {
                order: kind,
                ..config.clone()
            };
            let all = |c: &Config| c.order().slice(0..c.total()).into_owned();
            let o = all(&config);
            let mut sorted = o.clone();
            sorted.sort();
            assert_eq!(sorted, (0..7 * 352).collect::<Vec<u32>>());
            assert_eq!(o, all(&config));
            assert_ne!(
                o,
                all(&Config {
                    seed: 6,
                    ..config.clone()
                })
            );
            assert_eq!(config.shards(), 25);
            // The first shard mixes sources.
            let first: std::collections::BTreeSet<u32> = o[..100].iter().map(|i| i / 352).collect();
            assert!(first.len() >= 5, "{kind:?}");
        }
        // A config without `order` (an older folder) means the whole-list shuffle; a new one says so.
        let mut json = serde_json::to_value(&config).unwrap();
        assert!(json.get("order").is_none());
        json["order"] = "feistel".into();
        let read: Config = serde_json::from_value(json).unwrap();
        assert_eq!(read.order, OrderKind::Feistel);
    }
}

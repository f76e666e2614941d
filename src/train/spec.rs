//! What a model is ([`ModelSpec`]: extractor, pool, head, input), checked, and the texts its settings
//! are written in (`4x16`, `none`, `500-500-5`).

use super::arch::Arch;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// The adaptive pool of run folders written before `--pool` existed (their config.json has no `pool`).
pub const LEGACY_POOL: [usize; 2] = [4, 16];

fn legacy_pool() -> Option<[usize; 2]> {
    Some(LEGACY_POOL)
}

/// What a model is: everything needed to rebuild it (config.json holds it).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// The feature extractor.
    pub arch: Arch,
    /// The head's layer sizes, e.g. [500, 500, 5]; the last is the descriptor's size.
    pub head: Vec<usize>,
    /// Input height and width.
    pub input: [usize; 2],
    /// The adaptive average pool between the extractor and the head, height × width cells per channel;
    /// None: the head sees the last convolutional layer as it is (the paper's reading). Absent in older
    /// configs, which pooled to 4 × 16.
    #[serde(default = "legacy_pool")]
    pub pool: Option<[usize; 2]>,
}

impl ModelSpec {
    /// Checks the head and that the input survives the extractor.
    ///
    /// # Errors
    /// An empty head, a zero layer, an input too small.
    pub fn validate(&self) -> Result<()> {
        if self.head.is_empty() || self.head.contains(&0) {
            return Err(Error::invalid(format!(
                "head {:?}: give layer sizes like 500-500-5 (each at least 1)",
                self.head
            )));
        }
        if self.pool.is_some_and(|p| p.contains(&0)) {
            return Err(Error::invalid(
                "⟨pool⟩: give cells like 4x16 (each at least 1), or none",
            ));
        }
        self.arch
            .feature_size(self.input[0], self.input[1])
            .map(|_| ())
    }

    /// The head's input size: channels × the pooled (or unpooled) feature map.
    ///
    /// # Errors
    /// An input too small for the extractor.
    pub fn flattened(&self) -> Result<usize> {
        let [h, w] = match self.pool {
            Some(p) => p,
            None => self.arch.feature_size(self.input[0], self.input[1])?,
        };
        Ok(self.arch.channels() * h * w)
    }

    /// The descriptor's size (the head's last layer).
    pub fn descriptor_size(&self) -> usize {
        *self.head.last().expect("a validated head is not empty")
    }
}

/// `HxW`, as the command line writes a size.
pub fn size_text([h, w]: [usize; 2]) -> String {
    format!("{h}x{w}")
}

/// `--pool`'s text: `none` or `HxW`.
pub fn pool_text(pool: Option<[usize; 2]>) -> String {
    pool.map_or_else(|| "none".into(), size_text)
}

/// `--head`'s text: sizes joined by `-`.
pub fn head_text(head: &[usize]) -> String {
    head.iter()
        .map(usize::to_string)
        .collect::<Vec<_>>()
        .join("-")
}

/// Parses a head like `500-500-5`.
///
/// # Errors
/// Text that is not sizes separated by `-`.
pub fn parse_head(text: &str) -> Result<Vec<usize>> {
    let sizes: Option<Vec<usize>> = text
        .split('-')
        .map(|s| s.trim().parse().ok().filter(|&n| n > 0))
        .collect();
    sizes.filter(|s| !s.is_empty()).ok_or_else(|| {
        Error::invalid(format!(
            "head `{text}`: expected layer sizes separated by `-`, e.g. 500-500-5, 500-100-10, 1000-1000-10, 4096-4096-1000"
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_head_is_sizes_separated_by_dashes() {
        assert!(parse_head("500-x").is_err());
        assert!(parse_head("500-0").is_err());
        assert_eq!(parse_head("1000-1000-10").unwrap(), [1000, 1000, 10]);
        assert_eq!(head_text(&[500, 500, 5]), "500-500-5");
        assert_eq!(pool_text(None), "none");
        assert_eq!(pool_text(Some([4, 16])), "4x16");
    }
}

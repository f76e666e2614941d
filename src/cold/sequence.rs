//! Sequence identifiers: `seq<N>_<cond><K>`, e.g. `seq2_cloudy3`, found anywhere in a folder name.

use serde::{Deserialize, Serialize};
use std::fmt;

/// A lighting condition of COLD.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Condition {
    /// Overcast daylight: diffuse light.
    Cloudy,
    /// Night: ceiling lamps on, windows black.
    Night,
    /// Direct sunlight through the windows.
    Sunny,
}

impl Condition {
    /// All conditions, in COLD's order.
    pub const ALL: [Condition; 3] = [Condition::Cloudy, Condition::Night, Condition::Sunny];

    /// The lowercase name used in folder names.
    pub fn as_str(self) -> &'static str {
        match self {
            Condition::Cloudy => "cloudy",
            Condition::Night => "night",
            Condition::Sunny => "sunny",
        }
    }
}

impl fmt::Display for Condition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A sequence: path number, lighting condition and repeat number (`seq2_cloudy3`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct SequenceId {
    /// The path number N of `seqN` ("Path N" in papers).
    pub path: u32,
    /// The lighting condition.
    pub condition: Condition,
    /// The repeat number K.
    pub repeat: u32,
}

impl SequenceId {
    /// Builds an id.
    pub fn new(path: u32, condition: Condition, repeat: u32) -> Self {
        SequenceId {
            path,
            condition,
            repeat,
        }
    }

    /// Finds `seq<N>_<cond><K>` anywhere in `name` (e.g. `cold-freiburg_part_a_seq2_cloudy3`).
    /// The match must not continue into more digits or letters: `seq2_cloudy3x` is not a sequence name.
    pub fn find_in(name: &str) -> Option<SequenceId> {
        let bytes = name.as_bytes();
        let mut start = 0;
        while let Some(pos) = name[start..].find("seq") {
            let at = start + pos;
            start = at + 3;
            // Must not be glued to a preceding letter or digit (`myseq2_...` is not a sequence).
            if at > 0 && bytes[at - 1].is_ascii_alphanumeric() {
                continue;
            }
            if let Some(id) = Self::parse_at(&name[at + 3..]) {
                return Some(id);
            }
        }
        None
    }

    fn parse_at(rest: &str) -> Option<SequenceId> {
        let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
        if digits == 0 || digits > 3 {
            return None;
        }
        let path: u32 = rest[..digits].parse().ok()?;
        let rest = rest[digits..].strip_prefix('_')?;
        let condition = Condition::ALL
            .into_iter()
            .find(|c| rest.starts_with(c.as_str()))?;
        let rest = &rest[condition.as_str().len()..];
        let k = rest.bytes().take_while(u8::is_ascii_digit).count();
        if k == 0 || k > 3 {
            return None;
        }
        if rest[k..]
            .bytes()
            .next()
            .is_some_and(|b| b.is_ascii_alphanumeric())
        {
            return None;
        }
        let repeat: u32 = rest[..k].parse().ok()?;
        Some(SequenceId::new(path, condition, repeat))
    }
}

impl fmt::Display for SequenceId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "seq{}_{}{}", self.path, self.condition, self.repeat)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_sequence_in_original_and_renamed_folders() {
        let want = SequenceId::new(2, Condition::Cloudy, 3);
        for name in [
            "seq2_cloudy3",
            "cold-freiburg_part_a_seq2_cloudy3",
            "fr_seq2_cloudy3",
            "seq2_cloudy3.tar.d",
        ] {
            assert_eq!(SequenceId::find_in(name), Some(want), "{name}");
        }
        assert_eq!(want.to_string(), "seq2_cloudy3");
    }

    #[test]
    fn rejects_near_misses() {
        for name in [
            "seq_cloudy3",
            "seq2_cloudy",
            "seq2_rainy1",
            "seq2_cloudy3x",
            "myseq2_cloudy3",
            "omni_cam",
        ] {
            assert_eq!(SequenceId::find_in(name), None, "{name}");
        }
    }

    #[test]
    fn skips_a_false_start() {
        assert_eq!(
            SequenceId::find_in("seqs_seq1_night2"),
            Some(SequenceId::new(1, Condition::Night, 2))
        );
    }
}

//! Where the command line meets the library: clap's mirrors of library enums (each with a `From`), and the
//! parsers of argument texts (`HxW` sizes, `K/N` workers). Every command file takes its values from here.

use clap::ValueEnum;
use coldforge::omni::Filter;
use coldforge::pairs::Task;
use coldforge::shard::Codec;
use coldforge::train::run::Objective;

/// The `--codec` values.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum CodecArg {
    /// JPEG.
    Jpg,
    /// PNG.
    Png,
    /// Raw uint8 NumPy arrays.
    Npy,
}

impl From<CodecArg> for Codec {
    fn from(c: CodecArg) -> Codec {
        match c {
            CodecArg::Jpg => Codec::Jpg,
            CodecArg::Png => Codec::Png,
            CodecArg::Npy => Codec::Npy,
        }
    }
}

/// The `--filter` values.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FilterArg {
    /// Bilinear interpolation at each pixel's centre.
    Bilinear,
    /// Area-averaged supersampling over each pixel's footprint (no aliasing on the outer ring).
    Area,
}

impl From<FilterArg> for Filter {
    fn from(f: FilterArg) -> Filter {
        match f {
            FilterArg::Bilinear => Filter::Bilinear,
            FilterArg::Area => Filter::Area,
        }
    }
}

/// The `--task` values.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum TaskArg {
    /// Same room (0) or not (1).
    Room,
    /// Distance / K_b within a room, 1 across rooms.
    Pose,
}

impl From<TaskArg> for Task {
    fn from(t: TaskArg) -> Task {
        match t {
            TaskArg::Room => Task::Room,
            TaskArg::Pose => Task::Pose,
        }
    }
}

/// The `--objective` values.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ObjectiveArg {
    /// A Siamese branch on labelled pairs (contrastive loss).
    Siamese,
    /// A room classifier (cross-entropy), one output per room.
    Classify,
}

impl From<ObjectiveArg> for Objective {
    fn from(o: ObjectiveArg) -> Objective {
        match o {
            ObjectiveArg::Siamese => Objective::Siamese,
            ObjectiveArg::Classify => Objective::Classify,
        }
    }
}

/// Parses a panorama size `HxW` (e.g. `128x512`) into (height, width).
pub fn parse_size(text: &str) -> anyhow::Result<(u32, u32)> {
    let parse = || -> Option<(u32, u32)> {
        let (h, w) = text.split_once(['x', 'X'])?;
        let (h, w) = (h.trim().parse().ok()?, w.trim().parse().ok()?);
        (h >= 1 && w >= 2).then_some((h, w))
    };
    parse().ok_or_else(|| {
        anyhow::anyhow!(
            "size `{text}`: expected HEIGHTxWIDTH, e.g. 128x512 (height ≥ 1, width ≥ 2)"
        )
    })
}

/// Parses `--worker K/N` (0 ≤ K < N).
pub fn parse_worker(text: &str) -> anyhow::Result<(usize, usize)> {
    let parsed = text.split_once('/').and_then(|(k, n)| {
        Some((
            k.trim().parse::<usize>().ok()?,
            n.trim().parse::<usize>().ok()?,
        ))
    });
    match parsed {
        Some((k, n)) if n >= 1 && k < n => Ok((k, n)),
        _ => anyhow::bail!("--worker `{text}`: expected K/N with 0 ≤ K < N, e.g. 0/4"),
    }
}

//! Where the command line meets the library: clap's mirrors of library enums (each with a `From`), and the
//! parsers of argument texts (`HxW` sizes, `K/N` workers). Every command file takes its values from here.

use clap::ValueEnum;
use coldforge::omni::Filter;
use coldforge::pairs::Task;
use coldforge::shard::{Codec, Container};
use coldforge::train::backend::Compute;
use coldforge::train::config::Objective;
use coldforge::train::schedule::LrSchedule;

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

/// The `--container` values.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ContainerArg {
    /// Each sample its own zstd frame (`NAME-XXXXXX.tar.zst`).
    #[value(name = "tar.zst")]
    TarZst,
    /// Plain POSIX tar (`NAME-XXXXXX.tar`) with a wids index, for readers without zstd.
    Tar,
}

impl From<ContainerArg> for Container {
    fn from(c: ContainerArg) -> Container {
        match c {
            ContainerArg::TarZst => Container::TarZst,
            ContainerArg::Tar => Container::Tar,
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

/// The `--device` values.
#[derive(Debug, Clone, Copy, Default, ValueEnum)]
pub enum DeviceArg {
    /// The CPU (every build).
    #[default]
    Cpu,
    /// The first CUDA GPU (a build with `--features cuda`).
    Cuda,
    /// The graphics adapter wgpu picks, a GPU first (a build with `--features wgpu`).
    Wgpu,
}

impl From<DeviceArg> for Compute {
    fn from(d: DeviceArg) -> Compute {
        match d {
            DeviceArg::Cpu => Compute::Cpu,
            DeviceArg::Cuda => Compute::Cuda,
            DeviceArg::Wgpu => Compute::Wgpu,
        }
    }
}

/// The `--lr-schedule` values.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum LrScheduleArg {
    /// The learning rate at every step.
    Constant,
    /// A cosine decay from the learning rate to zero over the run's steps.
    Cosine,
}

impl From<LrScheduleArg> for LrSchedule {
    fn from(s: LrScheduleArg) -> LrSchedule {
        match s {
            LrScheduleArg::Constant => LrSchedule::Constant,
            LrScheduleArg::Cosine => LrSchedule::Cosine,
        }
    }
}

/// clap's check of an `HxW` value: a malformed one is a usage error (exit 2) before any work.
pub fn size_value(text: &str) -> Result<String, String> {
    parse_size(text)
        .map(|_| text.to_string())
        .map_err(crate::cli::message)
}

/// clap's check of a `--pool` value (`none` or `HxW`).
pub fn pool_value(text: &str) -> Result<String, String> {
    parse_pool(text)
        .map(|_| text.to_string())
        .map_err(crate::cli::message)
}

/// clap's check of a `--head` value (layer sizes joined by `-`).
pub fn head_value(text: &str) -> Result<String, String> {
    coldforge::train::spec::parse_head(text)
        .map(|_| text.to_string())
        .map_err(crate::cli::message)
}

/// clap's check of a memory size (`8GiB`, `512M`, bytes).
pub fn memory_value(text: &str) -> Result<String, String> {
    coldforge::train::memory::parse_size(text)
        .map(|_| text.to_string())
        .map_err(crate::cli::message)
}

/// clap's check of a `--worker` value's form (`K/N`, `slurm`, `k8s/N`); the environment a scheduler's
/// form reads is checked when the command runs.
pub fn worker_value(text: &str) -> Result<String, String> {
    let form = if text == "slurm" {
        Ok(())
    } else if let Some(n) = text.strip_prefix("k8s/") {
        match n.trim().parse::<usize>() {
            Ok(n) if n >= 1 => Ok(()),
            _ => Err(format!(
                "`{text}`: expected k8s/N with N ≥ 1 the Job's completions, e.g. k8s/16"
            )),
        }
    } else {
        parse_worker(text).map(|_| ()).map_err(crate::cli::message)
    };
    form.map(|()| text.to_string())
}

/// clap's check of a comma-separated list of `HxW` sizes.
pub fn sizes_value(text: &str) -> Result<String, String> {
    for part in text.split(',') {
        parse_size(part.trim()).map_err(crate::cli::message)?;
    }
    Ok(text.to_string())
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

/// Parses `--pool`: `none`, or cells `HxW`.
pub fn parse_pool(text: &str) -> anyhow::Result<Option<[usize; 2]>> {
    if text == "none" {
        return Ok(None);
    }
    let (h, w) = parse_size(text)
        .map_err(|e| anyhow::anyhow!("--pool {text}: give `none` or cells like 4x16 ({e})"))?;
    Ok(Some([h as usize, w as usize]))
}

/// Parses `--worker`: `K/N` (0 ≤ K < N); `slurm` (a Slurm job array's task: K is
/// `SLURM_ARRAY_TASK_ID` − `SLURM_ARRAY_TASK_MIN`, N is `SLURM_ARRAY_TASK_COUNT`); or `k8s/N` (a Kubernetes
/// Indexed Job's pod: K is `JOB_COMPLETION_INDEX`). `env` reads the environment.
pub fn parse_worker_from(
    text: &str,
    env: impl Fn(&str) -> Option<String>,
) -> anyhow::Result<(usize, usize)> {
    let var = |name: &str, what: &str| -> anyhow::Result<usize> {
        let value = env(name).ok_or_else(|| {
            anyhow::anyhow!(
                "--worker {text}: {name} is not set ({what}); outside such a job give --worker K/N"
            )
        })?;
        value.trim().parse::<usize>().map_err(|_| {
            anyhow::anyhow!("--worker {text}: {name}={value:?} is not a whole number ({what})")
        })
    };
    let (k, n) = if text == "slurm" {
        let what = "sbatch --array sets it";
        if let Some(step) = env("SLURM_ARRAY_TASK_STEP")
            && step.trim() != "1"
        {
            anyhow::bail!(
                "--worker slurm: the array's step is {step} (SLURM_ARRAY_TASK_STEP); use a contiguous array such as --array=0-15, or --worker K/N"
            );
        }
        let id = var("SLURM_ARRAY_TASK_ID", what)?;
        let min =
            env("SLURM_ARRAY_TASK_MIN").map_or(Ok(0), |_| var("SLURM_ARRAY_TASK_MIN", what))?;
        let count = var("SLURM_ARRAY_TASK_COUNT", what)?;
        let Some(k) = id.checked_sub(min) else {
            anyhow::bail!(
                "--worker slurm: SLURM_ARRAY_TASK_ID={id} is below SLURM_ARRAY_TASK_MIN={min}; is this the array's environment?"
            );
        };
        (k, count)
    } else if let Some(n) = text.strip_prefix("k8s/") {
        let n = n.trim().parse::<usize>().map_err(|_| {
            anyhow::anyhow!(
                "--worker {text}: expected k8s/N with N the Job's completions, e.g. k8s/16"
            )
        })?;
        let k = var(
            "JOB_COMPLETION_INDEX",
            "a Kubernetes Indexed Job sets it in every pod",
        )?;
        (k, n)
    } else {
        return parse_worker(text);
    };
    if n == 0 || k >= n {
        anyhow::bail!(
            "--worker {text}: worker {k} of {n} from the environment is out of range (0 ≤ K < N)"
        );
    }
    Ok((k, n))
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
        _ => anyhow::bail!(
            "--worker `{text}`: expected K/N with 0 ≤ K < N (e.g. 0/4), `slurm` or `k8s/N`"
        ),
    }
}

/// How an experiment's (or the demo's) networks train: every cell starts from these.
#[derive(Debug, Clone, clap::Args)]
pub struct RecipeArgs {
    /// Architecture of the localization networks.
    #[arg(long, default_value = "simple1", value_name = "ARCH")]
    pub arch: String,
    /// Network input size [default: 32x128].
    #[arg(long, value_name = "HxW", value_parser = size_value)]
    pub input: Option<String>,
    /// Training epochs of every Siamese cell [default: 5: each starts from a trained room classifier].
    #[arg(long, value_name = "E")]
    pub epochs: Option<usize>,
    /// Training pairs per epoch (default: one per image of training set 1, as the paper's).
    #[arg(long, value_name = "N")]
    pub pairs_per_epoch: Option<usize>,
    /// Learning rate.
    #[arg(long, default_value_t = 0.01, value_name = "LR")]
    pub lr: f64,
    /// Pairs per step.
    #[arg(long, default_value_t = 16, value_name = "B")]
    pub batch: usize,
    /// Share of same-room pairs (the paper's best for localization: 0.4).
    #[arg(long, default_value_t = 0.4, value_name = "P")]
    pub same: f64,
    /// Contrastive margin α.
    #[arg(long, default_value_t = 1.0)]
    pub margin: f64,
    /// `--pool` of `coldforge train`: none (the paper's flattening) or HxW.
    #[arg(long, default_value = "none", value_name = "none|HxW", value_parser = pool_value)]
    pub pool: String,
    /// Head of the localization networks.
    #[arg(long, default_value = "500-500-5", value_name = "SIZES", value_parser = head_value)]
    pub head: String,
    /// Where the Siamese networks start: `places` (a place classifier of the same network trained first
    /// on the same training set, with --place-cell's squares: our stand-in for ImageNet weights), `rooms`
    /// (a room classifier instead) or `scratch` (random weights).
    #[arg(long, default_value = "places", value_name = "places|rooms|scratch")]
    pub init: String,
    /// Epochs of the classifiers (the CNN rows, and the Siamese networks' start).
    #[arg(long, default_value_t = 10, value_name = "E")]
    pub classifier_epochs: usize,
    /// The comparison's place-classifier row (ours): a classifier of the M-metre squares of each room
    /// (`coldforge train --place-cell M`), or `none` for no such row.
    #[arg(long, default_value = "4", value_name = "M|none")]
    pub place_cell: String,
}

impl RecipeArgs {
    /// The library's recipe, with `seed`.
    pub fn recipe(&self, seed: u64) -> anyhow::Result<coldforge::experiment::Protocol> {
        let (h, w) = parse_size(self.input.as_deref().unwrap_or("32x128"))?;
        let recipe = coldforge::experiment::Protocol {
            arch: coldforge::train::arch::Arch::parse(&self.arch)?,
            input: [h as usize, w as usize],
            epochs: self.epochs.unwrap_or(5),
            pairs_per_epoch: self.pairs_per_epoch,
            lr: self.lr,
            batch: self.batch,
            same: self.same,
            margin: self.margin,
            pool: parse_pool(&self.pool)?,
            head: coldforge::train::spec::parse_head(&self.head)?,
            init: coldforge::experiment::Init::parse(&self.init)?,
            classifier_epochs: match self.classifier_epochs {
                0 => anyhow::bail!("--classifier-epochs 0: a classifier trains at least one epoch"),
                e => e,
            },
            place_cell: match self.place_cell.as_str() {
                "none" => None,
                text => match text.parse::<f64>() {
                    Ok(m) if m.is_finite() && m > 0.0 => Some(m),
                    _ => anyhow::bail!(
                        "--place-cell {text}: give the side of a place in metres (e.g. 4), or none"
                    ),
                },
            },
            seed,
        };
        recipe.check()?;
        Ok(recipe)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn from(text: &str, vars: &[(&str, &str)]) -> anyhow::Result<(usize, usize)> {
        parse_worker_from(text, |name| {
            vars.iter()
                .find(|(n, _)| *n == name)
                .map(|(_, v)| v.to_string())
        })
    }

    #[test]
    fn workers_come_from_slurm_and_kubernetes_environments() {
        assert_eq!(from("2/5", &[]).unwrap(), (2, 5));
        let slurm = [
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "8"),
        ];
        assert_eq!(from("slurm", &slurm).unwrap(), (3, 8));
        // An array numbered from 1 (--array=1-8): its first task is worker 0.
        let from_one = [
            ("SLURM_ARRAY_TASK_ID", "8"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "8"),
            ("SLURM_ARRAY_TASK_STEP", "1"),
        ];
        assert_eq!(from("slurm", &from_one).unwrap(), (7, 8));
        assert_eq!(
            from("k8s/16", &[("JOB_COMPLETION_INDEX", "15")]).unwrap(),
            (15, 16)
        );
    }

    #[test]
    fn a_missing_or_wrong_environment_is_refused_naming_the_variable() {
        let err = from("slurm", &[]).unwrap_err().to_string();
        assert!(err.contains("SLURM_ARRAY_TASK_ID"), "{err}");
        let err = from("k8s/4", &[]).unwrap_err().to_string();
        assert!(err.contains("JOB_COMPLETION_INDEX"), "{err}");
        let err = from("k8s/4", &[("JOB_COMPLETION_INDEX", "4")])
            .unwrap_err()
            .to_string();
        assert!(err.contains("out of range"), "{err}");
        let err = from("k8s/4", &[("JOB_COMPLETION_INDEX", "two")])
            .unwrap_err()
            .to_string();
        assert!(err.contains("JOB_COMPLETION_INDEX=\"two\""), "{err}");
        let stepped = [
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
        ];
        let err = from("slurm", &stepped).unwrap_err().to_string();
        assert!(err.contains("SLURM_ARRAY_TASK_STEP"), "{err}");
        let below = [
            ("SLURM_ARRAY_TASK_ID", "0"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ];
        let err = from("slurm", &below).unwrap_err().to_string();
        assert!(err.contains("below SLURM_ARRAY_TASK_MIN=1"), "{err}");
        let err = from("k8s/x", &[]).unwrap_err().to_string();
        assert!(err.contains("k8s/N"), "{err}");
        let err = from("4/4", &[]).unwrap_err().to_string();
        assert!(err.contains("K/N"), "{err}");
    }
}

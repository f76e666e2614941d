//! The peak memory of a training step, estimated before the first step from the network's shape, so
//! that a run too large for the machine is refused with what to lower instead of being killed by the
//! kernel (or aborting on a failed allocation) part way in.
//!
//! The model (docs/train.md, "Memory"), in f32 values of 4 bytes:
//! `peak = BASE + 4 B × (PER_PARAMETER × parameters + images × (PER_KEPT × kept + PER_WORKSPACE × workspace))`
//! — the weights with their gradients and SGD momenta; every image's layer outputs kept for the backward
//! pass, with their gradients; and the largest convolution's unfolded input, which the backend builds
//! for the whole step at once ([`Footprint`] counts each). `images` is the step's images: two per pair
//! for a Siamese network. The constants were fitted to 25 peaks measured with `coldforge bench train`
//! (Simple 1 and 2, AlexNet, VGG11, VGG11-BN, VGG16, DenseNet-121; three input sizes, pooled and not,
//! batches 4, 8 and 16: within 19 %, 9 % on average, the test's ten within 16 %; docs/performance.md,
//! "memory"), and a test holds the estimate to within 20 % of peaks it measures. ReLU outputs add
//! nothing measurable (the fit gives them no weight), so they are not counted. The workspace weighs little since the convolutions unfold
//! their input in blocks of a few hundred KiB (vendor/burn-flex/PATCHED.md) rather than whole.

use super::backend::Compute;
use super::footprint::Footprint;
use super::spec::ModelSpec;
use crate::{Error, Result};

/// The process before the network: the binary, the thread pool, the allocator's arenas (bytes).
const BASE: f64 = 20.0 * MIB;
/// f32 copies per weight: the weight, its gradient, its momentum and the update's temporary.
const PER_PARAMETER: f64 = 4.0;
/// f32 copies per kept layer output: the output, its gradient and the backward's temporaries at the
/// peak of the backward pass.
const PER_KEPT: f64 = 2.15;
/// f32 copies per value of the largest unfolded convolution input (fitted: what the convolution paths
/// that still unfold whole — 1 × 1 kernels, strides above one — hold).
const PER_WORKSPACE: f64 = 0.10;

const MIB: f64 = 1024.0 * 1024.0;
const GIB: f64 = 1024.0 * MIB;

/// A step's estimated peak, and what it is made of (bytes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The whole peak resident memory.
    pub bytes: f64,
    /// Of which the weights, their gradients and momenta.
    pub parameters: f64,
    /// Of which the step's layer outputs and the convolution workspace.
    pub activations: f64,
}

impl Estimate {
    /// The estimate for `images` images per step through `spec`'s network.
    ///
    /// # Errors
    /// An input too small for the extractor.
    pub fn of(spec: &ModelSpec, images: usize) -> Result<Estimate> {
        let f: Footprint = spec.footprint()?;
        let parameters = 4.0 * PER_PARAMETER * f.parameters as f64;
        let per_image = PER_KEPT * f.kept as f64 + PER_WORKSPACE * f.workspace as f64;
        let activations = 4.0 * images as f64 * per_image;
        Ok(Estimate {
            bytes: BASE + parameters + activations,
            parameters,
            activations,
        })
    }

    /// The peak in MiB.
    pub fn mib(&self) -> f64 {
        self.bytes / MIB
    }

    /// One line for a person: `about 2.1 GiB (activations 1.9 GiB, weights … 180 MiB)`.
    pub fn describe(&self) -> String {
        format!(
            "about {} (activations {}, weights with gradients and momenta {})",
            size(self.bytes),
            size(self.activations),
            size(self.parameters)
        )
    }
}

/// `bytes` as TiB, GiB or MiB, for messages.
fn size(bytes: f64) -> String {
    if bytes >= 1024.0 * GIB {
        format!("{:.1} TiB", bytes / (1024.0 * GIB))
    } else if bytes >= GIB {
        format!("{:.1} GiB", bytes / GIB)
    } else {
        format!("{:.0} MiB", bytes / MIB)
    }
}

/// The memory this process may still use, bytes: the kernel's `MemAvailable`, and the cgroup's limit
/// less its usage where one is set. None where neither can be read (not Linux).
pub fn available() -> Option<f64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok();
    let system = meminfo.as_deref().and_then(|m| {
        m.lines()
            .find_map(|l| l.strip_prefix("MemAvailable:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
            .map(|kib| kib * 1024.0)
    });
    let read = |p: &str| {
        std::fs::read_to_string(p)
            .ok()
            .and_then(|v| v.trim().parse::<f64>().ok())
    };
    let cgroup = match (
        read("/sys/fs/cgroup/memory.max"),
        read("/sys/fs/cgroup/memory.current"),
    ) {
        (Some(max), Some(used)) => Some((max - used).max(0.0)),
        _ => None,
    };
    match (system, cgroup) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// Parses `--max-memory`: a size such as `8GiB`, `512MiB`, `16G` or a plain number of bytes.
///
/// # Errors
/// Anything else, saying what to write.
pub fn parse_size(text: &str) -> Result<f64> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let scale = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" | "kib" => 1024.0,
        "m" | "mb" | "mib" => MIB,
        "g" | "gb" | "gib" => GIB,
        "t" | "tb" | "tib" => 1024.0 * GIB,
        _ => f64::NAN,
    };
    match number.parse::<f64>() {
        Ok(n) if n > 0.0 && n.is_finite() && scale.is_finite() => Ok(n * scale),
        _ => Err(Error::invalid(format!(
            "⟨max_memory⟩ {text}: give a size such as 8GiB, 512MiB or 16G"
        ))),
    }
}

/// The estimate of a step of `spec` with `images` images on `device`, or an error when it exceeds
/// `limit` (bytes; None: on the CPU the memory available now, when it can be read; on a GPU, whose free
/// memory is not read, no limit), naming what to lower.
///
/// # Errors
/// An input too small for the extractor; a step larger than the limit.
pub fn check(
    spec: &ModelSpec,
    images: usize,
    batch: usize,
    limit: Option<f64>,
    device: Compute,
) -> Result<Estimate> {
    let estimate = Estimate::of(spec, images)?;
    let (limit, what) = match (limit, device) {
        (Some(l), _) => (Some(l), "⟨max_memory⟩"),
        (None, Compute::Cpu) => (available(), "available"),
        (None, _) => (None, "available"),
    };
    if let Some(limit) = limit.filter(|&l| estimate.bytes > l) {
        let [h, w] = spec.input;
        let lower = if estimate.activations >= estimate.parameters {
            "lower ⟨input⟩ or ⟨batch⟩, or pick a smaller ⟨arch⟩"
        } else {
            // Without a pool the head's first layer grows with the input.
            "give ⟨pool⟩ (e.g. 4x16) or lower ⟨input⟩, or give a smaller ⟨head⟩"
        };
        return Err(Error::invalid(format!(
            "a training step of {} at {h}x{w} with batch {batch} needs {}, more than the {} {what}: {lower}{}",
            spec.arch.name(),
            estimate.describe(),
            size(limit),
            if what == "available" {
                " (or set ⟨max_memory⟩ if you know the estimate is wrong)"
            } else {
                ""
            }
        )));
    }
    Ok(estimate)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::arch::Arch;

    fn spec(arch: Arch, h: usize, w: usize, pool: Option<[usize; 2]>) -> ModelSpec {
        ModelSpec {
            arch,
            head: vec![500, 500, 5],
            input: [h, w],
            pool,
        }
    }

    #[test]
    fn the_footprint_counts_every_weight_and_layer_output() {
        // Simple 1 at 32 × 128 pooled to 4 × 16, counted by hand: convs 3→3→8→16 (3 × 3, with
        // biases), then the head 1024 → 500 → 500 → 5.
        let f = spec(Arch::Simple1, 32, 128, Some([4, 16]))
            .footprint()
            .unwrap();
        let convs = (3 * 3 * 9 + 3) + (3 * 8 * 9 + 8) + (8 * 16 * 9 + 16);
        let head = (1024 * 500 + 500) + (500 * 500 + 500) + (500 * 5 + 5);
        assert_eq!(f.parameters, (convs + head) as u64);
        let hw = 32 * 128;
        // Kept: the input; the convolutions' outputs at 3, 8 and 16 channels; the 2 × 2 pool; the
        // adaptive pool; the head layers. ReLUs: one after each convolution and head layer.
        let kept = 3 * hw + (3 + 8 + 16) * hw + 16 * hw / 4 + 1024 + (500 + 500 + 5);
        assert_eq!(f.kept, kept as u64);
        assert_eq!(f.relu, ((3 + 8 + 16) * hw + 500 + 500 + 5) as u64);
        // The largest unfolded input: the last convolution's, 8 channels × 3 × 3 per pixel.
        assert_eq!(f.workspace, (8 * 9 * hw) as u64);
    }

    #[test]
    fn densenet_counts_torchvisions_weights() {
        // torchvision's densenet121 features hold 6,953,856 weights (7,978,856 with its 1000-class
        // classifier); ours has no biases in the convolutions either, plus the head.
        let f = spec(Arch::Densenet, 128, 512, Some([1, 1]))
            .footprint()
            .unwrap();
        let head = (1024 * 500 + 500) + (500 * 500 + 500) + (500 * 5 + 5);
        assert_eq!(f.parameters - head as u64, 6_953_856);
    }

    #[test]
    fn a_step_beyond_the_limit_is_refused_with_what_to_lower() {
        let huge = spec(Arch::Simple1, 100_000, 100_000, None);
        let err = check(&huge, 32, 16, Some(24.0 * GIB), Compute::Cpu)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("simple1 at 100000x100000 with batch 16"),
            "{err}"
        );
        assert!(err.contains("more than the 24.0 GiB `max_memory`"), "{err}");
        let small = spec(Arch::Simple1, 32, 128, Some([4, 16]));
        assert!(check(&small, 32, 16, Some(24.0 * GIB), Compute::Cpu).is_ok());
        // Unpooled Simple 1 at 128 × 512: its first head layer (262,144 × 500 weights) dominates.
        let wide = spec(Arch::Simple1, 128, 512, None);
        let err = check(&wide, 2, 1, Some(GIB), Compute::Cpu)
            .unwrap_err()
            .to_string();
        assert!(err.contains("`pool`"), "{err}");
    }

    #[test]
    fn sizes_parse_in_the_usual_units() {
        assert_eq!(parse_size("8GiB").unwrap(), 8.0 * GIB);
        assert_eq!(parse_size("512M").unwrap(), 512.0 * MIB);
        assert_eq!(parse_size("1.5g").unwrap(), 1.5 * GIB);
        assert_eq!(parse_size("4096").unwrap(), 4096.0);
        for bad in ["", "lots", "8XB", "-1G", "0"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
    }
}

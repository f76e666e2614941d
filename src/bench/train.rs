//! `coldforge bench train`: one training step — forward of both images of every pair, contrastive loss,
//! backward, SGD — on random inputs, per architecture and input size. The command runs each
//! configuration in a process of its own (so the peak memory is its own) and collects their [`Step`]s.

use crate::Result;
use crate::train::arch::Arch;
use crate::train::backend::Compute;
use crate::train::spec::ModelSpec;
use serde::{Deserialize, Serialize};

/// One configuration's step, or why it could not run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Step {
    /// It ran.
    Measured {
        /// The architecture.
        arch: String,
        /// Input height and width.
        input: [usize; 2],
        /// Pairs per step.
        batch: usize,
        /// Steps timed.
        steps: usize,
        /// Median seconds per step.
        step_s: f64,
        /// Fastest step, seconds.
        min_step_s: f64,
        /// Pairs per second at the median.
        pairs_per_s: f64,
        /// Peak resident memory of the process (host memory, also on a GPU run), MiB.
        peak_rss_mib: Option<f64>,
        /// The step's peak as `train` estimates it before the first step, MiB.
        estimated_mib: f64,
        /// The backend.
        backend: String,
        /// The GPU as its backend names it; None on the CPU.
        gpu: Option<String>,
        /// What the GPU's memory pools held after the timed steps, MiB (the pools keep freed pages, so
        /// ≈ the steps' peak); None on the CPU.
        gpu_reserved_mib: Option<f64>,
    },
    /// It could not (e.g. an input too small for the network).
    Failed {
        /// The architecture.
        arch: String,
        /// The input, as given.
        input: String,
        /// Why.
        error: String,
    },
}

/// The settings of a whole `bench train`.
#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    /// Pairs per step.
    pub batch: usize,
    /// The adaptive pool before the head (`none` or HxW).
    pub pool: String,
    /// Timed steps per configuration.
    pub steps: usize,
    /// The backend (`--device`'s).
    pub backend: &'static str,
    /// Threads.
    pub threads: usize,
}

/// `bench train`'s report.
pub type Report = super::Report<Settings, Step>;

/// Times `steps` training steps (after one untimed) of `arch` at `h × w` with `batch` pairs of random
/// images and the head 500-500-5 after `pool` (bench/train_torch.py's network with 4 × 16), in this
/// process.
///
/// # Errors
/// An unknown architecture, an input the network cannot take, a step larger than the memory.
pub fn step(
    arch: &str,
    h: usize,
    w: usize,
    batch: usize,
    steps: usize,
    pool: Option<[usize; 2]>,
    device: Compute,
) -> Result<Step> {
    let spec = ModelSpec {
        arch: Arch::parse(arch)?,
        head: vec![500, 500, 5],
        input: [h, w],
        pool,
    };
    step_of(&spec, batch, steps, device)
}

/// Times `steps` training steps (after one untimed) of the network `spec` with `batch` pairs of random
/// images on `device` (what `coldforge experiment --budget` sizes its runs by, on the CPU).
///
/// # Errors
/// An invalid spec, a step larger than the memory (checked on the CPU only: a GPU's free memory is not
/// read), a device this build or machine does not have.
pub fn step_of(spec: &ModelSpec, batch: usize, steps: usize, device: Compute) -> Result<Step> {
    let t = crate::train::timing::time_step(spec, batch, steps, device)?;
    Ok(Step::Measured {
        arch: spec.arch.name().to_string(),
        input: spec.input,
        batch,
        steps: t.steps,
        step_s: t.step_s,
        min_step_s: t.min_step_s,
        pairs_per_s: batch as f64 / t.step_s,
        peak_rss_mib: super::peak_rss_mib(),
        estimated_mib: t.estimated_mib,
        backend: device.backend().to_string(),
        gpu: t.gpu,
        gpu_reserved_mib: t.gpu_reserved_mib,
    })
}

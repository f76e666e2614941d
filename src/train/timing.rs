//! One training step timed: forward of both images of every pair, contrastive loss, backward, SGD, on
//! random inputs. `coldforge bench train` reports it; `coldforge experiment --budget` sizes its runs by it.

use super::backend::Compute;
use super::spec::ModelSpec;
use super::trainer::Trainer;
use crate::Result;
use crate::loader::{Batch, InputSpec};

/// A timed training step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepTime {
    /// Steps timed (after one untimed).
    pub steps: usize,
    /// Median seconds per step.
    pub step_s: f64,
    /// Fastest step, seconds.
    pub min_step_s: f64,
    /// The step's peak as `train` estimates it before the first step, MiB.
    pub estimated_mib: f64,
    /// The GPU as its backend names it; None on the CPU.
    pub gpu: Option<String>,
    /// What the GPU's memory pools held after the timed steps, MiB; None on the CPU.
    pub gpu_reserved_mib: Option<f64>,
}

/// Times `steps` training steps (after one untimed) of the network `spec` with `batch` pairs of random
/// images on `device`.
///
/// # Errors
/// An invalid spec, a step larger than the memory (checked on the CPU only: a GPU's free memory is not
/// read), a device this build or machine does not have.
pub fn time_step(
    spec: &ModelSpec,
    batch: usize,
    steps: usize,
    device: Compute,
) -> Result<StepTime> {
    use rand::Rng as _;
    let ([h, w], arch) = (spec.input, spec.arch.name());
    // What `train` refuses, this refuses too, before allocating anything.
    let estimate = super::memory::check(spec, 2 * batch, batch, None, device)?;
    let mut trainer = Trainer::new(spec, 0.001, 0.9, 2.0, 1, device)?;
    let mut rng = crate::seed::rng(1);
    let mut pixels = || {
        (0..batch * 3 * h * w)
            .map(|_| rng.random::<f32>())
            .collect::<Vec<f32>>()
    };
    let data = Batch {
        a: crate::loader::Pixels::F32(pixels()),
        b: crate::loader::Pixels::F32(pixels()),
        labels: (0..batch).map(|i| (i % 2) as f32).collect(),
        len: batch,
        skipped: Vec::new(),
    };
    let input = InputSpec {
        h,
        w,
        imagenet: false,
        skip_bad: false,
    };
    // Each timed step ends when the device has finished it (a GPU's backward pass and update run
    // after the loss is read back), as bench/train_torch.py synchronises CUDA before its clock stops.
    let mut failed = None;
    let t = crate::timing::time(&format!("{arch} {input:?}"), steps, || {
        let loss = trainer.step(&data, input);
        if let Err(e) = trainer.sync() {
            failed.get_or_insert(e);
        }
        loss
    });
    if let Some(e) = failed {
        return Err(e);
    }
    Ok(StepTime {
        steps: t.runs,
        step_s: t.median_us * 1e-6,
        min_step_s: t.min_us * 1e-6,
        estimated_mib: estimate.mib(),
        gpu: super::backend::gpu_name(trainer.device()),
        gpu_reserved_mib: super::backend::gpu_reserved_bytes(trainer.device())
            .map(|b| b as f64 / f64::from(1 << 20)),
    })
}

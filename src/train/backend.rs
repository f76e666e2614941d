//! The one place the backend is chosen. Everything else uses [`Device`] values from here, so the
//! model code has no backend in it.
//!
//! Measured here (docs/performance.md, "train"): `flex` is the fastest CPU backend that builds
//! on this machine, 7–19× faster per step than `ndarray`; the default. `--features backend-ndarray`
//! selects ndarray instead, for comparison. The GPU backends are burn's own (cubecl's CUDA and wgpu
//! runtimes), each behind a cargo feature (`cuda`, `wgpu`), so the default build stays CPU-only.

use crate::{Error, Result};
use burn::prelude::Device;

/// Where a network's arithmetic runs (`--device`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compute {
    /// The CPU (burn's flex backend, or ndarray with `--features backend-ndarray`).
    #[default]
    Cpu,
    /// The first CUDA GPU (build with `--features cuda`).
    Cuda,
    /// The graphics adapter wgpu picks: a discrete GPU first, a software Vulkan driver where it is the
    /// only one (build with `--features wgpu`).
    Wgpu,
}

impl Compute {
    /// Every value, in the order `--device` lists them.
    pub const ALL: [Compute; 3] = [Compute::Cpu, Compute::Cuda, Compute::Wgpu];

    /// The `--device` value: `cpu`, `cuda` or `wgpu`.
    pub fn name(self) -> &'static str {
        match self {
            Compute::Cpu => "cpu",
            Compute::Cuda => "cuda",
            Compute::Wgpu => "wgpu",
        }
    }

    /// The backend's name, recorded in config.json and the benchmarks: `flex` (or `ndarray`), `cuda`,
    /// `wgpu`.
    pub fn backend(self) -> &'static str {
        match self {
            Compute::Cpu => NAME,
            Compute::Cuda => "cuda",
            Compute::Wgpu => "wgpu",
        }
    }

    /// Whether this build has the backend.
    pub fn is_built(self) -> bool {
        match self {
            Compute::Cpu => true,
            Compute::Cuda => cfg!(feature = "cuda"),
            Compute::Wgpu => cfg!(feature = "wgpu"),
        }
    }

    /// Nothing when this build has the backend (nothing is opened).
    ///
    /// # Errors
    /// A backend this build lacks, naming the cargo feature that adds it.
    pub fn require_built(self) -> Result<()> {
        if self.is_built() {
            return Ok(());
        }
        Err(Error::unsupported(
            None,
            format!(
                "⟨device⟩ {}: this coldforge was built without it; rebuild with `cargo build --release --features {}` (or use ⟨device⟩ cpu)",
                self.name(),
                self.name()
            ),
        ))
    }

    /// The device for inference (no autodiff).
    ///
    /// # Errors
    /// A backend this build does not have, or a machine without such a device — both said plainly,
    /// before any tensor is made (burn itself would panic on first use).
    pub fn inference(self) -> Result<Device> {
        self.require_built()?;
        match self {
            Compute::Cpu => Ok(inference()),
            Compute::Cuda => gpu::cuda(),
            Compute::Wgpu => gpu::wgpu(),
        }
    }

    /// The device for training (autodiff on the inference device).
    ///
    /// # Errors
    /// As [`Compute::inference`].
    pub fn training(self) -> Result<Device> {
        Ok(self.inference()?.autodiff())
    }
}

/// A GPU as its backend names it (`NVIDIA H100 80GB HBM3`, `llvmpipe (LLVM 15.0.6, 256 bits)`); None
/// for the CPU and in a build without a GPU backend.
pub fn gpu_name(device: &Device) -> Option<String> {
    #[cfg(any(feature = "cuda", feature = "wgpu"))]
    {
        device.identity().map(|i| i.name)
    }
    #[cfg(not(any(feature = "cuda", feature = "wgpu")))]
    {
        let _ = device;
        None
    }
}

/// Bytes a GPU's memory pools hold now. The pools keep freed pages for reuse, so after a few steps this
/// is the steps' high-water mark to within a page. None for the CPU (whose peak is the process's RSS).
pub fn gpu_reserved_bytes(device: &Device) -> Option<u64> {
    gpu_name(device)?;
    device.memory_pool_usage().map(|u| u.bytes_reserved)
}

/// The CPU backend's name, recorded in config.json and the benchmarks.
pub const NAME: &str = if cfg!(feature = "backend-ndarray") {
    "ndarray"
} else {
    "flex"
};

/// The CPU device for inference (no autodiff).
pub fn inference() -> Device {
    #[cfg(feature = "backend-ndarray")]
    // Deprecated by burn in favour of flex; kept only to measure the difference.
    #[allow(deprecated)]
    {
        Device::ndarray()
    }
    #[cfg(not(feature = "backend-ndarray"))]
    {
        Device::flex()
    }
}

/// The CPU device for training (autodiff on the inference backend).
pub fn training() -> Device {
    inference().autodiff()
}

/// The GPU devices, found before use: burn panics on the first tensor of a device that is not there.
mod gpu {
    use crate::{Error, Result};
    use burn::prelude::Device;

    /// The first CUDA device.
    #[cfg(feature = "cuda")]
    pub fn cuda() -> Result<Device> {
        // Loading the driver library panics inside cudarc when it is missing.
        let found = std::panic::catch_unwind(|| {
            burn::tensor::Device::enumerate(burn::tensor::DeviceType::Cuda).into_vec()
        });
        match found {
            Ok(devices) if !devices.is_empty() => Ok(Device::cuda(0)),
            _ => Err(Error::invalid(
                "⟨device⟩ cuda: no CUDA GPU found (is the NVIDIA driver installed and a GPU visible? `nvidia-smi` lists them)",
            )),
        }
    }

    #[cfg(not(feature = "cuda"))]
    pub fn cuda() -> Result<Device> {
        Err(Error::unsupported(None, "not built with CUDA"))
    }

    /// The adapter wgpu picks by default (a discrete GPU first); `CUBECL_WGPU_DEFAULT_DEVICE` overrides
    /// it (e.g. `Cpu` for a software Vulkan driver beside a GPU).
    #[cfg(feature = "wgpu")]
    pub fn wgpu() -> Result<Device> {
        let found = std::panic::catch_unwind(|| {
            burn::tensor::Device::enumerate(burn::tensor::DeviceType::Wgpu).into_vec()
        });
        match found {
            Ok(devices) if !devices.is_empty() => {
                Ok(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice))
            }
            _ => Err(Error::invalid(
                "⟨device⟩ wgpu: no graphics adapter found (install the GPU's Vulkan driver; for a software one, Debian's mesa-vulkan-drivers)",
            )),
        }
    }

    #[cfg(not(feature = "wgpu"))]
    pub fn wgpu() -> Result<Device> {
        Err(Error::unsupported(None, "not built with wgpu"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_device_is_the_cpu() {
        assert_eq!(Compute::default(), Compute::Cpu);
        assert_eq!(Compute::Cpu.backend(), NAME);
    }

    #[test]
    fn a_backend_not_built_is_refused_with_the_feature_to_build() {
        for c in Compute::ALL.into_iter().filter(|c| !c.is_built()) {
            let e = c.inference().unwrap_err().to_string();
            assert!(e.contains(&format!("--features {}", c.name())), "{e}");
        }
        assert!(Compute::Cpu.inference().is_ok());
    }
}

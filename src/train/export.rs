//! `coldforge export`: a trained branch for PyTorch. The weights go into a safetensors file in PyTorch's
//! conventions (a linear layer's weight `[out, in]`; batch norm's `weight`, `bias`, `running_mean`,
//! `running_var`), named after the branch's own modules (`backbone.seq.features.K.*`,
//! `backbone.dense.*`, `head.L.*`); beside it, `MODEL.json` (`schemas/export.schema.json`) describes the
//! architecture — the extractor's op sequence, the pool, the head, the input size and normalisation —
//! so that `coldforge.load_torch` (docs/python.md) rebuilds the same function in PyTorch.

use super::arch::Arch;
use super::config::Objective;
use super::model::Branch;
use super::rundir::RunDir;
use super::weights::load_model_into;
use crate::{Error, Result};
use burn::store::{BurnToPyTorchAdapter, ModuleSnapshot, SafetensorsStore};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One tensor of the exported file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TensorInfo {
    /// Its name.
    pub name: String,
    /// Its shape.
    pub shape: Vec<usize>,
}

/// The architecture file (`MODEL.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Architecture {
    /// Format tag ([`crate::formats::EXPORT`]).
    pub format: String,
    /// The architecture's name (`simple1`, …, `densenet`).
    pub arch: String,
    /// The sequential extractor's ops ([`Arch::export_ops`]); absent for DenseNet-121.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ops: Option<Vec<serde_json::Value>>,
    /// The network input, height and width.
    pub input: [usize; 2],
    /// The adaptive average pool between extractor and head (height, width cells); None: none.
    pub pool: Option<[usize; 2]>,
    /// The head's layer sizes (ReLU between them, none after the last).
    pub head: Vec<usize>,
    /// Whether inputs are normalised with ImageNet's mean and deviation (after scaling to [0, 1]).
    pub imagenet: bool,
    /// `siamese` (the head's output is the descriptor) or `classify` (one output per class).
    pub objective: Objective,
    /// For a classifier: the class of each output.
    pub classes: Vec<String>,
    /// The contrastive loss's margin the run trained with.
    pub margin: f64,
    /// The run folder it came from.
    pub run: PathBuf,
    /// The epoch whose weights these are (0: the initial weights); absent: the run's newest.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub epoch: Option<usize>,
    /// Every tensor of the safetensors file, in its order.
    pub tensors: Vec<TensorInfo>,
}

/// What an export wrote.
#[derive(Debug, Clone, Serialize)]
pub struct Exported {
    /// The safetensors file.
    pub model: PathBuf,
    /// The architecture file beside it.
    pub architecture_file: PathBuf,
    /// Its content.
    pub architecture: Architecture,
    /// Parameters in all (numbers, running statistics included).
    pub values: usize,
}

/// The architecture file of the safetensors file `model` (`x.safetensors` → `x.json`).
pub fn architecture_path(model: &Path) -> PathBuf {
    model.with_extension("json")
}

/// Exports the branch of `run` — its newest weights, or those of checkpoint `epoch` (0: the initial
/// weights) — to `out` (`*.safetensors`) and its architecture file.
///
/// # Errors
/// Not a run folder, no weights yet or no such checkpoint; `out` not ending in `.safetensors`; a write
/// failure.
pub fn export(run: &Path, epoch: Option<usize>, out: &Path) -> Result<Exported> {
    if out.extension().is_none_or(|e| e != "safetensors") {
        return Err(Error::invalid(format!(
            "⟨out⟩ {}: name the file NAME.safetensors (the architecture goes beside it as NAME.json)",
            out.display()
        )));
    }
    let dir = RunDir {
        dir: run.to_path_buf(),
    };
    let (config, branch) = match epoch {
        None => dir.load_trained(super::backend::Compute::Cpu)?,
        Some(e) => {
            let config = dir.read_config()?;
            let file = dir.checkpoint(e);
            if !file.exists() {
                return Err(Error::file_not_found(
                    &file,
                    format!(
                        "{} has no checkpoint of epoch {e} ({} is missing; checkpoints/ lists those kept)",
                        run.display(),
                        file.display()
                    ),
                ));
            }
            let mut branch = Branch::new(&config.model, &super::backend::inference())?;
            load_model_into(&mut branch, &file)?;
            (config, branch)
        }
    };
    let arch: Arch = config.model.arch;
    let file = crate::files::AtomicFile::create(out)?;
    let tmp = file.temp_path().to_path_buf();
    let mut store = SafetensorsStore::from_file(&tmp)
        .with_to_adapter(BurnToPyTorchAdapter)
        .skip_enum_variants(true)
        .overwrite(true)
        .metadata("format", crate::formats::EXPORT)
        .metadata("arch", arch.name());
    // On an error the temporary goes with `file`.
    branch.save_into(&mut store).map_err(|e| {
        Error::io(
            out,
            std::io::Error::other(format!("cannot write the weights: {e}")),
        )
    })?;
    let tensors = read_header(&tmp)?;
    file.commit()?;
    let values = tensors
        .iter()
        .map(|t| t.shape.iter().product::<usize>())
        .sum();
    let architecture = Architecture {
        format: crate::formats::EXPORT.into(),
        arch: arch.name().into(),
        ops: arch.export_ops(),
        input: config.model.input,
        pool: config.model.pool,
        head: config.model.head.clone(),
        imagenet: config.imagenet,
        objective: config.objective,
        classes: config.rooms.clone(),
        margin: config.margin,
        run: run.to_path_buf(),
        epoch,
        tensors,
    };
    let architecture_file = architecture_path(out);
    crate::files::write_json(&architecture_file, &architecture)?;
    Ok(Exported {
        model: out.to_path_buf(),
        architecture_file,
        architecture,
        values,
    })
}

/// The tensors a safetensors file holds (its header: 8 bytes of length, then JSON), in name order.
///
/// # Errors
/// An unreadable file or a header that is not safetensors'.
pub fn read_header(path: &Path) -> Result<Vec<TensorInfo>> {
    use std::io::Read as _;
    let bad = |m: &str| Error::format(path, None, format!("not a safetensors file: {m}"));
    // Only the header is read: the tensors may be hundreds of MB.
    let mut file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut len = [0u8; 8];
    file.read_exact(&mut len)
        .map_err(|_| bad("shorter than its header"))?;
    let len = usize::try_from(u64::from_le_bytes(len))
        .map_err(|_| bad("the header runs past the end"))?;
    let size = file.metadata().map_err(|e| Error::io(path, e))?.len();
    if len as u64 > size.saturating_sub(8) {
        return Err(bad("the header runs past the end"));
    }
    let mut header = vec![0u8; len];
    file.read_exact(&mut header)
        .map_err(|e| Error::io(path, e))?;
    let map: serde_json::Map<String, serde_json::Value> =
        serde_json::from_slice(&header).map_err(|e| bad(&e.to_string()))?;
    let mut tensors: Vec<TensorInfo> = map
        .into_iter()
        .filter(|(name, _)| name != "__metadata__")
        .map(|(name, v)| {
            let shape = v["shape"]
                .as_array()
                .map(|s| {
                    s.iter()
                        .filter_map(|d| d.as_u64().map(|d| d as usize))
                        .collect()
                })
                .ok_or_else(|| bad(&format!("tensor {name} has no shape")))?;
            Ok(TensorInfo { name, shape })
        })
        .collect::<Result<_>>()?;
    tensors.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(tensors)
}

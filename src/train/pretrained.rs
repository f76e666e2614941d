//! torchvision-layout feature weights (`features.*`: weights, biases, batch-norm statistics) from a
//! PyTorch `.pth` or a safetensors file, into a branch's extractor (burn-store's importers).
//! - AlexNet and the VGGs: torchvision numbers every layer of `features`, ReLU and pooling included
//!   (`features.N.weight`); the indices are mapped onto our parameterised layers in order.
//! - DenseNet-121: `features.conv0`, `norm0`, `denseblockB.denselayerL.{norm1,conv1,norm2,conv2}`,
//!   `transitionT.{norm,conv}`, `norm5` (older checkpoints write `norm.1`, `conv.2`: both are read), mapped
//!   onto our blocks and transitions, whose indices count from 0 where torchvision's count from 1.
//!
//! Batch-norm names map onto burn's (weight → gamma, bias → beta). The classifier (`classifier.*`) is not
//! used: the head is the paper's, trained from scratch.

use super::arch::Arch;
use super::model::Branch;
use crate::{Error, Result};
use burn::store::{ModuleSnapshot, PyTorchToBurnAdapter, PytorchStore, SafetensorsStore};
use std::path::Path;

/// Loads the feature weights of `file` into `model`; returns what was loaded.
///
/// # Errors
/// An architecture without torchvision features, an unreadable file, a missing or misshapen tensor
/// (naming it).
pub fn load(model: &mut Branch, arch: Arch, file: &Path) -> Result<String> {
    if !arch.has_torchvision_features() {
        return Err(Error::invalid(format!(
            "{} has no torchvision feature layout; pretrained weights load into alexnet, the vggs and densenet",
            arch.name()
        )));
    }
    if !file.is_file() {
        return Err(Error::file_not_found(
            file,
            format!("pretrained weights {}: no such file", file.display()),
        ));
    }
    let (remaps, only_features) = layout(arch);
    let is_safetensors = file.extension().is_some_and(|e| e == "safetensors");
    let result = if is_safetensors {
        let mut store = SafetensorsStore::from_file(file)
            .with_from_adapter(PyTorchToBurnAdapter)
            .with_regex(only_features)
            .skip_enum_variants(true)
            .map_indices_contiguous(true)
            .allow_partial(true);
        for (from, to) in remaps {
            store = store.with_key_remapping(from, *to);
        }
        model
            .load_from(&mut store)
            .map_err(|e| mismatch(file, arch, &format!("{e}")))?
    } else {
        let mut store = PytorchStore::from_file(file)
            .with_regex(only_features)
            .allow_partial(true);
        for (from, to) in remaps {
            store = store.with_key_remapping(from, *to);
        }
        model
            .load_from(&mut store)
            .map_err(|e| mismatch(file, arch, &format!("{e}")))?
    };
    if let Some(e) = result.errors.first() {
        return Err(bad(
            file,
            format!("{e:?} (is it the weights of {}?)", arch.name()),
        ));
    }
    let missing: Vec<&str> = result
        .missing
        .iter()
        .map(|(p, _)| p.as_str())
        .filter(|p| p.starts_with("backbone."))
        .collect();
    if !missing.is_empty() {
        return Err(bad(
            file,
            format!(
                "{} feature tensor(s) of {} are not in the file, e.g. {} (is it the weights of {}?)",
                missing.len(),
                arch.name(),
                missing[0],
                arch.name()
            ),
        ));
    }
    Ok(format!(
        "{} feature tensors of {} from {} ({} other tensors of the file not used)",
        result.applied.len(),
        arch.name(),
        file.display(),
        result.unused.len()
    ))
}

/// Renames from torchvision's keys to the branch's (applied in order), and the branch's paths that take
/// weights. Indices that torchvision leaves gaps in (ReLU and pooling layers) or counts from 1 are made
/// contiguous from 0 by the importer.
fn layout(arch: Arch) -> (&'static [(&'static str, &'static str)], &'static str) {
    if arch == Arch::Densenet {
        (
            &[
                (
                    r"^features\.denseblock(\d+)\.denselayer(\d+)\.(norm|conv)\.?(\d)\.",
                    "backbone.dense.blocks.$1.$2.$3$4.",
                ),
                (
                    r"^features\.transition(\d+)\.",
                    "backbone.dense.transitions.$1.",
                ),
                (r"^features\.", "backbone.dense."),
            ],
            r"^backbone\.dense\.",
        )
    } else {
        (
            &[(r"^features\.", "backbone.seq.features.")],
            r"^backbone\.seq\.features\.",
        )
    }
}

/// The importer's report, cut to its counts and first shape mismatches.
fn mismatch(file: &Path, arch: Arch, report: &str) -> Error {
    let lines: Vec<String> = report
        .split("\\n")
        .flat_map(|l| l.split('\n'))
        .map(|l| {
            l.trim_matches(|c: char| !c.is_ascii_alphanumeric() && c != ')' && c != '}')
                .to_string()
        })
        .filter(|l| {
            l.contains("Missing in source") || l.contains("Errors:") || l.contains("Shape mismatch")
        })
        .take(5)
        .collect();
    let what = if lines.is_empty() {
        report.to_string()
    } else {
        lines.join("; ")
    };
    bad(
        file,
        format!("these are not {} feature weights: {what}", arch.name()),
    )
}

fn bad(file: &Path, what: String) -> Error {
    Error::format(
        file,
        None,
        format!("cannot load pretrained weights: {what}"),
    )
}

//! A branch's weight files (burnpack): saved, loaded whole, or loaded but for the head's last layer
//! (another run's weights as a starting point, `--init`).

use super::model::Branch;
use crate::{Error, Result};
use burn::prelude::*;
use burn::store::{BurnpackStore, ModuleSnapshot};
use std::path::Path;

/// Saves a model's weights (burnpack).
///
/// # Errors
/// A write failure.
pub fn save_model(model: &Branch, path: &Path) -> Result<()> {
    let mut store = BurnpackStore::from_file(path)
        .overwrite(true)
        .auto_extension(false);
    // A GPU's weights are brought to the CPU first, after its queue has drained, rather than read
    // back one by one by the store while it writes: that hung wgpu on Mesa's software driver.
    let device = model.device();
    let on_cpu;
    let model = if device.clone().without_autodiff() == super::backend::inference() {
        model
    } else {
        device.sync().map_err(|e| {
            Error::format(
                path,
                None,
                format!("cannot read the weights off the {device:?}: {e:?}"),
            )
        })?;
        on_cpu = model.valid().to_device(&super::backend::inference());
        &on_cpu
    };
    model
        .save_into(&mut store)
        .map_err(|e| Error::format(path, None, format!("cannot save the model: {e:?}")))
}

/// Loads weights saved by [`save_model`] into a model of the same spec.
///
/// # Errors
/// A missing file or one for another model.
pub fn load_model_into(model: &mut Branch, path: &Path) -> Result<()> {
    if !path.exists() {
        return Err(Error::file_not_found(
            path,
            format!("{} does not exist", path.display()),
        ));
    }
    let mut store = BurnpackStore::from_file(path).auto_extension(false);
    model.load_from(&mut store).map(|_| ()).map_err(|e| {
        Error::format(
            path,
            None,
            format!("cannot load the weights (another architecture or head?): {e:?}"),
        )
    })
}

/// Loads [`save_model`]'s weights of `path` into `model`, all but the head's last layer.
pub(super) fn load_all_but_last_layer(model: &mut Branch, path: &Path) -> Result<String> {
    let last = model.head_len() - 1;
    // Everything but `head.{last}.*`: the regex crate has no look-ahead, so name what is kept.
    let kept = format!(
        "^(backbone\\.|head\\.({})\\.)",
        (0..last)
            .map(|i| i.to_string())
            .collect::<Vec<_>>()
            .join("|")
    );
    let mut store = BurnpackStore::from_file(path)
        .auto_extension(false)
        .with_regex(&kept)
        .allow_partial(true);
    let result = model.load_from(&mut store).map_err(|e| {
        Error::format(
            path,
            None,
            format!("cannot load the weights to start from: {e:?}"),
        )
    })?;
    if let Some(e) = result.errors.first() {
        return Err(Error::format(path, None, format!("{e:?}")));
    }
    let missing: Vec<&str> = result
        .missing
        .iter()
        .map(|(p, _)| p.as_str())
        .filter(|p| !p.starts_with(&format!("head.{last}.")))
        .collect();
    if let Some(first) = missing.first() {
        return Err(Error::format(
            path,
            None,
            format!("{} tensor(s) missing, e.g. {first}", missing.len()),
        ));
    }
    Ok(format!(
        "{} tensors (extractor and head layers 1–{last}) from {}; the last layer drawn afresh",
        result.applied.len(),
        path.display()
    ))
}

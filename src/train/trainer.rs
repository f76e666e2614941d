//! The model and its optimizer, and one training step: both images forward, the contrastive (or
//! cross-entropy) loss, backward, SGD with momentum.

use super::backend::Compute;
use super::config::Objective;
use super::loss::contrastive;
use super::model::Branch;
use super::spec::ModelSpec;
use super::weights::{load_all_but_last_layer, load_model_into, save_model};
use crate::loader::{Batch, InputSpec};
use crate::{Error, Result};
use burn::nn::loss::CrossEntropyLossConfig;
use burn::optim::{GradientsParams, ModuleOptimizer, SgdConfig, momentum::MomentumConfig};
use burn::prelude::*;
use std::path::Path;

/// The model and its optimizer, and one training step.
pub struct Trainer {
    model: Option<Branch>,
    optim: ModuleOptimizer,
    device: Device,
    lr: f64,
    margin: f64,
    objective: Objective,
}

impl Trainer {
    /// A fresh model (weights drawn from `seed`) and its SGD optimizer, training on `compute`.
    ///
    /// # Errors
    /// An invalid model spec, a device this build or machine does not have.
    pub fn new(
        spec: &ModelSpec,
        lr: f64,
        momentum: f64,
        margin: f64,
        seed: u64,
        compute: Compute,
    ) -> Result<Trainer> {
        let device = compute.training()?;
        // The weights are drawn on the CPU whatever the device, so a seed gives the same starting
        // weights everywhere (a GPU's generator draws other numbers); then they move to the device.
        let cpu = super::backend::training();
        cpu.seed(seed);
        device.seed(seed);
        let model = Branch::new(spec, &cpu)?.drawn();
        let model = if compute == Compute::Cpu {
            model
        } else {
            model.fork(&device)
        };
        let optim = SgdConfig::new()
            .with_momentum(Some(
                MomentumConfig::new()
                    .with_momentum(momentum)
                    .with_dampening(0.0),
            ))
            .init();
        Ok(Trainer {
            model: Some(model),
            optim,
            device,
            lr,
            margin,
            objective: Objective::Siamese,
        })
    }

    /// The same trainer for `objective` (a classifier's batches hold one image each, labelled by room).
    pub fn with_objective(mut self, objective: Objective) -> Trainer {
        self.objective = objective;
        self
    }

    /// The model.
    pub fn model(&self) -> &Branch {
        self.model
            .as_ref()
            .expect("the model is present between steps")
    }

    /// Sets the learning rate of the next steps.
    pub fn set_lr(&mut self, lr: f64) {
        self.lr = lr;
    }

    /// One step on a batch; returns the batch's mean loss.
    pub fn step(&mut self, batch: &Batch, input: InputSpec) -> f32 {
        let shape = [batch.len, 3, input.h, input.w];
        let floats = |pixels: Option<&[f32]>| {
            pixels
                .expect("the trainer's loader makes float batches")
                .to_vec()
        };
        let per = input.per_image();
        let a = Tensor::<4>::from_data(
            TensorData::new(floats(batch.a_f32(per)), shape),
            &self.device,
        );
        if self.objective == Objective::Classify {
            let rooms: Vec<i64> = batch.labels.iter().map(|&l| l as i64).collect();
            let targets =
                Tensor::<1, Int>::from_data(TensorData::new(rooms, [batch.len]), &self.device);
            let model = self
                .model
                .take()
                .expect("the model is present between steps");
            let loss = CrossEntropyLossConfig::new()
                .init(&self.device)
                .forward(model.forward(a), targets);
            let value = loss.clone().into_scalar::<f32>();
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            self.model = Some(self.optim.step(self.lr, model, grads));
            return value;
        }
        let b = Tensor::<4>::from_data(
            TensorData::new(floats(batch.b_f32(per)), shape),
            &self.device,
        );
        let y = Tensor::<1>::from_data(
            TensorData::new(batch.labels.clone(), [batch.len]),
            &self.device,
        );
        let model = self
            .model
            .take()
            .expect("the model is present between steps");
        let (da, db) = model.forward_pair(a, b);
        let loss = contrastive(da, db, y, self.margin);
        let value = loss.clone().into_scalar::<f32>();
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        self.model = Some(self.optim.step(self.lr, model, grads));
        value
    }

    /// The device the steps run on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Waits until the device has finished every operation queued so far. A GPU runs a step's backward
    /// pass and weight update after `step` has returned (only the loss is read back); a timing that
    /// stops at `step` would leave them out. On the CPU the work is done when `step` returns.
    ///
    /// # Errors
    /// An operation the device failed to execute.
    pub fn sync(&self) -> Result<()> {
        self.device
            .sync()
            .map_err(|e| Error::invalid(format!("the {:?} device failed: {e:?}", self.device)))
    }

    /// Saves the weights and the optimizer state.
    ///
    /// # Errors
    /// A write failure.
    pub fn save(&self, model: &Path, optim: &Path) -> Result<()> {
        save_model(self.model(), model)?;
        let bytes = in_name_order(self.optim.to_record(), optim)?;
        crate::files::write_atomic(optim, &bytes)
    }

    /// Loads weights and optimizer state saved by [`Trainer::save`].
    ///
    /// # Errors
    /// A missing or mismatched file.
    pub fn load(&mut self, model: &Path, optim: &Path) -> Result<()> {
        let mut m = self
            .model
            .take()
            .expect("the model is present between steps");
        let loaded = load_model_into(&mut m, model);
        self.model = Some(m);
        loaded?;
        let record = burn::optim::OptimizerRecord::load(optim).map_err(|e| {
            Error::format(
                optim,
                None,
                format!("cannot read the optimizer state: {e:?}"),
            )
        })?;
        let optim = std::mem::replace(&mut self.optim, SgdConfig::new().init());
        self.optim = optim.load_record(record);
        Ok(())
    }

    /// Loads torchvision-layout feature weights into the model (see [`super::pretrained`]).
    ///
    /// # Errors
    /// As [`super::pretrained::load`].
    pub fn load_pretrained(&mut self, arch: super::arch::Arch, file: &Path) -> Result<String> {
        let mut m = self
            .model
            .take()
            .expect("the model is present between steps");
        let r = super::pretrained::load(&mut m, arch, file);
        self.model = Some(m);
        r
    }

    /// Loads another run's weights (`model.bpk`) into the model: the extractor and every head layer but
    /// the last, which keeps its fresh weights; returns what was loaded.
    ///
    /// # Errors
    /// A missing file or one whose tensors do not fit (naming the file).
    pub fn load_init(&mut self, weights: &Path) -> Result<String> {
        let mut m = self
            .model
            .take()
            .expect("the model is present between steps");
        let r = load_all_but_last_layer(&mut m, weights);
        self.model = Some(m);
        r
    }

    /// The model without autodiff, for descriptors.
    pub fn inference_model(&self) -> Branch {
        self.model().valid()
    }
}

/// The optimizer state's burnpack bytes with its tensors in name order. burn-optim lists them in its
/// hash map's order, which changes from one process to the next; in name order the same run gives the
/// same bytes (the reader finds tensors by name, so the order means nothing else).
fn in_name_order(record: burn::optim::OptimizerRecord, path: &Path) -> Result<Vec<u8>> {
    let cannot =
        |e: String| Error::format(path, None, format!("cannot save the optimizer state: {e}"));
    let bytes = record.into_bytes().map_err(|e| cannot(format!("{e:?}")))?;
    let reader = burn_pack::Reader::from_bytes(bytes).map_err(|e| cannot(e.to_string()))?;
    let (scalars, metadata) = (reader.scalars().clone(), reader.metadata().clone());
    let mut tensors = reader
        .into_tensors()
        .and_then(|all| {
            all.into_iter()
                .map(burn_pack::Tensor::into_parts)
                .collect::<std::result::Result<Vec<_>, _>>()
        })
        .map_err(|e| cannot(e.to_string()))?;
    tensors.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(pack(tensors, &scalars, &metadata)
        .map_err(|e| cannot(e.to_string()))?
        .to_vec())
}

/// A burnpack tensor's parts: name, element type, shape, parameter id, bytes.
type TensorParts = (
    String,
    burn_pack::DType,
    burn_pack::Shape,
    Option<u64>,
    burn_pack::Bytes,
);

/// Burnpack bytes of `tensors`, laid out in their order, with `scalars` and `metadata`.
fn pack(
    tensors: Vec<TensorParts>,
    scalars: &std::collections::BTreeMap<String, burn_pack::Scalar>,
    metadata: &std::collections::BTreeMap<String, String>,
) -> std::result::Result<burn_pack::Bytes, burn_pack::Error> {
    let tensors = tensors
        .into_iter()
        .map(|(name, dtype, shape, id, bytes)| {
            burn_pack::Tensor::new(name, dtype, shape, id, bytes)
        })
        .collect();
    let mut writer = burn_pack::Writer::new(tensors);
    for (key, value) in scalars {
        writer = writer.with_scalar(key, *value);
    }
    for (key, value) in metadata {
        writer = writer.with_metadata(key, value);
    }
    writer.into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::arch::Arch;

    fn spec(head: &[usize]) -> ModelSpec {
        ModelSpec {
            arch: Arch::Simple1,
            head: head.to_vec(),
            input: [8, 32],
            pool: Some([2, 4]),
        }
    }

    fn to_vec(t: Tensor<2>) -> Vec<f32> {
        t.into_data().try_to_vec().unwrap()
    }

    #[test]
    fn an_init_run_gives_its_extractor_and_head_but_the_last_layer() {
        let dir = tempfile::tempdir().unwrap();
        let weights = dir.path().join("model.bpk");
        // A "classifier" with 3 outputs, and a fresh Siamese branch of another seed with 5.
        let from = Trainer::new(&spec(&[6, 3]), 0.01, 0.9, 1.0, 7, Compute::Cpu).unwrap();
        save_model(from.model(), &weights).unwrap();
        let mut to = Trainer::new(&spec(&[6, 5]), 0.01, 0.9, 1.0, 8, Compute::Cpu).unwrap();
        let device = super::super::backend::inference();
        let x = Tensor::<4>::from_data(
            TensorData::new(
                (0..2 * 3 * 8 * 32)
                    .map(|i| (i % 17) as f32 / 17.0)
                    .collect::<Vec<f32>>(),
                [2, 3, 8, 32],
            ),
            &device,
        );
        let before = to_vec(to.inference_model().penultimate(x.clone()));
        let fresh_last = to_vec(to.inference_model().forward(x.clone()));
        let report = to.load_init(&weights).unwrap();
        assert!(report.contains("the last layer drawn afresh"), "{report}");
        let want = to_vec(from.inference_model().penultimate(x.clone()));
        let got = to_vec(to.inference_model().penultimate(x.clone()));
        assert_eq!(
            got, want,
            "the extractor and the first head layer are the init run's"
        );
        assert_ne!(
            before, want,
            "the seeds differ, so the check is not vacuous"
        );
        // The last layer kept its fresh weights: the output differs from before only through the
        // layers below it, so it is not the old output either.
        let out = to_vec(to.inference_model().forward(x));
        assert_eq!(out.len(), 2 * 5);
        assert_ne!(out, fresh_last);
        // Weights of another extractor are refused, naming the file.
        let other = ModelSpec {
            arch: Arch::Simple2,
            ..spec(&[6, 3])
        };
        let simple2 = Trainer::new(&other, 0.01, 0.9, 1.0, 7, Compute::Cpu).unwrap();
        let wrong = dir.path().join("simple2.bpk");
        save_model(simple2.model(), &wrong).unwrap();
        let e = to.load_init(&wrong).unwrap_err().to_string();
        assert!(e.contains("simple2.bpk"), "{e}");
    }

    #[test]
    fn an_optimizer_state_is_saved_in_name_order_whatever_order_it_is_held_in() {
        let n = 2;
        let pixels = |k: usize| -> Vec<f32> {
            (0..n * 3 * 8 * 32)
                .map(|i| ((i * k) % 13) as f32 / 13.0)
                .collect()
        };
        let batch = Batch {
            a: crate::loader::Pixels::F32(pixels(3)),
            b: crate::loader::Pixels::F32(pixels(5)),
            labels: vec![0.0, 1.0],
            len: n,
            skipped: Vec::new(),
        };
        let input = InputSpec {
            h: 8,
            w: 32,
            imagenet: false,
            skip_bad: false,
        };
        let mut t = Trainer::new(&spec(&[6, 3]), 0.01, 0.9, 1.0, 7, Compute::Cpu).unwrap();
        t.step(&batch, input);
        // The same state laid out in two orders, as burn-optim's hash map may hold it.
        let bytes = t.optim.to_record().into_bytes().unwrap();
        let reader = burn_pack::Reader::from_bytes(bytes).unwrap();
        let scalars = reader.scalars().clone();
        let metadata = reader.metadata().clone();
        let parts: Vec<_> = reader
            .into_tensors()
            .unwrap()
            .into_iter()
            .map(|t| t.into_parts().unwrap())
            .collect();
        assert!(parts.len() > 2, "momentum for every parameter");
        let laid_out = |reverse: bool| {
            let mut parts = parts.clone();
            if reverse {
                parts.reverse();
            }
            pack(parts, &scalars, &metadata).unwrap()
        };
        let (forward, backward) = (laid_out(false), laid_out(true));
        assert_ne!(forward[..], backward[..], "the two layouts differ");
        let saved = |bytes| {
            let record = burn::optim::OptimizerRecord::from_bytes(bytes).unwrap();
            in_name_order(record, Path::new("optim.bpk")).unwrap()
        };
        assert_eq!(saved(forward), saved(backward));
    }
}

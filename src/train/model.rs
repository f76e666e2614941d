//! The Siamese branch: a feature extractor of the paper's table (Simple 1/2, AlexNet, VGG11–19 with and
//! without batch norm, DenseNet-121), optionally an adaptive average pool (`--pool HxW`; the paper
//! flattens the last convolutional layer as it is, `--pool none`), and a flattening head of fully
//! connected layers with ReLU between. Both images of a pair go through the same
//! module, so the branches share their weights by construction.

use super::arch::{Arch, Op, densenet};
use super::spec::ModelSpec;
use crate::Result;
use burn::module::{ModuleMapper, ModuleVisitor, Param, ParamId, RunningState};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::relu;
use burn::tensor::module::{adaptive_avg_pool2d, avg_pool2d, max_pool2d};
use burn::tensor::ops::{AvgPoolOptions, MaxPoolOptions};

/// burn draws parameter ids at random, and they are written into model and optimizer files: numbering
/// them in construction order makes the same run give the same bytes. Parameters count from 0; the batch
/// norms' running statistics (which a mapper cannot renumber) from `RUNNING_IDS`, as they are made.
struct NumberParams(u64);

impl ModuleMapper for NumberParams {
    fn map_float<const D: usize>(&mut self, mut param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        param.id = ParamId::from(self.0);
        self.0 += 1;
        param
    }
}

const RUNNING_IDS: u64 = 1 << 32;

/// A batch norm whose running mean and variance have the ids `*next` and `*next + 1`.
fn batch_norm(channels: usize, device: &Device, next: &mut u64) -> BatchNorm {
    let mut bn = BatchNormConfig::new(channels).init(device);
    bn.running_mean = RunningState::with_id(ParamId::from(*next), bn.running_mean.value());
    bn.running_var = RunningState::with_id(ParamId::from(*next + 1), bn.running_var.value());
    *next += 2;
    bn
}

/// A layer with parameters, in torchvision's order (so `features.N` weights map onto it).
#[derive(Module, Debug)]
pub enum Layer {
    /// A convolution.
    Conv(Conv2d),
    /// A batch norm.
    Norm(BatchNorm),
}

/// The sequential extractors: the parameterised layers and the op list that interleaves them with ReLU
/// and pooling.
#[derive(Module, Debug)]
pub struct Sequential {
    /// The convolutions and norms, in order.
    pub features: Vec<Layer>,
    #[module(skip)]
    ops: Vec<Op>,
}

impl Sequential {
    fn new(arch: Arch, device: &Device, ids: &mut u64) -> Sequential {
        let ops = arch.ops();
        let mut channels = 3;
        let mut features = Vec::new();
        for op in &ops {
            match *op {
                Op::Conv { out, k, s, p } => {
                    features.push(Layer::Conv(
                        Conv2dConfig::new([channels, out], [k, k])
                            .with_stride([s, s])
                            .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
                            .init(device),
                    ));
                    channels = out;
                }
                Op::Norm => features.push(Layer::Norm(batch_norm(channels, device, ids))),
                Op::Relu | Op::MaxPool { .. } => {}
            }
        }
        Sequential { features, ops }
    }

    fn forward(&self, mut x: Tensor<4>) -> Tensor<4> {
        let mut layers = self.features.iter();
        for op in &self.ops {
            x = match *op {
                Op::Conv { .. } | Op::Norm => {
                    match layers.next().expect("one layer per conv and norm") {
                        Layer::Conv(c) => c.forward(x),
                        Layer::Norm(n) => n.forward(x),
                    }
                }
                Op::Relu => relu(x),
                Op::MaxPool { k, s } => {
                    max_pool2d(x, MaxPoolOptions::new([k, k]).with_stride([s, s]))
                }
            };
        }
        x
    }
}

/// One DenseNet layer: BN-ReLU-conv 1×1 (4 × growth) then BN-ReLU-conv 3×3 (growth), concatenated.
#[derive(Module, Debug)]
pub struct DenseLayer {
    norm1: BatchNorm,
    conv1: Conv2d,
    norm2: BatchNorm,
    conv2: Conv2d,
}

/// A transition: BN-ReLU-conv 1×1 halving the channels, then a 2 × 2 average pool.
#[derive(Module, Debug)]
pub struct Transition {
    norm: BatchNorm,
    conv: Conv2d,
}

/// DenseNet-121's features (torchvision's layout).
#[derive(Module, Debug)]
pub struct DenseNet {
    conv0: Conv2d,
    norm0: BatchNorm,
    blocks: Vec<Vec<DenseLayer>>,
    transitions: Vec<Transition>,
    norm5: BatchNorm,
}

impl DenseNet {
    fn new(device: &Device, ids: &mut u64) -> DenseNet {
        let conv = |i: usize, o: usize, k: usize, p: usize| {
            Conv2dConfig::new([i, o], [k, k])
                .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
                .with_bias(false)
                .init(device)
        };
        let mut bn = |c| batch_norm(c, device, ids);
        let stem = densenet::STEM_CONV;
        let mut channels = densenet::STEM_CHANNELS;
        let (g, wide) = (densenet::GROWTH, densenet::BOTTLENECK * densenet::GROWTH);
        let (mut blocks, mut transitions) = (Vec::new(), Vec::new());
        for (b, &n) in densenet::BLOCKS.iter().enumerate() {
            let mut layers = Vec::new();
            for _ in 0..n {
                layers.push(DenseLayer {
                    norm1: bn(channels),
                    conv1: conv(channels, wide, 1, 0),
                    norm2: bn(wide),
                    conv2: conv(wide, g, 3, 1),
                });
                channels += g;
            }
            blocks.push(layers);
            if b + 1 < densenet::BLOCKS.len() {
                transitions.push(Transition {
                    norm: bn(channels),
                    conv: conv(channels, channels / 2, 1, 0),
                });
                channels /= 2;
            }
        }
        DenseNet {
            conv0: Conv2dConfig::new([3, densenet::STEM_CHANNELS], [stem.k, stem.k])
                .with_stride([stem.s, stem.s])
                .with_padding(PaddingConfig2d::Explicit(stem.p, stem.p, stem.p, stem.p))
                .with_bias(false)
                .init(device),
            norm0: bn(densenet::STEM_CHANNELS),
            blocks,
            transitions,
            norm5: bn(channels),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let x = relu(self.norm0.forward(self.conv0.forward(x)));
        let pool = densenet::STEM_POOL;
        let mut x = max_pool2d(
            x,
            MaxPoolOptions::new([pool.k, pool.k])
                .with_stride([pool.s, pool.s])
                .with_padding([pool.p, pool.p]),
        );
        for (b, layers) in self.blocks.iter().enumerate() {
            for l in layers {
                let y = l.conv1.forward(relu(l.norm1.forward(x.clone())));
                let y = l.conv2.forward(relu(l.norm2.forward(y)));
                x = Tensor::cat(vec![x, y], 1);
            }
            if let Some(t) = self.transitions.get(b) {
                let y = t.conv.forward(relu(t.norm.forward(x)));
                let t = densenet::TRANSITION_POOL;
                x = avg_pool2d(y, AvgPoolOptions::new([t.k, t.k]).with_stride([t.s, t.s]));
            }
        }
        // torchvision ends the features with norm5; its classifier applies the ReLU.
        relu(self.norm5.forward(x))
    }
}

/// The feature extractor: one of the two kinds.
#[derive(Module, Debug)]
pub struct Backbone {
    seq: Option<Sequential>,
    dense: Option<DenseNet>,
}

impl Backbone {
    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        match (&self.seq, &self.dense) {
            (Some(s), _) => s.forward(x),
            (None, Some(d)) => d.forward(x),
            (None, None) => unreachable!("a backbone has one extractor"),
        }
    }
}

/// One branch of the Siamese network (both images go through it).
#[derive(Module, Debug)]
pub struct Branch {
    backbone: Backbone,
    #[module(skip)]
    pool: Option<[usize; 2]>,
    head: Vec<Linear>,
}

impl Branch {
    /// The device its weights are on (a branch is never split across devices).
    pub fn device(&self) -> Device {
        self.devices()
            .into_iter()
            .next()
            .unwrap_or_else(super::backend::inference)
    }

    /// The branch with every weight drawn now. burn draws a parameter's starting values lazily, on the
    /// device where it is first used; drawing them here, on the device the branch was made on, lets a
    /// branch made on the CPU start from the same numbers wherever it is then moved.
    pub fn drawn(self) -> Branch {
        struct Draw;
        impl ModuleVisitor for Draw {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                let _ = param.val();
            }
        }
        self.visit(&mut Draw);
        self
    }

    /// A freshly initialised branch.
    ///
    /// # Errors
    /// An invalid spec.
    pub fn new(spec: &ModelSpec, device: &Device) -> Result<Branch> {
        spec.validate()?;
        let mut running_ids = RUNNING_IDS;
        let backbone = if spec.arch == Arch::Densenet {
            Backbone {
                seq: None,
                dense: Some(DenseNet::new(device, &mut running_ids)),
            }
        } else {
            Backbone {
                seq: Some(Sequential::new(spec.arch, device, &mut running_ids)),
                dense: None,
            }
        };
        let mut inputs = spec.flattened()?;
        let mut head = Vec::new();
        for &n in &spec.head {
            head.push(LinearConfig::new(inputs, n).init(device));
            inputs = n;
        }
        let branch = Branch {
            backbone,
            pool: spec.pool,
            head,
        };
        Ok(branch.map(&mut NumberParams(0)))
    }

    /// The number of head layers.
    pub fn head_len(&self) -> usize {
        self.head.len()
    }

    /// The activations of the head's penultimate layer (after its ReLU), `[batch, head[len − 2]]`: a room
    /// classifier's descriptor (AlexNet's fc7 with the 4096-4096-rooms head).
    ///
    /// # Panics
    /// A head of one layer (a spec with a classifier head always has two or more).
    pub fn penultimate(&self, images: Tensor<4>) -> Tensor<2> {
        assert!(
            self.head.len() >= 2,
            "a penultimate layer needs a head of two layers or more"
        );
        let mut x = self.features(images);
        for fc in &self.head[..self.head.len() - 1] {
            x = relu(fc.forward(x));
        }
        x
    }

    /// The extractor's output, pooled when the spec says so, flattened: `[batch, flattened]`.
    fn features(&self, images: Tensor<4>) -> Tensor<2> {
        let x = self.backbone.forward(images);
        let x = match self.pool {
            Some(cells) => adaptive_avg_pool2d(x, cells),
            None => x,
        };
        x.flatten(1, 3)
    }

    /// Descriptors `[batch, descriptor]` of images `[batch, 3, h, w]`.
    pub fn forward(&self, images: Tensor<4>) -> Tensor<2> {
        let mut x = self.features(images);
        let last = self.head.len() - 1;
        for (i, fc) in self.head.iter().enumerate() {
            x = fc.forward(x);
            if i < last {
                x = relu(x);
            }
        }
        x
    }

    /// Descriptors of both images of each pair, through the same weights in one batch.
    pub fn forward_pair(&self, a: Tensor<4>, b: Tensor<4>) -> (Tensor<2>, Tensor<2>) {
        let n = a.dims()[0];
        let both = self.forward(Tensor::cat(vec![a, b], 0));
        let d = both.dims()[1];
        (
            both.clone().slice([0..n, 0..d]),
            both.slice([n..2 * n, 0..d]),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::spec::LEGACY_POOL;

    struct Ids(Vec<u64>);
    impl burn::module::ModuleVisitor for Ids {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            self.0.push(param.id.val());
        }
    }

    #[test]
    fn parameter_ids_are_numbered_not_drawn() {
        let device = crate::train::backend::inference();
        for arch in [Arch::Simple1, Arch::Vgg11Bn, Arch::Densenet] {
            let spec = ModelSpec {
                arch,
                head: vec![8, 5],
                input: [64, 256],
                pool: None,
            };
            let ids = |b: Branch| {
                let mut v = Ids(Vec::new());
                b.visit(&mut v);
                v.0
            };
            let (a, b) = (
                ids(Branch::new(&spec, &device).unwrap()),
                ids(Branch::new(&spec, &device).unwrap()),
            );
            assert_eq!(a, b, "{arch:?}");
            let mut unique = a.clone();
            unique.sort();
            unique.dedup();
            assert_eq!(unique.len(), a.len(), "{arch:?}: ids are unique");
        }
    }

    #[test]
    fn every_architecture_and_head_gives_a_descriptor_of_the_heads_size() {
        let device = crate::train::backend::inference();
        // The smallest inputs each extractor survives keep this quick; DenseNet and AlexNet need more.
        for arch in Arch::ALL {
            let input = match arch {
                Arch::Simple1 | Arch::Simple2 => [8, 32],
                Arch::Alexnet => [64, 64],
                _ => [32, 32],
            };
            for (head, pool) in [
                (vec![500, 500, 5], None),
                (vec![500, 500, 5], Some(LEGACY_POOL)),
                (vec![500, 100, 10], None),
                (vec![1000, 1000, 10], Some([2, 3])),
                (vec![4096, 4096, 1000], None),
            ] {
                let spec = ModelSpec {
                    arch,
                    head: head.clone(),
                    input,
                    pool,
                };
                let model = Branch::new(&spec, &device).unwrap();
                let x = Tensor::<4>::zeros([2, 3, input[0], input[1]], &device);
                assert_eq!(
                    model.forward(x).dims(),
                    [2, *head.last().unwrap()],
                    "{arch:?} {head:?} {pool:?}"
                );
            }
        }
    }

    #[test]
    fn the_two_branches_share_weights() {
        let device = crate::train::backend::inference();
        let spec = ModelSpec {
            arch: Arch::Simple1,
            head: vec![8, 4],
            input: [8, 32],
            pool: None,
        };
        let model = Branch::new(&spec, &device).unwrap();
        let x = Tensor::<4>::random([3, 3, 8, 32], burn::tensor::Distribution::Default, &device);
        let (a, b) = model.forward_pair(x.clone(), x.clone());
        let (a, b, c): (Vec<f32>, Vec<f32>, Vec<f32>) = (
            a.into_data().try_to_vec().unwrap(),
            b.into_data().try_to_vec().unwrap(),
            model.forward(x).into_data().try_to_vec().unwrap(),
        );
        assert_eq!(a, b);
        for (u, v) in a.iter().zip(&c) {
            assert!((u - v).abs() < 1e-5);
        }
    }
}

//! The Siamese branch: a feature extractor of the paper's table (Simple 1/2, AlexNet, VGG11–19 with and
//! without batch norm, DenseNet-121), optionally an adaptive average pool (`--pool HxW`; the paper
//! flattens the last convolutional layer as it is, `--pool none`), and a flattening head of fully
//! connected layers with ReLU between. Both images of a pair go through the same
//! module, so the branches share their weights by construction.

use crate::{Error, Result};
use burn::module::{ModuleMapper, ModuleVisitor, Param, ParamId, RunningState};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::relu;
use burn::tensor::module::{adaptive_avg_pool2d, avg_pool2d, max_pool2d};
use burn::tensor::ops::{AvgPoolOptions, MaxPoolOptions};
use serde::{Deserialize, Serialize};

/// The adaptive pool of run folders written before `--pool` existed (their config.json has no `pool`).
pub const LEGACY_POOL: [usize; 2] = [4, 16];

fn legacy_pool() -> Option<[usize; 2]> {
    Some(LEGACY_POOL)
}

/// A feature extractor of the paper's table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Arch {
    /// Three 3 × 3 convolutions with 3, 8 and 16 channels, then a max pool.
    Simple1,
    /// Three 3 × 3 convolutions with 3, 16 and 32 channels, then a max pool.
    Simple2,
    /// torchvision's AlexNet features.
    Alexnet,
    /// VGG configuration A.
    Vgg11,
    /// VGG configuration B.
    Vgg13,
    /// VGG configuration D.
    Vgg16,
    /// VGG configuration E.
    Vgg19,
    /// VGG11 with batch norm after each convolution.
    Vgg11Bn,
    /// VGG13 with batch norm.
    Vgg13Bn,
    /// VGG16 with batch norm.
    Vgg16Bn,
    /// VGG19 with batch norm.
    Vgg19Bn,
    /// DenseNet-121 features (blocks of 6, 12, 24, 16 layers, growth 32): the paper's "DenseNet".
    Densenet,
}

impl Arch {
    /// Every architecture, in the paper's order.
    pub const ALL: [Arch; 12] = [
        Arch::Simple1,
        Arch::Simple2,
        Arch::Alexnet,
        Arch::Vgg11,
        Arch::Vgg13,
        Arch::Vgg16,
        Arch::Vgg19,
        Arch::Vgg11Bn,
        Arch::Vgg13Bn,
        Arch::Vgg16Bn,
        Arch::Vgg19Bn,
        Arch::Densenet,
    ];

    /// The name on the command line and in config.json.
    pub fn name(self) -> &'static str {
        match self {
            Arch::Simple1 => "simple1",
            Arch::Simple2 => "simple2",
            Arch::Alexnet => "alexnet",
            Arch::Vgg11 => "vgg11",
            Arch::Vgg13 => "vgg13",
            Arch::Vgg16 => "vgg16",
            Arch::Vgg19 => "vgg19",
            Arch::Vgg11Bn => "vgg11_bn",
            Arch::Vgg13Bn => "vgg13_bn",
            Arch::Vgg16Bn => "vgg16_bn",
            Arch::Vgg19Bn => "vgg19_bn",
            Arch::Densenet => "densenet",
        }
    }

    /// Parses a name of [`Arch::name`].
    ///
    /// # Errors
    /// An unknown name (listing the known ones).
    pub fn parse(text: &str) -> Result<Arch> {
        Arch::ALL
            .into_iter()
            .find(|a| a.name() == text)
            .ok_or_else(|| {
                Error::invalid(format!(
                    "unknown architecture `{text}` (known: {})",
                    Arch::ALL.map(Arch::name).join(", ")
                ))
            })
    }

    /// Channels of the feature map the pool sees.
    pub fn channels(self) -> usize {
        match self {
            Arch::Simple1 => 16,
            Arch::Simple2 => 32,
            Arch::Alexnet => 256,
            Arch::Densenet => 1024,
            _ => 512,
        }
    }

    /// Whether torchvision-layout feature weights (`features.*`) can be loaded into it: AlexNet, the VGGs
    /// and DenseNet-121 (the simple networks are the paper's own).
    pub fn has_torchvision_features(self) -> bool {
        !matches!(self, Arch::Simple1 | Arch::Simple2)
    }

    /// The extractor as an exported model's architecture file gives it (docs/python.md): for the
    /// sequential architectures their op sequence — `conv` (out, k, s, p; with a bias), `norm` (batch
    /// norm), `relu`, `maxpool` (k, s) — with parameters numbered in order; None for DenseNet-121, which
    /// the file names instead.
    pub fn export_ops(self) -> Option<Vec<serde_json::Value>> {
        if self == Arch::Densenet {
            return None;
        }
        let ops = self.ops().into_iter().map(|op| match op {
            Op::Conv { out, k, s, p } => {
                serde_json::json!({"op": "conv", "out": out, "k": k, "s": s, "p": p})
            }
            Op::Norm => serde_json::json!({"op": "norm"}),
            Op::Relu => serde_json::json!({"op": "relu"}),
            Op::MaxPool { k, s } => serde_json::json!({"op": "maxpool", "k": k, "s": s}),
        });
        Some(ops.collect())
    }

    /// The layer sequence of the sequential architectures (all but DenseNet).
    fn ops(self) -> Vec<Op> {
        let conv = |out, k, s, p| Op::Conv { out, k, s, p };
        match self {
            Arch::Simple1 | Arch::Simple2 => {
                let c = if self == Arch::Simple1 {
                    [3, 8, 16]
                } else {
                    [3, 16, 32]
                };
                let mut ops: Vec<Op> = c
                    .iter()
                    .flat_map(|&o| [conv(o, 3, 1, 1), Op::Relu])
                    .collect();
                ops.push(Op::MaxPool { k: 2, s: 2 });
                ops
            }
            Arch::Alexnet => vec![
                conv(64, 11, 4, 2),
                Op::Relu,
                Op::MaxPool { k: 3, s: 2 },
                conv(192, 5, 1, 2),
                Op::Relu,
                Op::MaxPool { k: 3, s: 2 },
                conv(384, 3, 1, 1),
                Op::Relu,
                conv(256, 3, 1, 1),
                Op::Relu,
                conv(256, 3, 1, 1),
                Op::Relu,
                Op::MaxPool { k: 3, s: 2 },
            ],
            Arch::Densenet => Vec::new(),
            vgg => {
                // torchvision's VGG configurations: channels, 0 = max pool.
                let cfg: &[usize] = match vgg {
                    Arch::Vgg11 | Arch::Vgg11Bn => {
                        &[64, 0, 128, 0, 256, 256, 0, 512, 512, 0, 512, 512, 0]
                    }
                    Arch::Vgg13 | Arch::Vgg13Bn => &[
                        64, 64, 0, 128, 128, 0, 256, 256, 0, 512, 512, 0, 512, 512, 0,
                    ],
                    Arch::Vgg16 | Arch::Vgg16Bn => &[
                        64, 64, 0, 128, 128, 0, 256, 256, 256, 0, 512, 512, 512, 0, 512, 512, 512,
                        0,
                    ],
                    _ => &[
                        64, 64, 0, 128, 128, 0, 256, 256, 256, 256, 0, 512, 512, 512, 512, 0, 512,
                        512, 512, 512, 0,
                    ],
                };
                let bn = matches!(
                    vgg,
                    Arch::Vgg11Bn | Arch::Vgg13Bn | Arch::Vgg16Bn | Arch::Vgg19Bn
                );
                let mut ops = Vec::new();
                for &c in cfg {
                    if c == 0 {
                        ops.push(Op::MaxPool { k: 2, s: 2 });
                    } else {
                        ops.push(conv(c, 3, 1, 1));
                        if bn {
                            ops.push(Op::Norm);
                        }
                        ops.push(Op::Relu);
                    }
                }
                ops
            }
        }
    }

    /// The feature map's size for an input of `h × w`, or an error naming the layer where it vanishes.
    ///
    /// # Errors
    /// An input too small for the architecture.
    pub fn feature_size(self, h: usize, w: usize) -> Result<[usize; 2]> {
        let too_small = |what: &str| {
            Error::invalid(format!(
                "input {h}x{w} is too small for {}: the feature map vanishes at {what}; use a larger ⟨input⟩",
                self.name()
            ))
        };
        let mut size = [h, w];
        let mut step = |k: usize, s: usize, p: usize, what: &str| -> Result<()> {
            for n in &mut size {
                if *n + 2 * p < k {
                    return Err(too_small(what));
                }
                *n = (*n + 2 * p - k) / s + 1;
            }
            Ok(())
        };
        if self == Arch::Densenet {
            step(7, 2, 3, "conv0")?;
            step(3, 2, 1, "pool0")?;
            for t in 1..=3 {
                step(2, 2, 0, &format!("transition{t}"))?;
            }
            return Ok(size);
        }
        for (i, op) in self.ops().iter().enumerate() {
            match *op {
                Op::Conv { k, s, p, .. } => step(k, s, p, &format!("layer {i} (conv {k}x{k})"))?,
                Op::MaxPool { k, s } => step(k, s, 0, &format!("layer {i} (max pool {k}x{k})"))?,
                Op::Relu | Op::Norm => {}
            }
        }
        Ok(size)
    }
}

/// One step of a sequential feature extractor.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Op {
    Conv {
        out: usize,
        k: usize,
        s: usize,
        p: usize,
    },
    Norm,
    Relu,
    MaxPool {
        k: usize,
        s: usize,
    },
}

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
    const GROWTH: usize = 32;
    const BLOCKS: [usize; 4] = [6, 12, 24, 16];

    fn new(device: &Device, ids: &mut u64) -> DenseNet {
        let conv = |i: usize, o: usize, k: usize, p: usize| {
            Conv2dConfig::new([i, o], [k, k])
                .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
                .with_bias(false)
                .init(device)
        };
        let mut bn = |c| batch_norm(c, device, ids);
        let mut channels = 64;
        let (mut blocks, mut transitions) = (Vec::new(), Vec::new());
        for (b, &n) in Self::BLOCKS.iter().enumerate() {
            let mut layers = Vec::new();
            for _ in 0..n {
                layers.push(DenseLayer {
                    norm1: bn(channels),
                    conv1: conv(channels, 4 * Self::GROWTH, 1, 0),
                    norm2: bn(4 * Self::GROWTH),
                    conv2: conv(4 * Self::GROWTH, Self::GROWTH, 3, 1),
                });
                channels += Self::GROWTH;
            }
            blocks.push(layers);
            if b + 1 < Self::BLOCKS.len() {
                transitions.push(Transition {
                    norm: bn(channels),
                    conv: conv(channels, channels / 2, 1, 0),
                });
                channels /= 2;
            }
        }
        DenseNet {
            conv0: Conv2dConfig::new([3, 64], [7, 7])
                .with_stride([2, 2])
                .with_padding(PaddingConfig2d::Explicit(3, 3, 3, 3))
                .with_bias(false)
                .init(device),
            norm0: bn(64),
            blocks,
            transitions,
            norm5: bn(channels),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let x = relu(self.norm0.forward(self.conv0.forward(x)));
        let mut x = max_pool2d(
            x,
            MaxPoolOptions::new([3, 3])
                .with_stride([2, 2])
                .with_padding([1, 1]),
        );
        for (b, layers) in self.blocks.iter().enumerate() {
            for l in layers {
                let y = l.conv1.forward(relu(l.norm1.forward(x.clone())));
                let y = l.conv2.forward(relu(l.norm2.forward(y)));
                x = Tensor::cat(vec![x, y], 1);
            }
            if let Some(t) = self.transitions.get(b) {
                let y = t.conv.forward(relu(t.norm.forward(x)));
                x = avg_pool2d(y, AvgPoolOptions::new([2, 2]));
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

/// What a model is: everything needed to rebuild it (config.json holds it).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// The feature extractor.
    pub arch: Arch,
    /// The head's layer sizes, e.g. [500, 500, 5]; the last is the descriptor's size.
    pub head: Vec<usize>,
    /// Input height and width.
    pub input: [usize; 2],
    /// The adaptive average pool between the extractor and the head, height × width cells per channel;
    /// None: the head sees the last convolutional layer as it is (the paper's reading). Absent in older
    /// configs, which pooled to 4 × 16.
    #[serde(default = "legacy_pool")]
    pub pool: Option<[usize; 2]>,
}

impl ModelSpec {
    /// Checks the head and that the input survives the extractor.
    ///
    /// # Errors
    /// An empty head, a zero layer, an input too small.
    pub fn validate(&self) -> Result<()> {
        if self.head.is_empty() || self.head.contains(&0) {
            return Err(Error::invalid(format!(
                "head {:?}: give layer sizes like 500-500-5 (each at least 1)",
                self.head
            )));
        }
        if self.pool.is_some_and(|p| p.contains(&0)) {
            return Err(Error::invalid(
                "⟨pool⟩: give cells like 4x16 (each at least 1), or none",
            ));
        }
        self.arch
            .feature_size(self.input[0], self.input[1])
            .map(|_| ())
    }

    /// The head's input size: channels × the pooled (or unpooled) feature map.
    ///
    /// # Errors
    /// An input too small for the extractor.
    pub fn flattened(&self) -> Result<usize> {
        let [h, w] = match self.pool {
            Some(p) => p,
            None => self.arch.feature_size(self.input[0], self.input[1])?,
        };
        Ok(self.arch.channels() * h * w)
    }

    /// The descriptor's size (the head's last layer).
    pub fn descriptor_size(&self) -> usize {
        *self.head.last().expect("a validated head is not empty")
    }
}

/// What a network holds, in f32 values: the numbers [`super::memory`] sizes a training step by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Footprint {
    /// Trainable weights and biases (each also gets a gradient and an SGD momentum).
    pub parameters: u64,
    /// Per image: the input and the outputs of every convolution, norm, pool, concatenation and head
    /// layer — what the forward pass keeps for the backward pass.
    pub kept: u64,
    /// Per image: the outputs of the ReLUs.
    pub relu: u64,
    /// Per image: the largest convolution's unfolded input (input channels × k² × output pixels), the
    /// workspace a convolution as a matrix product needs.
    pub workspace: u64,
}

impl ModelSpec {
    /// The network's [`Footprint`], from its layer shapes.
    ///
    /// # Errors
    /// An input too small for the extractor.
    pub fn footprint(&self) -> Result<Footprint> {
        let [h, w] = self.input;
        let mut f = Footprint {
            kept: (3 * h * w) as u64,
            ..Footprint::default()
        };
        let out = |k: usize, s: usize, p: usize, n: usize| (n + 2 * p).saturating_sub(k) / s + 1;
        // A k × k convolution of `shape` to `o` channels (no bias); returns its output shape.
        let conv =
            |f: &mut Footprint, shape: [usize; 3], o: usize, k: usize, s: usize, p: usize| {
                let next = [o, out(k, s, p, shape[1]), out(k, s, p, shape[2])];
                f.parameters += (shape[0] * o * k * k) as u64;
                f.kept += elements(next);
                f.workspace = f
                    .workspace
                    .max((shape[0] * k * k) as u64 * elements(next) / o as u64);
                next
            };
        let norm = |f: &mut Footprint, shape: [usize; 3]| {
            f.parameters += 2 * shape[0] as u64;
            f.kept += elements(shape);
        };
        if self.arch == Arch::Densenet {
            let g = DenseNet::GROWTH;
            // conv0 (7 × 7, stride 2) + norm0 + ReLU, then a 3 × 3 max pool of stride 2.
            let mut shape = conv(&mut f, [3, h, w], 64, 7, 2, 3);
            norm(&mut f, shape);
            f.relu += elements(shape);
            shape = [64, out(3, 2, 1, shape[1]), out(3, 2, 1, shape[2])];
            f.kept += elements(shape);
            for (b, &n) in DenseNet::BLOCKS.iter().enumerate() {
                for _ in 0..n {
                    // norm1 + ReLU; conv1 to 4g; norm2 + ReLU; conv2 to g; the concatenation.
                    norm(&mut f, shape);
                    f.relu += elements(shape);
                    let y = conv(&mut f, shape, 4 * g, 1, 1, 0);
                    norm(&mut f, y);
                    f.relu += elements(y);
                    conv(&mut f, y, g, 3, 1, 1);
                    shape[0] += g;
                    f.kept += elements(shape);
                }
                if b + 1 < DenseNet::BLOCKS.len() {
                    // norm + ReLU, a 1 × 1 conv to c / 2, a 2 × 2 average pool.
                    norm(&mut f, shape);
                    f.relu += elements(shape);
                    let y = conv(&mut f, shape, shape[0] / 2, 1, 1, 0);
                    shape = [y[0], y[1] / 2, y[2] / 2];
                    f.kept += elements(shape);
                }
            }
            norm(&mut f, shape);
            f.relu += elements(shape);
        } else {
            let mut shape = [3usize, h, w];
            for op in self.arch.ops() {
                match op {
                    Op::Conv { out: o, k, s, p } => {
                        shape = conv(&mut f, shape, o, k, s, p);
                        f.parameters += o as u64; // the bias
                    }
                    Op::Norm => norm(&mut f, shape),
                    Op::Relu => f.relu += elements(shape),
                    Op::MaxPool { k, s } => {
                        shape = [shape[0], out(k, s, 0, shape[1]), out(k, s, 0, shape[2])];
                        f.kept += elements(shape);
                    }
                }
            }
        }
        let mut inputs = self.flattened()?;
        if self.pool.is_some() {
            f.kept += inputs as u64;
        }
        for &n in &self.head {
            f.parameters += (inputs * n + n) as u64;
            f.kept += n as u64;
            f.relu += n as u64;
            inputs = n;
        }
        Ok(f)
    }
}

fn elements(shape: [usize; 3]) -> u64 {
    shape.iter().map(|&n| n as u64).product()
}

/// `HxW`, as the command line writes a size.
pub fn size_text([h, w]: [usize; 2]) -> String {
    format!("{h}x{w}")
}

/// `--pool`'s text: `none` or `HxW`.
pub fn pool_text(pool: Option<[usize; 2]>) -> String {
    pool.map_or_else(|| "none".into(), size_text)
}

/// `--head`'s text: sizes joined by `-`.
pub fn head_text(head: &[usize]) -> String {
    head.iter()
        .map(usize::to_string)
        .collect::<Vec<_>>()
        .join("-")
}

/// Parses a head like `500-500-5`.
///
/// # Errors
/// Text that is not sizes separated by `-`.
pub fn parse_head(text: &str) -> Result<Vec<usize>> {
    let sizes: Option<Vec<usize>> = text
        .split('-')
        .map(|s| s.trim().parse().ok().filter(|&n| n > 0))
        .collect();
    sizes.filter(|s| !s.is_empty()).ok_or_else(|| {
        Error::invalid(format!(
            "head `{text}`: expected layer sizes separated by `-`, e.g. 500-500-5, 500-100-10, 1000-1000-10, 4096-4096-1000"
        ))
    })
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
    fn feature_sizes_follow_the_layers_and_refuse_inputs_too_small() {
        assert_eq!(Arch::Vgg16.feature_size(128, 512).unwrap(), [4, 16]);
        assert_eq!(Arch::Simple2.feature_size(32, 128).unwrap(), [16, 64]);
        // torchvision's AlexNet on 128×512: 31×127 → 15×63 → 7×31 → 3×15.
        assert_eq!(Arch::Alexnet.feature_size(128, 512).unwrap(), [3, 15]);
        assert_eq!(Arch::Densenet.feature_size(128, 512).unwrap(), [4, 16]);
        let e = Arch::Alexnet.feature_size(32, 128).unwrap_err().to_string();
        assert!(e.contains("too small for alexnet"), "{e}");
        assert!(parse_head("500-x").is_err());
        assert_eq!(parse_head("1000-1000-10").unwrap(), [1000, 1000, 10]);
        assert!(
            Arch::parse("vgg17")
                .unwrap_err()
                .to_string()
                .contains("vgg16_bn")
        );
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

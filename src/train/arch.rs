//! The feature extractors of the paper's table (Simple 1/2, AlexNet, VGG11–19 with and without batch
//! norm, DenseNet-121) as geometry: each one's layers, the feature map it gives an input, and
//! DenseNet-121's layout, which the network ([`super::model`]), its feature size and its footprint
//! ([`super::footprint`]) all read from here.

use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// A square window of a convolution or pool: kernel, stride, padding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    /// Kernel size.
    pub k: usize,
    /// Stride.
    pub s: usize,
    /// Padding on each side.
    pub p: usize,
}

impl Window {
    /// The output length of an input of `n`, or None where the window does not fit.
    pub fn out(self, n: usize) -> Option<usize> {
        (n + 2 * self.p)
            .checked_sub(self.k)
            .map(|inside| inside / self.s + 1)
    }
}

/// DenseNet-121's layout (torchvision's).
pub mod densenet {
    use super::Window;

    /// Channels of the stem's convolution.
    pub const STEM_CHANNELS: usize = 64;
    /// The stem's convolution (7 × 7, stride 2), then a batch norm and a ReLU.
    pub const STEM_CONV: Window = Window { k: 7, s: 2, p: 3 };
    /// The stem's max pool.
    pub const STEM_POOL: Window = Window { k: 3, s: 2, p: 1 };
    /// Channels each dense layer adds.
    pub const GROWTH: usize = 32;
    /// A dense layer's 1 × 1 bottleneck, in growths.
    pub const BOTTLENECK: usize = 4;
    /// Layers of each dense block.
    pub const BLOCKS: [usize; 4] = [6, 12, 24, 16];
    /// The average pool of a transition (after its 1 × 1 convolution halves the channels).
    pub const TRANSITION_POOL: Window = Window { k: 2, s: 2, p: 0 };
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
    pub(super) fn ops(self) -> Vec<Op> {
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
        let mut step = |window: Window, what: &str| -> Result<()> {
            for n in &mut size {
                *n = window.out(*n).ok_or_else(|| too_small(what))?;
            }
            Ok(())
        };
        if self == Arch::Densenet {
            step(densenet::STEM_CONV, "conv0")?;
            step(densenet::STEM_POOL, "pool0")?;
            for t in 1..densenet::BLOCKS.len() {
                step(densenet::TRANSITION_POOL, &format!("transition{t}"))?;
            }
            return Ok(size);
        }
        for (i, op) in self.ops().iter().enumerate() {
            match *op {
                Op::Conv { k, s, p, .. } => {
                    step(Window { k, s, p }, &format!("layer {i} (conv {k}x{k})"))?;
                }
                Op::MaxPool { k, s } => {
                    step(
                        Window { k, s, p: 0 },
                        &format!("layer {i} (max pool {k}x{k})"),
                    )?;
                }
                Op::Relu | Op::Norm => {}
            }
        }
        Ok(size)
    }
}

/// One step of a sequential feature extractor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Op {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn feature_sizes_follow_the_layers_and_refuse_inputs_too_small() {
        assert_eq!(Arch::Vgg16.feature_size(128, 512).unwrap(), [4, 16]);
        assert_eq!(Arch::Simple2.feature_size(32, 128).unwrap(), [16, 64]);
        // torchvision's AlexNet on 128×512: 31×127 → 15×63 → 7×31 → 3×15.
        assert_eq!(Arch::Alexnet.feature_size(128, 512).unwrap(), [3, 15]);
        assert_eq!(Arch::Densenet.feature_size(128, 512).unwrap(), [4, 16]);
        let e = Arch::Alexnet.feature_size(32, 128).unwrap_err().to_string();
        assert!(e.contains("too small for alexnet"), "{e}");
        assert!(
            Arch::parse("vgg17")
                .unwrap_err()
                .to_string()
                .contains("vgg16_bn")
        );
    }

    #[test]
    fn a_window_that_does_not_fit_gives_nothing() {
        assert_eq!(Window { k: 7, s: 2, p: 3 }.out(128), Some(64));
        assert_eq!(Window { k: 2, s: 2, p: 0 }.out(1), None);
    }
}

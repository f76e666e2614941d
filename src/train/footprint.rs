//! What a network holds ([`Footprint`]), counted from its layer shapes: the numbers
//! [`super::memory`] sizes a training step by.

use super::arch::{Arch, Op, Window, densenet};
use super::spec::ModelSpec;
use crate::Result;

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
            let g = densenet::GROWTH;
            let pool = |w: Window, shape: [usize; 3]| {
                [
                    shape[0],
                    w.out(shape[1]).unwrap_or(0),
                    w.out(shape[2]).unwrap_or(0),
                ]
            };
            // The stem: conv0 + norm0 + ReLU, then a max pool.
            let stem = densenet::STEM_CONV;
            let mut shape = conv(
                &mut f,
                [3, h, w],
                densenet::STEM_CHANNELS,
                stem.k,
                stem.s,
                stem.p,
            );
            norm(&mut f, shape);
            f.relu += elements(shape);
            shape = pool(densenet::STEM_POOL, shape);
            f.kept += elements(shape);
            for (b, &n) in densenet::BLOCKS.iter().enumerate() {
                for _ in 0..n {
                    // norm1 + ReLU; conv1 to the bottleneck; norm2 + ReLU; conv2 to g; the concatenation.
                    norm(&mut f, shape);
                    f.relu += elements(shape);
                    let y = conv(&mut f, shape, densenet::BOTTLENECK * g, 1, 1, 0);
                    norm(&mut f, y);
                    f.relu += elements(y);
                    conv(&mut f, y, g, 3, 1, 1);
                    shape[0] += g;
                    f.kept += elements(shape);
                }
                if b + 1 < densenet::BLOCKS.len() {
                    // norm + ReLU, a 1 × 1 conv to c / 2, the transition's average pool.
                    norm(&mut f, shape);
                    f.relu += elements(shape);
                    let y = conv(&mut f, shape, shape[0] / 2, 1, 1, 0);
                    shape = pool(densenet::TRANSITION_POOL, y);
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

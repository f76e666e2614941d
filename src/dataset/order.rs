//! The order samples take across a dataset's shards: a seeded permutation of the sample numbers
//! (source × variants + variant), shard `s` holding positions `s·size … (s+1)·size − 1`.
//!
//! Folders written since the key table use a keyed permutation computed at any position (`feistel`):
//! an 8-round balanced Feistel network over the smallest even number of bits that covers the samples,
//! its round keys drawn from the seed, walked until the value falls inside the range ("cycle walking",
//! which keeps it a bijection). A shard's samples cost nothing to find, whatever the dataset's size, so
//! a worker, `verify` and the merge hold no list of all samples. Older folders (no `order` in their
//! config) used a Fisher–Yates shuffle of the whole list, which is kept to read and verify them: it holds
//! 4 bytes a sample.

use crate::seed;
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::ops::Range;

/// How a dataset orders its samples (`order` in `materialize.json` and `index.json`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OrderKind {
    /// A Fisher–Yates shuffle of all sample numbers (ChaCha8 from the seed): folders written before the
    /// permutation (their config has no `order`).
    #[default]
    FisherYates,
    /// The keyed permutation of [`Permutation`]: what new folders use.
    Feistel,
}

impl OrderKind {
    /// Whether it is the order of older folders (then not written, so their config reads back the same).
    pub fn is_legacy(&self) -> bool {
        *self == OrderKind::FisherYates
    }
}

/// Rounds of the Feistel network: more than enough for the halves to mix completely.
const ROUNDS: usize = 8;

/// A seeded permutation of `0..n`, computed at any position in O(1) memory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Permutation {
    n: u64,
    /// Bits of each half of the network's domain (the domain is `4^half` ≥ `n`).
    half: u32,
    keys: [u64; ROUNDS],
}

impl Permutation {
    /// The permutation of `0..n` drawn from `seed`.
    pub fn new(n: u64, seed: u64) -> Permutation {
        let bits = (64 - n.saturating_sub(1).leading_zeros()).max(2);
        let mut rng = seed::rng(seed);
        Permutation {
            n,
            half: bits.div_ceil(2),
            keys: std::array::from_fn(|_| rng.random()),
        }
    }

    fn network(&self, x: u64) -> u64 {
        let mask = (1u64 << self.half) - 1;
        let (mut left, mut right) = (x >> self.half, x & mask);
        for key in self.keys {
            let next = left ^ (mix(right ^ key) & mask);
            left = right;
            right = next;
        }
        (left << self.half) | right
    }

    /// The value at position `pos` (< n).
    pub fn at(&self, pos: u64) -> u64 {
        debug_assert!(pos < self.n);
        // The domain is under 4n, so a walk takes fewer than 4 steps on average; it ends because the
        // network is a bijection of the domain, whose cycle through `pos` returns inside the range.
        let mut y = self.network(pos);
        while y >= self.n {
            y = self.network(y);
        }
        y
    }
}

/// SplitMix64's finaliser: a fast, well-mixing round function.
fn mix(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The order of a dataset's samples, ready to read by position.
#[derive(Debug, Clone)]
pub enum Order {
    /// The whole shuffled list (older folders).
    Shuffled(Vec<u32>),
    /// Computed where asked.
    Permuted(Permutation),
}

impl Order {
    /// The order of kind `kind` over `total` samples with `seed`.
    pub fn new(kind: OrderKind, total: usize, seed: u64) -> Order {
        let derived = |name| seed::derive(seed, name, total as u64);
        match kind {
            OrderKind::FisherYates => {
                let mut order: Vec<u32> = (0..total as u32).collect();
                let mut rng = seed::rng(derived("shard-order"));
                for i in (1..total).rev() {
                    order.swap(i, rng.random_range(0..=i));
                }
                Order::Shuffled(order)
            }
            OrderKind::Feistel => Order::Permuted(Permutation::new(
                total as u64,
                derived("shard-order-feistel"),
            )),
        }
    }

    /// The sample numbers at positions `range`, in order.
    pub fn slice(&self, range: Range<usize>) -> Cow<'_, [u32]> {
        match self {
            Order::Shuffled(v) => Cow::Borrowed(&v[range]),
            Order::Permuted(p) => Cow::Owned(range.map(|i| p.at(i as u64) as u32).collect()),
        }
    }

    /// The sample number at position `pos`.
    pub fn at(&self, pos: usize) -> u32 {
        match self {
            Order::Shuffled(v) => v[pos],
            Order::Permuted(p) => p.at(pos as u64) as u32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all(p: &Permutation) -> Vec<u64> {
        (0..p.n).map(|i| p.at(i)).collect()
    }

    #[test]
    fn the_permutation_is_a_bijection_of_every_size() {
        for n in (1..=300).chain([1023, 1024, 1025, 65_537]) {
            let p = Permutation::new(n, 7);
            let mut v = all(&p);
            v.sort_unstable();
            assert_eq!(v, (0..n).collect::<Vec<_>>(), "n = {n}");
        }
        // The paper's training set: every sample once.
        let n = 977_856;
        let p = Permutation::new(n, 3);
        let mut seen = vec![false; n as usize];
        for i in 0..n {
            let v = p.at(i) as usize;
            assert!(!seen[v], "{v} twice");
            seen[v] = true;
        }
    }

    #[test]
    fn the_permutation_is_seeded_and_looks_random() {
        let n = 100_003;
        let p = Permutation::new(n, 11);
        assert_eq!(all(&p), all(&Permutation::new(n, 11)));
        let q = all(&Permutation::new(n, 12));
        let v = all(&p);
        let same = v.iter().zip(&q).filter(|(a, b)| a == b).count();
        assert!(same < 10, "{same} positions agree across seeds");
        // A shard's worth of positions spreads over the whole range: 16 buckets of 4096 values each
        // near 256 (a binomial's sd is 15.5; 5 sd = 78).
        let mut buckets = [0usize; 16];
        for &x in &v[..4096] {
            buckets[(x * 16 / n) as usize] += 1;
        }
        assert!(buckets.iter().all(|&b| b.abs_diff(256) < 78), "{buckets:?}");
        // Neighbouring positions are unrelated: a value within 1 % of the previous one about 2 % of the time.
        let close = v
            .windows(2)
            .filter(|w| w[0].abs_diff(w[1]) < n / 100)
            .count() as f64
            / (n - 1) as f64;
        assert!((close - 0.02).abs() < 0.004, "{close}");
        // Fixed points, as for a uniform permutation: about one.
        assert!(
            v.iter()
                .enumerate()
                .filter(|&(i, &x)| i as u64 == x)
                .count()
                < 8
        );
    }

    #[test]
    fn both_kinds_read_by_position_and_by_slice() {
        for kind in [OrderKind::FisherYates, OrderKind::Feistel] {
            let o = Order::new(kind, 1000, 5);
            let slice = o.slice(100..200);
            assert_eq!(slice.len(), 100);
            for (i, &x) in slice.iter().enumerate() {
                assert_eq!(x, o.at(100 + i));
            }
        }
    }
}

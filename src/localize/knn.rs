//! Nearest neighbours over the visual map's descriptors, exactly. kiddo's k-d tree where it helps — a few
//! dimensions (the paper's heads give 5 and 10) — and a brute-force scan otherwise: a k-d tree prunes
//! nothing in hundreds of dimensions (HOG, gist), where the scan is both simpler and faster.

use crate::{Error, Result};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use std::num::NonZero;

/// The descriptor sizes that get a k-d tree.
pub const TREE_DIMS: [usize; 8] = [2, 3, 4, 5, 6, 8, 10, 16];

/// One neighbour: the map index and the squared Euclidean distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Index of the map descriptor.
    pub index: usize,
    /// Squared Euclidean distance to the query.
    pub distance2: f32,
}

macro_rules! trees {
    ($($d:literal => $v:ident),*) => {
        enum Tree { $($v(Box<ImmutableKdTree<f32, $d>>)),* }

        impl Tree {
            fn build(dim: usize, points: &[f32]) -> Option<Tree> {
                match dim {
                    $($d => {
                        let pts: Vec<[f32; $d]> = points
                            .chunks_exact($d)
                            .map(|c| c.try_into().expect("chunks of the dimension"))
                            .collect();
                        ImmutableKdTree::new_from_slice(&pts).ok().map(|t| Tree::$v(Box::new(t)))
                    })*
                    _ => None,
                }
            }

            fn nearest_n(&self, q: &[f32], n: usize) -> Vec<Neighbour> {
                let n = NonZero::new(n).expect("n ≥ 1");
                match self {
                    $(Tree::$v(t) => {
                        let q: [f32; $d] = q.try_into().expect("the query has the map's dimension");
                        t.query(&q)
                            .nearest_n::<SquaredEuclidean<f32>>(n)
                            .execute()
                            .into_iter()
                            .map(|r| Neighbour { index: r.item as usize, distance2: r.distance })
                            .collect()
                    })*
                }
            }
        }
    };
}

trees!(2 => D2, 3 => D3, 4 => D4, 5 => D5, 6 => D6, 8 => D8, 10 => D10, 16 => D16);

/// The map's descriptors, ready for queries.
pub struct MapIndex {
    dim: usize,
    points: Vec<f32>,
    tree: Option<Tree>,
}

impl MapIndex {
    /// An index over `descriptors` (all of one size).
    ///
    /// # Errors
    /// An empty map, descriptors of different sizes, a non-finite value.
    pub fn new(descriptors: &[Vec<f32>]) -> Result<MapIndex> {
        let dim = descriptors.first().map(Vec::len).ok_or_else(|| {
            Error::invalid("the map has no images: localization needs at least one map image")
        })?;
        if dim == 0 {
            return Err(Error::invalid("map descriptors are empty"));
        }
        let mut points = Vec::with_capacity(descriptors.len() * dim);
        for (i, d) in descriptors.iter().enumerate() {
            if d.len() != dim {
                return Err(Error::invalid(format!(
                    "map descriptor {i} has {} values, the first has {dim}: one model or descriptor for the whole map",
                    d.len()
                )));
            }
            if d.iter().any(|v| !v.is_finite()) {
                return Err(Error::invalid(format!(
                    "map descriptor {i} has a value that is not finite"
                )));
            }
            points.extend_from_slice(d);
        }
        let tree = Tree::build(dim, &points);
        Ok(MapIndex { dim, points, tree })
    }

    /// The brute-force scan only (for comparison and tests).
    ///
    /// # Errors
    /// As [`MapIndex::new`].
    pub fn brute_force(descriptors: &[Vec<f32>]) -> Result<MapIndex> {
        let mut m = MapIndex::new(descriptors)?;
        m.tree = None;
        Ok(m)
    }

    /// The descriptor size.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The number of map descriptors.
    pub fn len(&self) -> usize {
        self.points.len() / self.dim
    }

    /// Whether the map is empty (never, once built).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Whether queries use the k-d tree.
    pub fn uses_tree(&self) -> bool {
        self.tree.is_some()
    }

    fn check(&self, q: &[f32]) -> Result<()> {
        if q.len() != self.dim {
            return Err(Error::invalid(format!(
                "a query descriptor has {} values but the map's have {}: describe map and queries with the same model",
                q.len(),
                self.dim
            )));
        }
        Ok(())
    }

    /// The `n` nearest map descriptors to `q`, nearest first (ties: lower index first in the scan).
    ///
    /// # Errors
    /// A query of another size.
    pub fn nearest_n(&self, q: &[f32], n: usize) -> Result<Vec<Neighbour>> {
        self.check(q)?;
        let n = n.clamp(1, self.len());
        if let Some(t) = &self.tree {
            return Ok(t.nearest_n(q, n));
        }
        let mut all: Vec<Neighbour> = self
            .points
            .chunks_exact(self.dim)
            .enumerate()
            .map(|(index, p)| Neighbour {
                index,
                distance2: p.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum(),
            })
            .collect();
        let by = |a: &Neighbour, b: &Neighbour| {
            a.distance2
                .total_cmp(&b.distance2)
                .then(a.index.cmp(&b.index))
        };
        if n < all.len() {
            all.select_nth_unstable_by(n - 1, by);
            all.truncate(n);
        }
        all.sort_by(by);
        Ok(all)
    }

    /// The nearest map descriptor to `q`.
    ///
    /// # Errors
    /// A query of another size.
    pub fn nearest(&self, q: &[f32]) -> Result<Neighbour> {
        Ok(self.nearest_n(q, 1)?[0])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    fn random(n: usize, dim: usize, seed: u64) -> Vec<Vec<f32>> {
        let mut rng = crate::seed::rng(seed);
        (0..n)
            .map(|_| (0..dim).map(|_| rng.random::<f32>()).collect())
            .collect()
    }

    #[test]
    fn the_tree_and_the_scan_agree() {
        for dim in [2, 5, 10, 7, 64] {
            let map = random(556, dim, 1);
            let (tree, scan) = (
                MapIndex::new(&map).unwrap(),
                MapIndex::brute_force(&map).unwrap(),
            );
            assert_eq!(tree.uses_tree(), TREE_DIMS.contains(&dim));
            for q in random(200, dim, 2) {
                let (a, b) = (
                    tree.nearest_n(&q, 6).unwrap(),
                    scan.nearest_n(&q, 6).unwrap(),
                );
                let ia: Vec<usize> = a.iter().map(|n| n.index).collect();
                let ib: Vec<usize> = b.iter().map(|n| n.index).collect();
                assert_eq!(ia, ib, "dim {dim}");
                for (x, y) in a.iter().zip(&b) {
                    assert!((x.distance2 - y.distance2).abs() <= 1e-5 * y.distance2.max(1.0));
                }
            }
        }
    }

    #[test]
    fn a_map_queried_with_itself_finds_itself() {
        let map = random(100, 5, 3);
        let index = MapIndex::new(&map).unwrap();
        for (i, q) in map.iter().enumerate() {
            let n = index.nearest(q).unwrap();
            assert_eq!((n.index, n.distance2), (i, 0.0));
        }
    }

    #[test]
    fn bad_maps_and_queries_are_refused() {
        assert!(
            MapIndex::new(&[])
                .err()
                .unwrap()
                .to_string()
                .contains("the map has no images")
        );
        let e = MapIndex::new(&[vec![0.0; 5], vec![0.0; 4]])
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("map descriptor 1 has 4 values, the first has 5"),
            "{e}"
        );
        let m = MapIndex::new(&[vec![0.0; 5]]).unwrap();
        let e = m.nearest(&[0.0; 10]).unwrap_err().to_string();
        assert!(e.contains("has 10 values but the map's have 5"), "{e}");
        assert!(MapIndex::new(&[vec![f32::NAN; 2]]).is_err());
    }
}

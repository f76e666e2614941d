//! Small planar geometry helpers shared by the stages (largest distance K_b, convex hull).

/// The convex hull of `points` (Andrew's monotone chain), counter-clockwise, without repeated points.
pub fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// The largest distance between two of `points` (0 for fewer than two): the paper's K_b.
/// Computed over the convex hull, so it is fast for many points.
pub fn max_distance(points: &[[f64; 2]]) -> f64 {
    let hull = convex_hull(points);
    let mut best = 0.0f64;
    for (i, a) in hull.iter().enumerate() {
        for b in &hull[i + 1..] {
            best = best.max((a[0] - b[0]).hypot(a[1] - b[1]));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn max_distance_matches_brute_force() {
        let pts: Vec<[f64; 2]> = (0..300)
            .map(|i| {
                let h = crate::seed::mix64(i);
                [
                    (h & 0xffff) as f64 / 3000.0 - 10.0,
                    ((h >> 16) & 0xffff) as f64 / 6000.0 - 5.0,
                ]
            })
            .collect();
        let brute = pts
            .iter()
            .flat_map(|a| pts.iter().map(move |b| (a[0] - b[0]).hypot(a[1] - b[1])))
            .fold(0.0, f64::max);
        assert_eq!(max_distance(&pts), brute);
    }

    #[test]
    fn degenerate_inputs() {
        assert_eq!(max_distance(&[]), 0.0);
        assert_eq!(max_distance(&[[1.0, 1.0]]), 0.0);
        assert_eq!(max_distance(&[[0.0, 0.0], [3.0, 4.0], [1.5, 2.0]]), 5.0);
    }
}

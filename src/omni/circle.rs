//! Circles through rim points: exact circles through two or three points (the hypotheses of a robust
//! search) and a least-squares fit of the mirror's two concentric circles in which any parameter can be
//! held fixed (the values a user gives).

/// Points in the image plane (px).
pub type Points = Vec<(f64, f64)>;

/// The mirror's two concentric circles: `[cx, cy, r_outer, r_inner]`.
pub type Mirror = [f64; 4];

/// Index of the centre x in a [`Mirror`].
pub const CX: usize = 0;
/// Index of the centre y.
pub const CY: usize = 1;
/// Index of the outer radius.
pub const RO: usize = 2;
/// Index of the inner radius.
pub const RI: usize = 3;

/// The circle through three points: (cx, cy, r), or None when they are (nearly) collinear.
pub fn through3(a: (f64, f64), b: (f64, f64), c: (f64, f64)) -> Option<(f64, f64, f64)> {
    let (bx, by) = (b.0 - a.0, b.1 - a.1);
    let (cx, cy) = (c.0 - a.0, c.1 - a.1);
    let d = 2.0 * (bx * cy - by * cx);
    if d.abs() < 1e-9 {
        return None;
    }
    let (b2, c2) = (bx * bx + by * by, cx * cx + cy * cy);
    let ux = (cy * b2 - by * c2) / d;
    let uy = (bx * c2 - cx * b2) / d;
    Some((a.0 + ux, a.1 + uy, ux.hypot(uy)))
}

/// The centres of the two circles of radius `r` through `a` and `b` (none when the points are further
/// apart than the diameter).
pub fn centres_through2(a: (f64, f64), b: (f64, f64), r: f64) -> Option<[(f64, f64); 2]> {
    let (mx, my) = ((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0);
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let half = dx.hypot(dy) / 2.0;
    if half < 1e-9 || half > r {
        return None;
    }
    let h = (r * r - half * half).sqrt();
    let (nx, ny) = (-dy / (2.0 * half), dx / (2.0 * half));
    Some([(mx + nx * h, my + ny * h), (mx - nx * h, my - ny * h)])
}

/// Distances of `pts` from the circle (c, r), signed (outside positive).
pub fn residuals(pts: &[(f64, f64)], c: (f64, f64), r: f64) -> Vec<f64> {
    pts.iter()
        .map(|p| (p.0 - c.0).hypot(p.1 - c.1) - r)
        .collect()
}

/// Root mean square of `v` (infinite when empty).
pub fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::INFINITY
    } else {
        (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
    }
}

/// Least squares of the geometric distances of `outer` to the outer circle and of `inner` to the inner
/// one (Gauss–Newton from `start`), with the parameters where `fixed` is true held at their `start`
/// values. None when the free parameters are not determined by the points (e.g. a free radius with no
/// points on its rim) or the iteration diverges.
pub fn fit_concentric(
    outer: &[(f64, f64)],
    inner: &[(f64, f64)],
    start: Mirror,
    fixed: [bool; 4],
) -> Option<Mirror> {
    let mut p = start;
    for _ in 0..50 {
        let mut ata = [[0f64; 4]; 4];
        let mut atb = [0f64; 4];
        for (pts, radius) in [(outer, RO), (inner, RI)] {
            for &(x, y) in pts {
                let (dx, dy) = (x - p[CX], y - p[CY]);
                let d = dx.hypot(dy).max(1e-9);
                let mut row = [-dx / d, -dy / d, 0.0, 0.0];
                row[radius] = -1.0;
                let res = d - p[radius];
                for r in 0..4 {
                    for c in 0..4 {
                        ata[r][c] += row[r] * row[c];
                    }
                    atb[r] -= row[r] * res;
                }
            }
        }
        // A held parameter's equation becomes "its step is 0".
        for (k, &held) in fixed.iter().enumerate() {
            if held {
                ata[k] = [0.0; 4];
                for row in &mut ata {
                    row[k] = 0.0;
                }
                ata[k][k] = 1.0;
                atb[k] = 0.0;
            }
        }
        let step = solve4(ata, atb)?;
        for k in 0..4 {
            p[k] += step[k];
        }
        if !p.iter().all(|v| v.is_finite()) {
            return None;
        }
        if step.iter().map(|s| s.abs()).fold(0.0, f64::max) < 1e-7 {
            break;
        }
    }
    (p[RO] > 0.0 && p[RI] > 0.0).then_some(p)
}

/// Solves a 4×4 linear system by Gauss–Jordan elimination with partial pivoting.
fn solve4(mut m: [[f64; 4]; 4], mut v: [f64; 4]) -> Option<[f64; 4]> {
    for col in 0..4 {
        let pivot = (col..4).max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs()))?;
        if m[pivot][col].abs() < 1e-9 {
            return None;
        }
        m.swap(col, pivot);
        v.swap(col, pivot);
        for r in 0..4 {
            if r != col {
                let f = m[r][col] / m[col][col];
                let pivot_row = m[col];
                for (x, p) in m[r].iter_mut().zip(pivot_row).skip(col) {
                    *x -= f * p;
                }
                v[r] -= f * v[col];
            }
        }
    }
    Some(std::array::from_fn(|i| v[i] / m[i][i]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn on_circle(cx: f64, cy: f64, r: f64, degrees: &[f64]) -> Points {
        degrees
            .iter()
            .map(|d| {
                let a = d.to_radians();
                (cx + r * a.cos(), cy + r * a.sin())
            })
            .collect()
    }

    #[test]
    fn exact_circles_through_two_and_three_points() {
        let p = on_circle(10.0, -4.0, 7.5, &[10.0, 100.0, 250.0]);
        let (x, y, r) = through3(p[0], p[1], p[2]).unwrap();
        assert!((x - 10.0).abs() < 1e-9 && (y + 4.0).abs() < 1e-9 && (r - 7.5).abs() < 1e-9);
        assert!(through3((0.0, 0.0), (1.0, 1.0), (2.0, 2.0)).is_none());
        let c = centres_through2(p[0], p[1], 7.5).unwrap();
        assert!(
            c.iter()
                .any(|c| (c.0 - 10.0).abs() < 1e-9 && (c.1 + 4.0).abs() < 1e-9)
        );
        assert!(centres_through2((0.0, 0.0), (20.0, 0.0), 5.0).is_none());
    }

    #[test]
    fn the_concentric_fit_holds_what_is_fixed() {
        let outer = on_circle(163.4, 117.8, 101.5, &[0.0, 50.0, 120.0, 200.0, 290.0]);
        let inner = on_circle(163.4, 117.8, 22.0, &[10.0, 90.0, 180.0, 270.0]);
        let free = fit_concentric(&outer, &inner, [150.0, 110.0, 90.0, 30.0], [false; 4]).unwrap();
        let want = [163.4, 117.8, 101.5, 22.0];
        assert!(
            free.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6),
            "{free:?}"
        );
        // Only the outer rim, with the centre given: the outer radius alone is fitted.
        let held = fit_concentric(
            &outer,
            &[],
            [163.4, 117.8, 90.0, 22.0],
            [true, true, false, true],
        )
        .unwrap();
        assert_eq!((held[CX], held[CY], held[RI]), (163.4, 117.8, 22.0));
        assert!((held[RO] - 101.5).abs() < 1e-6);
        // A wrong fixed radius stays fixed; the centre does what it can.
        let forced = fit_concentric(
            &outer,
            &[],
            [160.0, 115.0, 95.0, 22.0],
            [false, false, true, true],
        )
        .unwrap();
        assert_eq!(forced[RO], 95.0);
        // A free radius with no points is not determined.
        assert!(fit_concentric(&outer, &[], [160.0, 115.0, 95.0, 22.0], [false; 4]).is_none());
    }
}

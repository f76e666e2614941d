//! Finding the mirror's rims in a (mean) omni image: edges along rays from a centre, a robust search for
//! the outer rim among them, and the inner rim's radius from the brightness profile around the centre.
//!
//! Real frames are harder than clean discs: the scene inside the mirror has edges of its own, the rim can
//! run out of the frame, the housing beyond it can hold brighter rings, and the camera's reflection can
//! carry a lens ring. So every ray offers several candidate edges, the outer rim is the circle that the
//! most rays (weighted by edge strength) agree on, and the inner rim is where the darkness of the camera's
//! reflection gives way, around the whole circle, to the scene.

use super::circle::{self, Points};
use rand::Rng as _;
use std::f64::consts::PI;

/// Rays cast from a centre.
pub const RAYS: usize = 720;
/// Sampling step along a ray (px).
const STEP: f64 = 0.5;
/// Samples on each side of an edge that give the levels it separates (4 px).
const LEVEL_SAMPLES: usize = 8;
/// Candidate outer-rim edges kept per ray (the strongest).
const CANDIDATES_PER_RAY: usize = 4;

/// A grey image as f32, sampled bilinearly.
pub struct Grey<'a> {
    /// Width (px).
    pub w: usize,
    /// Height (px).
    pub h: usize,
    /// Row-major values.
    pub px: &'a [f32],
}

impl Grey<'_> {
    /// The bilinear value at (x, y); None outside the image.
    pub fn at(&self, x: f64, y: f64) -> Option<f64> {
        if !self.contains(x, y) {
            return None;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.w - 1), (y0 + 1).min(self.h - 1));
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let p = |xx: usize, yy: usize| f64::from(self.px[yy * self.w + xx]);
        Some(
            (p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx) * (1.0 - fy)
                + (p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx) * fy,
        )
    }

    /// Whether (x, y) lies inside the image (where [`Grey::at`] has a value).
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= 0.0 && y >= 0.0 && x <= (self.w - 1) as f64 && y <= (self.h - 1) as f64
    }
}

/// An edge found along a ray: its point and the brightness step across it (grey levels, positive).
#[derive(Debug, Clone, Copy)]
pub struct Edge {
    /// The edge point (px, sub-pixel).
    pub at: (f64, f64),
    /// Brightness on the far side minus the near side, in absolute value.
    pub step: f64,
}

/// The edges along one ray.
#[derive(Debug, Default, Clone)]
pub struct RayEdges {
    /// Falls into darkness (bright before, dark after, going outwards): outer-rim candidates.
    pub falls: Vec<Edge>,
    /// Rises out of darkness: inner-rim candidates.
    pub rises: Vec<Edge>,
}

/// Casts [`RAYS`] rays from `c` and finds, on each, the edges between a brighter and a darker level
/// (≥ 15 grey levels apart, 4 px either side). A fall counts only when its dark side is darker than
/// `dark`: the housing beyond the rim is dark, a shadow in the scene need not be.
pub fn cast(g: &Grey, c: (f64, f64), dark: f64) -> Vec<RayEdges> {
    let mut profile: Vec<f64> = Vec::with_capacity(4096);
    (0..RAYS)
        .map(|k| {
            let a = 2.0 * PI * k as f64 / RAYS as f64;
            let (dx, dy) = (a.cos(), a.sin());
            profile.clear();
            while let Some(v) = g.at(
                c.0 + dx * STEP * profile.len() as f64,
                c.1 + dy * STEP * profile.len() as f64,
            ) {
                profile.push(v);
            }
            let point = |s: f64| (c.0 + dx * STEP * s, c.1 + dy * STEP * s);
            edges(&profile, dark, point)
        })
        .collect()
}

fn edges(p: &[f64], dark: f64, point: impl Fn(f64) -> (f64, f64)) -> RayEdges {
    let mut out = RayEdges::default();
    let n = p.len();
    if n < 16 {
        return out;
    }
    // Central differences over ±1 px.
    let d: Vec<f64> = (0..n)
        .map(|i| {
            if i < 2 || i + 2 >= n {
                0.0
            } else {
                p[i + 2] - p[i - 2]
            }
        })
        .collect();
    let mean = |a: usize, b: usize| p[a..b].iter().sum::<f64>() / (b - a) as f64;
    for i in 3..n - 3 {
        let falling = d[i] < -10.0 && d[i] <= d[i - 1] && d[i] < d[i + 1];
        let rising = d[i] > 10.0 && d[i] >= d[i - 1] && d[i] > d[i + 1];
        if !falling && !rising {
            continue;
        }
        // The levels either side, clear of the edge's own blur; near the frame's border a shorter
        // window (at least 2 px) serves.
        let before_start = i.saturating_sub(2 + LEVEL_SAMPLES);
        let after_end = (i + 3 + LEVEL_SAMPLES).min(n);
        if i < 6 || after_end < i + 7 {
            continue;
        }
        let (before, after) = (mean(before_start, i - 2), mean(i + 3, after_end));
        let step = (after - before).abs();
        if step < 15.0 {
            continue;
        }
        let (a, b, cc) = (d[i - 1], d[i], d[i + 1]);
        let den = a - 2.0 * b + cc;
        let s = if den.abs() < 1e-12 {
            i as f64
        } else {
            i as f64 + (0.5 * (a - cc) / den).clamp(-1.0, 1.0)
        };
        let edge = Edge { at: point(s), step };
        if falling && after < before && after < dark {
            out.falls.push(edge);
        } else if rising && after > before {
            out.rises.push(edge);
        }
    }
    out.falls.sort_by(|a, b| b.step.total_cmp(&a.step));
    out.falls.truncate(CANDIDATES_PER_RAY);
    out
}

/// How far (px) a rim point may lie from a circle of radius `r` and still support it.
fn tolerance(r: f64) -> f64 {
    (0.005 * r).max(1.5)
}

/// For each ray, the edge of `edges` (its falls or its rises) nearest the circle (c, r), if one lies
/// within `tol` px of it.
fn nearest(
    rays: &[RayEdges],
    edges: fn(&RayEdges) -> &[Edge],
    c: (f64, f64),
    r: f64,
    tol: f64,
) -> Vec<Option<Edge>> {
    rays.iter()
        .map(|ray| {
            edges(ray)
                .iter()
                .map(|e| (e, ((e.at.0 - c.0).hypot(e.at.1 - c.1) - r).abs()))
                .filter(|(_, dist)| *dist <= tol)
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(e, _)| *e)
        })
        .collect()
}

/// What the user holds fixed in the search for the outer rim.
#[derive(Debug, Clone, Copy, Default)]
pub struct Held {
    /// The centre, when both coordinates are given.
    pub centre: Option<(f64, f64)>,
    /// The outer radius.
    pub r_outer: Option<f64>,
}

/// The circle that the rays' `edges` support best (their steps summed), with a centre inside the image
/// and a radius in `radii`, found by a seeded random search over circles through three edges on rays
/// at least 30° apart — or through two, when the radius is held, or one, when the centre is. Returns
/// (cx, cy, r) and the supporting edges' points; None when no circle is supported by a fifth of the rays
/// that can see it and a tenth of all rays.
fn best_circle(
    g: &Grey,
    rays: &[RayEdges],
    edges: fn(&RayEdges) -> &[Edge],
    held: Held,
    radii: std::ops::Range<f64>,
) -> Option<((f64, f64, f64), Points)> {
    let all: Vec<(usize, Edge)> = rays
        .iter()
        .enumerate()
        .flat_map(|(k, r)| edges(r).iter().map(move |e| (k, *e)))
        .collect();
    if all.len() < 3 {
        return None;
    }
    let plausible = |c: (f64, f64), r: f64| radii.contains(&r) && g.contains(c.0, c.1);
    let score = |c: (f64, f64), r: f64| -> f64 {
        nearest(rays, edges, c, r, tolerance(r))
            .iter()
            .flatten()
            .map(|e| e.step.min(255.0))
            .sum()
    };
    let mut best: Option<(f64, (f64, f64, f64))> = None;
    let mut consider = |c: (f64, f64), r: f64| {
        if plausible(c, r) {
            let s = score(c, r);
            if best.is_none_or(|(b, _)| s > b) {
                best = Some((s, (c.0, c.1, r)));
            }
        }
    };
    let apart = |a: usize, b: usize| {
        let d = a.abs_diff(b);
        d.min(RAYS - d) >= RAYS / 12
    };
    if let Some(c) = held.centre {
        // Every edge proposes its own radius.
        for (_, e) in &all {
            let r = held.r_outer.unwrap_or((e.at.0 - c.0).hypot(e.at.1 - c.1));
            consider(c, r);
            if held.r_outer.is_some() {
                break;
            }
        }
    } else {
        // Fixed seed: the same image gives the same calibration.
        let mut rng = crate::seed::rng(0x6d69_7272_6f72);
        for _ in 0..2000 {
            let pick = |rng: &mut crate::seed::Rng| all[rng.random_range(0..all.len())];
            let (a, b) = (pick(&mut rng), pick(&mut rng));
            if !apart(a.0, b.0) {
                continue;
            }
            match held.r_outer {
                Some(r) => {
                    for c in circle::centres_through2(a.1.at, b.1.at, r)
                        .into_iter()
                        .flatten()
                    {
                        consider(c, r);
                    }
                }
                None => {
                    let third = pick(&mut rng);
                    if !apart(a.0, third.0) || !apart(b.0, third.0) {
                        continue;
                    }
                    if let Some((x, y, r)) = circle::through3(a.1.at, b.1.at, third.1.at) {
                        consider((x, y), r);
                    }
                }
            }
        }
    }
    let (_, (x, y, r)) = best?;
    let support: Points = nearest(rays, edges, (x, y), r, tolerance(r))
        .into_iter()
        .flatten()
        .map(|e| e.at)
        .collect();
    // A fifth of the rays that can see it, and at least a tenth of all (36° of arc): short arcs of
    // straight scene edges fit large circles too.
    let visible = visible_rays(g, (x, y), r);
    (support.len() * 5 >= visible && support.len() * 10 >= RAYS).then_some(((x, y, r), support))
}

/// The outer rim: the circle that the rays' falls into darkness support best ([`best_circle`]), holding
/// what the user gave. None when no circle is supported by a fifth of the rays that can see it.
pub fn outer_rim(g: &Grey, rays: &[RayEdges], held: Held) -> Option<((f64, f64, f64), Points)> {
    let radii = 10.0..(g.w.max(g.h) as f64);
    best_circle(g, rays, |r| &r.falls, held, radii)
}

/// The edge of the camera's reflection as a circle, for when the outer rim is out of view (its radius
/// given): the circle the rays' rises support best, smaller than 0.6 × `r_outer`. Its centre stands in
/// for the mirror's.
pub fn reflection_rim(
    g: &Grey,
    rays: &[RayEdges],
    r_outer: f64,
) -> Option<((f64, f64, f64), Points)> {
    best_circle(g, rays, |r| &r.rises, Held::default(), 3.0..0.6 * r_outer)
}

/// How many of the [`RAYS`] directions from `c` reach radius `r` (and a few px beyond) inside the image.
pub fn visible_rays(g: &Grey, c: (f64, f64), r: f64) -> usize {
    (0..RAYS)
        .filter(|&k| {
            let a = 2.0 * PI * k as f64 / RAYS as f64;
            let rr = r + 4.0;
            g.contains(c.0 + rr * a.cos(), c.1 + rr * a.sin())
        })
        .count()
}

/// The radius where the camera's reflection ends, seen from `c`.
///
/// The median brightness over the directions at each radius (so that the scene's own edges average out)
/// is dark near the centre and scene-bright in the mirror's annulus. The camera's reflection can hold
/// rings of its own — a lens, the camera's body around it, brighter than the lens but darker than the
/// scene — so of the sharp rises of that profile inside 0.6 × `r_outer` (each at least half the
/// strongest, its inner side darker than the scene), the inner rim is the outermost: beyond it the scene
/// begins. The scene's own gradual changes (a floor getting brighter towards the walls) are not sharp
/// rises. None when there is no such rise.
pub fn inner_radius(g: &Grey, c: (f64, f64), r_outer: f64) -> Option<f64> {
    const DIRECTIONS: usize = 360;
    let n = (0.9 * r_outer / STEP) as usize;
    let mut values = Vec::with_capacity(DIRECTIONS);
    let profile: Vec<f64> = (0..n)
        .map(|i| {
            let r = i as f64 * STEP;
            values.clear();
            values.extend((0..DIRECTIONS).filter_map(|k| {
                let a = 2.0 * PI * k as f64 / DIRECTIONS as f64;
                g.at(c.0 + r * a.cos(), c.1 + r * a.sin())
            }));
            values.sort_by(f64::total_cmp);
            values.get(values.len() / 2).copied().unwrap_or(f64::NAN)
        })
        .collect();
    let end = (0.6 * r_outer / STEP) as usize;
    // The levels either side of a rise: windows of 2 % of r_outer (at least 2 px), 1 px clear of it.
    let window = ((0.02 * r_outer / STEP) as usize).max(4);
    if end + window >= n || end < 2 * window + 4 {
        return None;
    }
    let median = |a: usize, b: usize| {
        let mut v: Vec<f64> = profile[a..b]
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .collect();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let scene = median(end, n);
    let dark = profile[..end]
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(f64::INFINITY, f64::min);
    if scene.is_nan() || scene - dark < 15.0 {
        return None;
    }
    let levels: Vec<(f64, f64)> = (0..=end)
        .map(|i| {
            if i < window + 2 {
                (f64::NAN, f64::NAN)
            } else {
                (median(i - 2 - window, i - 2), median(i + 2, i + 2 + window))
            }
        })
        .collect();
    let rise = |i: usize| {
        let (before, after) = levels[i];
        let r = after - before;
        if r.is_finite() && before < scene - 0.2 * (scene - dark) {
            r
        } else {
            0.0
        }
    };
    let strongest = (0..=end).map(rise).fold(0.0, f64::max);
    if strongest < 15.0 {
        return None;
    }
    let outermost = (1..end).rev().find(|&i| {
        rise(i) >= 0.5 * strongest && rise(i) >= rise(i - 1) && rise(i) >= rise(i + 1)
    })?;
    // Sub-sample: where the profile crosses halfway between the two levels, near the rise.
    let (before, after) = levels[outermost];
    let mid = (before + after) / 2.0;
    let lo = outermost.saturating_sub(window);
    let hi = (outermost + window).min(n - 1);
    let crossing = (lo..hi)
        .filter(|&i| profile[i] < mid && profile[i + 1] >= mid)
        .min_by_key(|&i| i.abs_diff(outermost))
        .map_or(outermost as f64, |i| {
            i as f64 + (mid - profile[i]) / (profile[i + 1] - profile[i])
        });
    Some(crossing * STEP)
}

/// For each ray, the rise nearest radius `r` from `c` within max(3 px, 8 % of r): the inner rim's
/// points.
pub fn inner_points(rays: &[RayEdges], c: (f64, f64), r: f64) -> Points {
    nearest(rays, |ray| &ray.rises, c, r, (0.08 * r).max(3.0))
        .into_iter()
        .flatten()
        .map(|e| e.at)
        .collect()
}

/// The points within max(1.5 px, 3 × the median absolute residual) of the circle (c, r).
pub fn keep_inliers(pts: &[(f64, f64)], c: (f64, f64), r: f64) -> Points {
    let res = circle::residuals(pts, c, r);
    let mut abs: Vec<f64> = res.iter().map(|x| x.abs()).collect();
    abs.sort_by(f64::total_cmp);
    let mad = abs.get(abs.len() / 2).copied().unwrap_or(0.0);
    let tol = (3.0 * mad).max(1.5);
    pts.iter()
        .zip(&res)
        .filter(|(_, e)| e.abs() <= tol)
        .map(|(p, _)| *p)
        .collect()
}

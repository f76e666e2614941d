//! Estimating the mirror: centre and radii from a sequence's images.
//!
//! The mirror is the bright disc that stays while the scene moves. The mean of a sample of frames keeps
//! its rims sharp and blurs the scene; rays cast from a first centre guess find, on each ray, the
//! strongest fall from bright to dark (the outer rim) and the strongest rise before it (the inner rim,
//! where the camera's dark reflection ends), to sub-pixel precision. One least-squares fit of two
//! concentric circles, with outliers dropped, gives the centre and both radii; casting again from the new
//! centre and refitting twice settles it.

use super::Calibration;
use crate::{Error, Result};
use image::GrayImage;
use serde::Serialize;
use std::f64::consts::PI;

/// The estimate and how much to trust it.
#[derive(Debug, Clone, Serialize)]
pub struct Estimate {
    /// Mirror centre x (px).
    pub cx: f64,
    /// Mirror centre y (px).
    pub cy: f64,
    /// Inner radius (px).
    pub r_inner: f64,
    /// Outer radius (px).
    pub r_outer: f64,
    /// 0…1: share of rays whose two rim points fit, times the rim contrast and fit quality terms.
    pub confidence: f64,
    /// Share of rays (of both rims) kept by the fit.
    pub inliers: f64,
    /// RMS distance of the kept outer rim points to their circle (px).
    pub rms_outer: f64,
    /// RMS distance of the kept inner rim points to their circle (px).
    pub rms_inner: f64,
    /// Mean brightness of the annulus divided by that of the inner disc and the outside.
    pub contrast: f64,
    /// Frames averaged.
    pub frames: usize,
}

impl Estimate {
    /// As a calibration with a `height × width` panorama.
    pub fn calibration(&self, height: u32, width: u32) -> Calibration {
        Calibration {
            cx: self.cx,
            cy: self.cy,
            r_inner: self.r_inner,
            r_outer: self.r_outer,
            height,
            width,
            theta0_deg: 0.0,
            masks: Vec::new(),
        }
    }
}

/// The mean of equally sized grey frames, as f32.
///
/// # Errors
/// No frames, or frames of different sizes.
pub fn mean_image(frames: &[GrayImage]) -> Result<(u32, u32, Vec<f32>)> {
    let first = frames
        .first()
        .ok_or_else(|| Error::invalid("no frames to calibrate from"))?;
    let (w, h) = first.dimensions();
    let mut sum = vec![0f32; (w * h) as usize];
    for (k, f) in frames.iter().enumerate() {
        if f.dimensions() != (w, h) {
            return Err(Error::invalid(format!(
                "frame {k} is {}×{}, the first {w}×{h}: a sequence's frames must share one size",
                f.width(),
                f.height()
            )));
        }
        for (s, &v) in sum.iter_mut().zip(f.as_raw()) {
            *s += f32::from(v);
        }
    }
    let n = frames.len() as f32;
    sum.iter_mut().for_each(|s| *s /= n);
    Ok((w, h, sum))
}

struct Mean<'a> {
    w: usize,
    h: usize,
    px: &'a [f32],
}

impl Mean<'_> {
    fn at(&self, x: f64, y: f64) -> Option<f64> {
        if x < 0.0 || y < 0.0 || x > (self.w - 1) as f64 || y > (self.h - 1) as f64 {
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
}

/// Otsu's threshold of a histogram of 0..=255 values.
fn otsu(values: &[f32]) -> f64 {
    let mut hist = [0u64; 256];
    for &v in values {
        hist[v.clamp(0.0, 255.0) as usize] += 1;
    }
    let total = values.len() as f64;
    let sum_all: f64 = hist
        .iter()
        .enumerate()
        .map(|(i, &c)| i as f64 * c as f64)
        .sum();
    let (mut w0, mut sum0, mut best, mut best_t) = (0.0, 0.0, -1.0, 0usize);
    for (t, &c) in hist.iter().enumerate() {
        w0 += c as f64;
        sum0 += t as f64 * c as f64;
        let w1 = total - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let (m0, m1) = (sum0 / w0, (sum_all - sum0) / w1);
        let between = w0 * w1 * (m0 - m1).powi(2);
        if between > best {
            best = between;
            best_t = t;
        }
    }
    best_t as f64 + 0.5
}

const RAYS: usize = 720;
const STEP: f64 = 0.5;

/// Points in the image plane (px).
type Points = Vec<(f64, f64)>;

/// Rim points found along rays from `c`: (outer points, inner points).
fn rim_points(m: &Mean, c: (f64, f64)) -> (Points, Points) {
    let mut outer = Vec::with_capacity(RAYS);
    let mut inner = Vec::with_capacity(RAYS);
    let mut profile: Vec<f64> = Vec::with_capacity(1024);
    for k in 0..RAYS {
        let a = 2.0 * PI * k as f64 / RAYS as f64;
        let (dx, dy) = (a.cos(), a.sin());
        profile.clear();
        while let Some(v) = m.at(
            c.0 + dx * STEP * profile.len() as f64,
            c.1 + dy * STEP * profile.len() as f64,
        ) {
            profile.push(v);
        }
        if profile.len() < 16 {
            continue;
        }
        // Central differences over ±1 px.
        let d: Vec<f64> = (0..profile.len())
            .map(|i| {
                if i < 2 || i + 2 >= profile.len() {
                    0.0
                } else {
                    profile[i + 2] - profile[i - 2]
                }
            })
            .collect();
        let Some(o) = (0..d.len()).min_by(|&a, &b| d[a].total_cmp(&d[b])) else {
            continue;
        };
        if d[o] >= -10.0 {
            continue;
        }
        let Some(i) = (2..o.saturating_sub(8)).max_by(|&a, &b| d[a].total_cmp(&d[b])) else {
            continue;
        };
        let refine = |i: usize| -> f64 {
            if i == 0 || i + 1 >= d.len() {
                return i as f64;
            }
            let (a, b, cc) = (d[i - 1], d[i], d[i + 1]);
            let den = a - 2.0 * b + cc;
            if den.abs() < 1e-12 {
                i as f64
            } else {
                i as f64 + 0.5 * (a - cc) / den
            }
        };
        let ro = refine(o) * STEP;
        outer.push((c.0 + dx * ro, c.1 + dy * ro));
        if d[i] > 10.0 {
            let ri = refine(i) * STEP;
            inner.push((c.0 + dx * ri, c.1 + dy * ri));
        }
    }
    (outer, inner)
}

/// Least squares of two concentric circles (Kåsa's algebraic fit with a shared centre):
/// x² + y² = 2a·x + 2b·y + e_k. Returns (a, b, r_outer, r_inner).
fn fit_concentric(outer: &[(f64, f64)], inner: &[(f64, f64)]) -> Option<(f64, f64, f64, f64)> {
    // Normal equations of the unknowns (a, b, e_outer, e_inner).
    let mut ata = [[0f64; 4]; 4];
    let mut atb = [0f64; 4];
    // Centre the coordinates for conditioning.
    let all: Vec<&(f64, f64)> = outer.iter().chain(inner).collect();
    let n = all.len() as f64;
    if outer.len() < 8 || inner.len() < 8 {
        return None;
    }
    let (mx, my) = (
        all.iter().map(|p| p.0).sum::<f64>() / n,
        all.iter().map(|p| p.1).sum::<f64>() / n,
    );
    for (set, pts) in [(2usize, outer), (3usize, inner)] {
        for &(x, y) in pts {
            let (x, y) = (x - mx, y - my);
            let row = [
                2.0 * x,
                2.0 * y,
                if set == 2 { 1.0 } else { 0.0 },
                if set == 3 { 1.0 } else { 0.0 },
            ];
            let rhs = x * x + y * y;
            for r in 0..4 {
                for c in 0..4 {
                    ata[r][c] += row[r] * row[c];
                }
                atb[r] += row[r] * rhs;
            }
        }
    }
    let sol = solve4(ata, atb)?;
    let (a, b) = (sol[0], sol[1]);
    let ro2 = sol[2] + a * a + b * b;
    let ri2 = sol[3] + a * a + b * b;
    (ro2 > 0.0 && ri2 > 0.0).then(|| (a + mx, b + my, ro2.sqrt(), ri2.sqrt()))
}

fn solve4(mut m: [[f64; 4]; 4], mut v: [f64; 4]) -> Option<[f64; 4]> {
    for col in 0..4 {
        let pivot = (col..4).max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs()))?;
        if m[pivot][col].abs() < 1e-12 {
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

fn residuals(pts: &[(f64, f64)], c: (f64, f64), r: f64) -> Vec<f64> {
    pts.iter()
        .map(|p| (p.0 - c.0).hypot(p.1 - c.1) - r)
        .collect()
}

fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::INFINITY
    } else {
        (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
    }
}

/// Keeps the points within max(1.5 px, 3 × the median absolute residual).
fn keep_inliers(pts: &[(f64, f64)], c: (f64, f64), r: f64) -> Vec<(f64, f64)> {
    let res = residuals(pts, c, r);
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

/// Estimates the mirror from grey frames of one camera.
///
/// # Errors
/// When the frames do not show a mirror: too little contrast between the disc and its surroundings,
/// rims that rays do not find, or radii that make no sense — with the figures measured.
pub fn estimate(frames: &[GrayImage]) -> Result<Estimate> {
    let (w, h, px) = mean_image(frames)?;
    let m = Mean {
        w: w as usize,
        h: h as usize,
        px: &px,
    };
    // First guess: the centroid of the bright pixels.
    let t = otsu(&px);
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for (k, &v) in px.iter().enumerate() {
        if f64::from(v) > t {
            sx += (k % w as usize) as f64;
            sy += (k / w as usize) as f64;
            n += 1.0;
        }
    }
    let refuse = |why: String| {
        Error::invalid(format!(
            "these images do not show a catadioptric mirror ({why}); give the calibration by hand (--cx, --cy, --r-inner, --r-outer)"
        ))
    };
    if n < 100.0 {
        return Err(refuse("no bright disc".into()));
    }
    let mut c = (sx / n, sy / n);
    let mut fit = None;
    let mut kept = (Vec::new(), Vec::new());
    for _ in 0..3 {
        let (outer, inner) = rim_points(&m, c);
        let Some(mut f) = fit_concentric(&outer, &inner) else {
            break;
        };
        let (mut o, mut i) = (outer.clone(), inner.clone());
        for _ in 0..3 {
            o = keep_inliers(&outer, (f.0, f.1), f.2);
            i = keep_inliers(&inner, (f.0, f.1), f.3);
            match fit_concentric(&o, &i) {
                Some(g) => f = g,
                None => break,
            }
        }
        c = (f.0, f.1);
        fit = Some(f);
        kept = (o, i);
    }
    let Some((cx, cy, r_outer, r_inner)) = fit else {
        return Err(refuse(
            "no rims found along rays from the bright centre".into(),
        ));
    };
    let inliers = (kept.0.len() + kept.1.len()) as f64 / (2 * RAYS) as f64;
    let (rms_outer, rms_inner) = (
        rms(&residuals(&kept.0, (cx, cy), r_outer)),
        rms(&residuals(&kept.1, (cx, cy), r_inner)),
    );
    // Contrast: the annulus against the inner disc and the ring just outside the mirror.
    let (mut ring, mut ring_n, mut dark, mut dark_n) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (k, &v) in px.iter().enumerate() {
        let (x, y) = ((k % w as usize) as f64, (k / w as usize) as f64);
        let r = (x - cx).hypot(y - cy);
        if r > r_inner + 3.0 && r < r_outer - 3.0 {
            ring += f64::from(v);
            ring_n += 1.0;
        } else if r < r_inner - 3.0 || (r > r_outer + 3.0 && r < r_outer + 25.0) {
            dark += f64::from(v);
            dark_n += 1.0;
        }
    }
    let contrast = (ring / ring_n.max(1.0)) / (dark / dark_n.max(1.0)).max(1.0);
    if !(r_inner >= 3.0 && r_outer > r_inner + 10.0) {
        return Err(refuse(format!(
            "implausible radii: inner {r_inner:.1} px, outer {r_outer:.1} px"
        )));
    }
    if contrast < 1.5 || inliers < 0.5 {
        return Err(refuse(format!(
            "rim contrast {contrast:.2} (need ≥ 1.5), rays fitting both rims {:.0} % (need ≥ 50 %)",
            inliers * 100.0
        )));
    }
    let confidence = inliers.min(1.0)
        * ((contrast - 1.0) / 2.0).clamp(0.0, 1.0)
        * (1.0 - (rms_outer + rms_inner) / 4.0).clamp(0.0, 1.0);
    Ok(Estimate {
        cx,
        cy,
        r_inner,
        r_outer,
        confidence,
        inliers,
        rms_outer,
        rms_inner,
        contrast,
        frames: frames.len(),
    })
}

/// The sensor's temporal noise (grey levels): the median, over the housing just outside the mirror (which
/// never changes), of each pixel's standard deviation across the frames.
pub fn housing_noise(frames: &[GrayImage], calib: &Calibration) -> f64 {
    let Some(first) = frames.first() else {
        return 0.0;
    };
    let (w, h) = first.dimensions();
    let n = frames.len() as f64;
    let mut stds = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let r = (f64::from(x) - calib.cx).hypot(f64::from(y) - calib.cy);
            if r < calib.r_outer + 5.0 || r > calib.r_outer + 20.0 {
                continue;
            }
            let (s, s2) = frames.iter().fold((0.0, 0.0), |(s, s2), f| {
                let v = f64::from(f.get_pixel(x, y).0[0]);
                (s + v, s2 + v * v)
            });
            stds.push((s2 / n - (s / n).powi(2)).max(0.0).sqrt());
        }
    }
    stds.sort_by(f64::total_cmp);
    stds.get(stds.len() / 2).copied().unwrap_or(0.0)
}

/// The parts of the panorama that do not change while the robot moves — its own body — as rectangles.
///
/// Each frame is unwrapped with `calib`; a pixel whose brightness varies by less than `max_std` grey
/// levels across the frames is static. Columns static over ≥ 90 % of their rows become full-height
/// rectangles (a mast); the remaining static pixels group into 4-connected regions of at least 0.2 % of
/// the panorama, each giving its bounding box, and boxes separated only by a full-height rectangle merge.
///
/// # Errors
/// An unusable calibration for these frames.
pub fn static_masks(
    frames: &[GrayImage],
    calib: &Calibration,
    max_std: f64,
) -> Result<Vec<super::MaskRect>> {
    use super::MaskRect;
    let Some(first) = frames.first() else {
        return Ok(Vec::new());
    };
    let map = super::UnwrapMap::new(
        calib,
        first.width(),
        first.height(),
        super::Filter::Bilinear,
    )?;
    let (w, h) = (calib.width as usize, calib.height as usize);
    let (mut sum, mut sum2) = (vec![0f64; w * h], vec![0f64; w * h]);
    for f in frames {
        let rgb = image::DynamicImage::ImageLuma8(f.clone()).to_rgb8();
        let pano = super::unwrap(&rgb, &map);
        for (k, p) in pano.pixels().enumerate() {
            let v = f64::from(p.0[0]);
            sum[k] += v;
            sum2[k] += v * v;
        }
    }
    let n = frames.len() as f64;
    let still: Vec<bool> = (0..w * h)
        .map(|k| (sum2[k] / n - (sum[k] / n).powi(2)).max(0.0).sqrt() < max_std)
        .collect();
    // Full-height runs.
    let full: Vec<bool> = (0..w)
        .map(|x| (0..h).filter(|&y| still[y * w + x]).count() as f64 >= 0.9 * h as f64)
        .collect();
    let mut masks = Vec::new();
    let mut x = 0;
    while x < w {
        if full[x] {
            let start = x;
            while x < w && full[x] {
                x += 1;
            }
            if x - start >= 2 {
                masks.push(MaskRect {
                    x: start as u32,
                    y: 0,
                    w: (x - start) as u32,
                    h: h as u32,
                });
            }
        } else {
            x += 1;
        }
    }
    let columns_masked = |a: usize, b: usize| (a..b).all(|x| full[x]);
    // Remaining static regions.
    let mut seen = vec![false; w * h];
    let mut boxes: Vec<(usize, usize, usize, usize)> = Vec::new();
    let min_size = ((w * h) as f64 * 0.002).max(20.0) as usize;
    for start in 0..w * h {
        if seen[start] || !still[start] || full[start % w] {
            continue;
        }
        let (mut stack, mut count) = (vec![start], 0usize);
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        seen[start] = true;
        while let Some(k) = stack.pop() {
            let (x, y) = (k % w, k / w);
            count += 1;
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            let mut visit = |nk: usize| {
                if !seen[nk] && still[nk] && !full[nk % w] {
                    seen[nk] = true;
                    stack.push(nk);
                }
            };
            if x > 0 {
                visit(k - 1);
            }
            if x + 1 < w {
                visit(k + 1);
            }
            if y > 0 {
                visit(k - w);
            }
            if y + 1 < h {
                visit(k + w);
            }
        }
        if count >= min_size {
            boxes.push((x0, y0, x1 + 1, y1 + 1));
        }
    }
    boxes.sort();
    let mut merged: Vec<(usize, usize, usize, usize)> = Vec::new();
    for b in boxes {
        match merged.last_mut() {
            Some(m) if b.0 >= m.2 && columns_masked(m.2, b.0) && b.1 < m.3 && m.1 < b.3 => {
                *m = (m.0, m.1.min(b.1), b.2.max(m.2), m.3.max(b.3));
            }
            _ => merged.push(b),
        }
    }
    masks.extend(merged.into_iter().map(|(x0, y0, x1, y1)| MaskRect {
        x: x0 as u32,
        y: y0 as u32,
        w: (x1 - x0) as u32,
        h: (y1 - y0) as u32,
    }));
    Ok(masks)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disc(cx: f64, cy: f64, ri: f64, ro: f64, seed: u32) -> GrayImage {
        GrayImage::from_fn(320, 240, |x, y| {
            let r = (f64::from(x) - cx).hypot(f64::from(y) - cy);
            let inside = ((ro + 0.5 - r).min(r - ri + 0.5)).clamp(0.0, 1.0);
            let scene = 120.0
                + 60.0
                    * ((f64::from(x) * 0.3 + f64::from(seed)).sin() * (f64::from(y) * 0.2).cos());
            image::Luma([(12.0 + inside * (scene - 12.0)).round() as u8])
        })
    }

    #[test]
    fn finds_an_off_centre_disc_to_a_fraction_of_a_pixel() {
        let frames: Vec<GrayImage> = (0..8).map(|s| disc(163.4, 117.8, 22.0, 101.5, s)).collect();
        let e = estimate(&frames).unwrap();
        assert!(
            (e.cx - 163.4).abs() < 0.3 && (e.cy - 117.8).abs() < 0.3,
            "{e:?}"
        );
        assert!(
            (e.r_outer - 101.5).abs() < 0.5 && (e.r_inner - 22.0).abs() < 0.5,
            "{e:?}"
        );
        assert!(e.confidence > 0.8, "{e:?}");
    }

    #[test]
    fn refuses_images_without_a_mirror() {
        let noise: Vec<GrayImage> = (0..4)
            .map(|s| {
                GrayImage::from_fn(320, 240, |x, y| {
                    image::Luma([((x * 31 + y * 17 + s * 7) % 256) as u8])
                })
            })
            .collect();
        assert!(
            estimate(&noise)
                .unwrap_err()
                .to_string()
                .contains("do not show a catadioptric mirror")
        );
        let flat = vec![GrayImage::from_pixel(320, 240, image::Luma([128]))];
        assert!(estimate(&flat).is_err());
    }

    #[test]
    fn frames_of_different_sizes_are_an_error() {
        let err = estimate(&[GrayImage::new(10, 10), GrayImage::new(12, 10)])
            .unwrap_err()
            .to_string();
        assert!(err.contains("frame 1 is 12×10"));
    }
}

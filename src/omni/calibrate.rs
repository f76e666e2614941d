//! Estimating the mirror: centre and radii from a sequence's images.
//!
//! The mirror is the bright disc that stays while the scene moves. The mean of a sample of frames keeps
//! its rims sharp and blurs the scene (a single frame works too, with more scene edges to reject).
//! Rays cast from a first centre guess offer, each, the falls into darkness that could be the outer rim
//! (`rims`); the circle that most rays agree on is the outer rim, found by a seeded random search, so a
//! rim that runs out of the frame, scene edges and rings on the housing do not mislead it. The inner rim
//! is where the camera's dark reflection gives way to the scene around the whole circle. One
//! least-squares fit of two concentric circles to both rims' points gives the centre and both radii,
//! holding fixed whatever the user gave; casting again from the new centre and refitting twice settles
//! it. The confidence says how far to trust the result, and `calibrate` refuses a low one.

use super::Calibration;
use super::circle::{self, CX, CY, RI, RO};
use super::rims::{self, Grey, Held};
use crate::{Error, Result};
use image::GrayImage;
use serde::Serialize;

/// Below this confidence `coldforge calibrate` refuses to write the calibration (unless told to accept
/// it) and `unwrap` warns about a file that holds one.
pub const MIN_CONFIDENCE: f64 = 0.5;

/// Values the user gives: the estimate holds each one fixed and estimates the rest.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Hints {
    /// Centre x (px).
    pub cx: Option<f64>,
    /// Centre y (px).
    pub cy: Option<f64>,
    /// Inner radius (px).
    pub r_inner: Option<f64>,
    /// Outer radius (px).
    pub r_outer: Option<f64>,
}

impl Hints {
    fn centre(&self) -> Option<(f64, f64)> {
        Some((self.cx?, self.cy?))
    }

    /// The values given, with the calibration's field names.
    pub fn given(&self) -> Vec<(&'static str, f64)> {
        [
            ("cx", self.cx),
            ("cy", self.cy),
            ("r_inner", self.r_inner),
            ("r_outer", self.r_outer),
        ]
        .into_iter()
        .filter_map(|(n, v)| v.map(|v| (n, v)))
        .collect()
    }
}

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
    /// 0…1: from the rims' support and residuals ([`confidence`], docs/calibration.md); 1 when every
    /// value was given.
    pub confidence: f64,
    /// The values held as given (field names).
    pub held: Vec<&'static str>,
    /// Share of the rays that can see the outer rim (those that reach it inside the frame) whose rim
    /// point fits the circle; None when the outer rim was not estimated.
    pub outer_support: Option<f64>,
    /// Share of the rays whose inner rim point fits; None when the inner radius was given.
    pub inner_support: Option<f64>,
    /// The smaller of the two supports (of the rims estimated).
    pub inliers: f64,
    /// RMS distance of the kept outer rim points to their circle (px); 0 when not estimated.
    pub rms_outer: f64,
    /// RMS distance of the kept inner rim points to their circle (px); 0 when not estimated.
    pub rms_inner: f64,
    /// Mean brightness just inside the outer rim over that just outside it.
    pub contrast_outer: Option<f64>,
    /// Mean brightness just outside the inner rim (the scene) over that just inside it (the camera).
    pub contrast_inner: Option<f64>,
    /// The smaller of the two contrasts (of the rims estimated).
    pub contrast: f64,
    /// Frames averaged.
    pub frames: usize,
}

impl Estimate {
    /// As a calibration with a `height × width` panorama, its confidence recorded.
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
            confidence: Some((self.confidence * 1000.0).round() / 1000.0),
        }
    }

    /// The figures behind the confidence, for messages.
    pub fn figures(&self) -> String {
        let rim = |name: &str, support: Option<f64>, rms: f64, contrast: Option<f64>| match (
            support, contrast,
        ) {
            (Some(s), Some(c)) => format!(
                "{name} rim: {:.0} % of the rays that see it fit, RMS {rms:.2} px, contrast {c:.1}",
                s * 100.0
            ),
            _ => format!("{name} rim: not fitted (its values given)"),
        };
        format!(
            "{}; {}",
            rim(
                "outer",
                self.outer_support,
                self.rms_outer,
                self.contrast_outer
            ),
            rim(
                "inner",
                self.inner_support,
                self.rms_inner,
                self.contrast_inner
            )
        )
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

/// Mean brightness of the pixels (inside the image) whose distance from `c` lies in `a..b`.
fn ring_mean(g: &Grey, c: (f64, f64), a: f64, b: f64) -> f64 {
    let (x0, x1) = (
        (c.0 - b).floor().max(0.0) as usize,
        ((c.0 + b).ceil().max(0.0) as usize).min(g.w - 1),
    );
    let (y0, y1) = (
        (c.1 - b).floor().max(0.0) as usize,
        ((c.1 + b).ceil().max(0.0) as usize).min(g.h - 1),
    );
    let (mut sum, mut n) = (0.0f64, 0.0f64);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let r = (x as f64 - c.0).hypot(y as f64 - c.1);
            if r >= a && r < b {
                sum += f64::from(g.px[y * g.w + x]);
                n += 1.0;
            }
        }
    }
    if n == 0.0 { f64::NAN } else { sum / n }
}

/// The mean brightness in a band just inside the outer rim (c, r) over that in a band just outside it
/// (bands 5 % of the radius wide, at least 6 px, 3 px clear of the rim).
fn outer_contrast(g: &Grey, c: (f64, f64), r: f64) -> f64 {
    let band = (0.05 * r).max(6.0);
    ring_mean(g, c, r - band, r - 3.0) / ring_mean(g, c, r + 3.0, r + band).max(1.0)
}

/// How far to trust a fit (0…1) from the smaller share of rays that agree on a rim (`support`) and the
/// larger RMS residual of the rim points (px). Half the rays that could see a rim agreeing is full
/// support: a robot's mast, a frame's border or padding hides parts of a real rim, while a circle that
/// scene edges agree on by chance gathers far fewer. The residual counts at the scale of COLD's mirror
/// (r_outer ≈ 212 px), so a pixel on a large frame weighs less than on a small one; 2 px there is no
/// fit at all.
pub fn confidence(support: f64, rms: f64, r_outer: f64) -> f64 {
    let rms_scaled = rms * 212.0 / r_outer;
    (support / 0.5).clamp(0.0, 1.0) * (1.0 - rms_scaled / 2.0).clamp(0.0, 1.0)
}

/// Estimates the mirror from grey frames of one camera, holding the values in `hints` fixed.
///
/// # Errors
/// When the frames do not show a mirror: no rim that rays agree on, too little contrast across a rim
/// that was estimated, or radii that make no sense — with the figures measured and what to give by hand.
pub fn estimate(frames: &[GrayImage], hints: &Hints) -> Result<Estimate> {
    let (w, h, px) = mean_image(frames)?;
    let g = Grey {
        w: w as usize,
        h: h as usize,
        px: &px,
    };
    let held_names: Vec<&'static str> = hints.given().iter().map(|(n, _)| *n).collect();
    let given: Vec<String> = hints
        .given()
        .iter()
        .map(|(n, v)| format!("{n} = {v}"))
        .collect();
    let refuse = |why: String| {
        if given.is_empty() {
            Error::invalid(format!(
                "these images do not show a catadioptric mirror ({why}); give the calibration by hand (⟨cx⟩, ⟨cy⟩, ⟨r_inner⟩, ⟨r_outer⟩)"
            ))
        } else {
            Error::invalid(format!(
                "no mirror fits these images with {} held as given ({why}); check the values you gave, or leave them out to estimate them",
                given.join(", ")
            ))
        }
    };
    if let (Some(cx), Some(cy), Some(r_inner), Some(r_outer)) =
        (hints.cx, hints.cy, hints.r_inner, hints.r_outer)
    {
        return Ok(Estimate {
            cx,
            cy,
            r_inner,
            r_outer,
            confidence: 1.0,
            held: held_names,
            outer_support: None,
            inner_support: None,
            inliers: 1.0,
            rms_outer: 0.0,
            rms_inner: 0.0,
            contrast_outer: None,
            contrast_inner: None,
            contrast: f64::INFINITY,
            frames: frames.len(),
        });
    }
    // First guess: the centroid of the bright pixels (or the centre given).
    let t = otsu(&px);
    let (mut sx, mut sy, mut n) = (0.0f64, 0.0f64, 0.0f64);
    for (k, &v) in px.iter().enumerate() {
        if f64::from(v) > t {
            sx += (k % g.w) as f64;
            sy += (k / g.w) as f64;
            n += 1.0;
        }
    }
    if n < 100.0 && hints.centre().is_none() {
        return Err(refuse("no bright disc".into()));
    }
    let held = Held {
        centre: hints.centre(),
        r_outer: hints.r_outer,
    };
    let fixed = [
        hints.cx.is_some(),
        hints.cy.is_some(),
        hints.r_outer.is_some(),
        hints.r_inner.is_some(),
    ];
    // The outer rim is looked for unless both the centre and its radius are given; it is *seen* unless it
    // lies out of view with its radius given (the centre then comes from the camera's reflection).
    let estimate_outer = held.centre.is_none() || held.r_outer.is_none();
    let mut outer_seen = estimate_outer;
    let estimate_inner = hints.r_inner.is_none();
    let mut m = [
        hints.cx.unwrap_or(sx / n.max(1.0)),
        hints.cy.unwrap_or(sy / n.max(1.0)),
        hints.r_outer.unwrap_or(0.0),
        hints.r_inner.unwrap_or(0.0),
    ];
    let (mut outer, mut inner) = (Vec::new(), Vec::new());
    for _ in 0..3 {
        let rays = rims::cast(&g, (m[CX], m[CY]), t);
        if outer_seen {
            // A rim is a step into darkness all along it, not an arc of scene edges that happens to fit.
            let found = rims::outer_rim(&g, &rays, held)
                .filter(|((x, y, r), _)| outer_contrast(&g, (*x, *y), *r) >= 1.5);
            let rim = match found {
                Some(rim) => Some(rim),
                None if hints.r_outer.is_some() && estimate_inner => {
                    // The rim is out of view, its radius given: the camera's reflection centres the
                    // mirror instead, and only the inner rim is fitted from here on.
                    let ((x, y, _), _) = rims::reflection_rim(&g, &rays, m[RO]).ok_or_else(|| {
                        refuse(format!(
                            "neither the rim nor the camera's reflection shows around ({:.0}, {:.0})",
                            m[CX], m[CY]
                        ))
                    })?;
                    outer_seen = false;
                    outer.clear();
                    m[CX] = hints.cx.unwrap_or(x);
                    m[CY] = hints.cy.unwrap_or(y);
                    None
                }
                None => {
                    return Err(refuse(format!(
                        "no rim that a fifth of the rays from ({:.0}, {:.0}) agree on; if the mirror's rim \
                         lies outside the frame, give ⟨r_outer⟩ and the centre is found from the camera's \
                         reflection",
                        m[CX], m[CY]
                    )));
                }
            };
            if let Some(((x, y, r), support)) = rim {
                let start = [
                    hints.cx.unwrap_or(x),
                    hints.cy.unwrap_or(y),
                    hints.r_outer.unwrap_or(r),
                    m[RI],
                ];
                let only_outer = [fixed[CX], fixed[CY], fixed[RO], true];
                let fit = circle::fit_concentric(&support, &[], start, only_outer).unwrap_or(start);
                outer = rims::keep_inliers(&support, (fit[CX], fit[CY]), fit[RO]);
                m = circle::fit_concentric(&outer, &[], fit, only_outer).unwrap_or(fit);
            }
        }
        if estimate_inner {
            let c = (m[CX], m[CY]);
            let Some(r) = rims::inner_radius(&g, c, m[RO]) else {
                return Err(refuse(
                    "no dark camera reflection at the centre: give ⟨r_inner⟩".into(),
                ));
            };
            inner = rims::keep_inliers(&rims::inner_points(&rays, c, r), c, r);
            m[RI] = r;
        }
        if let Some(joint) = circle::fit_concentric(&outer, &inner, m, fixed) {
            m = joint;
        }
        if outer_seen {
            outer = rims::keep_inliers(&outer, (m[CX], m[CY]), m[RO]);
        }
        if estimate_inner {
            inner = rims::keep_inliers(&inner, (m[CX], m[CY]), m[RI]);
        }
    }
    let c = (m[CX], m[CY]);
    let (cx, cy, r_outer, r_inner) = (m[CX], m[CY], m[RO], m[RI]);
    if !(r_inner >= 3.0 && r_outer > r_inner + 10.0) {
        let why = format!(
            "r_inner {r_inner:.1} px, r_outer {r_outer:.1} px (need r_inner ≥ 3 and r_outer > r_inner + 10)"
        );
        return Err(if fixed[RO] || fixed[RI] {
            Error::invalid(format!(
                "the radii do not fit together: {why}, with {} as given and the rest estimated",
                held_names.join(", ")
            ))
        } else {
            refuse(format!("implausible radii: {why}"))
        });
    }
    let support = |pts: &[(f64, f64)], r: f64| {
        (pts.len() as f64 / rims::visible_rays(&g, c, r).max(1) as f64).min(1.0)
    };
    let outer_support = outer_seen.then(|| support(&outer, r_outer));
    let inner_support = estimate_inner.then(|| support(&inner, r_inner));
    let rms_of = |pts: &[(f64, f64)], r: f64| {
        if pts.is_empty() {
            0.0
        } else {
            circle::rms(&circle::residuals(pts, c, r))
        }
    };
    let (rms_outer, rms_inner) = (rms_of(&outer, r_outer), rms_of(&inner, r_inner));
    let contrast_outer = outer_seen.then(|| outer_contrast(&g, c, r_outer));
    let band_i = (0.15 * r_inner).max(4.0);
    let contrast_inner = estimate_inner.then(|| {
        ring_mean(&g, c, r_inner + 3.0, r_inner + band_i)
            / ring_mean(&g, c, (r_inner - band_i).max(0.0), r_inner - 3.0).max(1.0)
    });
    let low = |v: Option<f64>| v.is_some_and(|c| c.is_nan() || c < 1.5);
    if low(contrast_outer) || low(contrast_inner) {
        let show = |v: Option<f64>| v.map_or("given".into(), |c| format!("{c:.2}"));
        return Err(refuse(format!(
            "rim contrast {} outer, {} inner (need ≥ 1.5 across each rim estimated)",
            show(contrast_outer),
            show(contrast_inner)
        )));
    }
    let smallest =
        |a: Option<f64>, b: Option<f64>| a.into_iter().chain(b).fold(f64::INFINITY, f64::min);
    let inliers = smallest(outer_support, inner_support);
    let contrast = smallest(contrast_outer, contrast_inner);
    let confidence = confidence(inliers, rms_outer.max(rms_inner), r_outer);
    Ok(Estimate {
        cx,
        cy,
        r_inner,
        r_outer,
        confidence,
        held: held_names,
        outer_support,
        inner_support,
        inliers,
        rms_outer,
        rms_inner,
        contrast_outer,
        contrast_inner,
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
        let e = estimate(&frames, &Hints::default()).unwrap();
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
            estimate(&noise, &Hints::default())
                .unwrap_err()
                .to_string()
                .contains("do not show a catadioptric mirror")
        );
        let flat = vec![GrayImage::from_pixel(320, 240, image::Luma([128]))];
        assert!(estimate(&flat, &Hints::default()).is_err());
    }

    #[test]
    fn frames_of_different_sizes_are_an_error() {
        let err = estimate(
            &[GrayImage::new(10, 10), GrayImage::new(12, 10)],
            &Hints::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("frame 1 is 12×10"));
    }
}

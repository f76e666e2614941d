//! Unwrapping: omni image → panorama through a precomputed sampling map.
//!
//! Geometry (docs/cold.md, "Panoramas"): panorama row `i` samples radius `r_outer − (r_outer − r_inner)·i/(H−1)`,
//! column `j` the image angle `θ = θ0 − 2π·j/W`; the source point is `(cx + r·cos θ, cy + r·sin θ)`, where
//! integer coordinates are pixel centres. The map is built once per calibration and image size and holds,
//! for every output pixel, its source taps and fixed-point weights; applying it is a gather.

use super::Calibration;
use crate::{Error, Result};
use image::RgbImage;
use std::f64::consts::PI;

/// How each output pixel is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Filter {
    /// Bilinear interpolation at the pixel's centre (like OpenCV's INTER_LINEAR).
    #[default]
    Bilinear,
    /// The mean of bilinear samples spread over the pixel's footprint in the source (radius × angle), so
    /// the undersampled outer ring does not alias.
    Area,
}

/// Weights are fixed point with this many fractional bits; the weights of a pixel sum to exactly 1.
/// 14 bits keep every weight within an i16, which the vector path multiplies with.
const WEIGHT_BITS: u32 = 14;
const ONE: u32 = 1 << WEIGHT_BITS;

/// A precomputed sampling map from a `src_width × src_height` omni image to a panorama.
#[derive(Debug, Clone)]
pub struct UnwrapMap {
    src_width: u32,
    src_height: u32,
    width: u32,
    height: u32,
    filter: Filter,
    /// Per output pixel, the range of its taps in `taps` (area filter).
    starts: Vec<u32>,
    /// (byte offset of the source pixel, weight) (area filter).
    taps: Vec<(u32, u16)>,
    /// Per output pixel, a 2 × 2 block of source pixels and its weights (bilinear filter).
    quads: Vec<Quad>,
}

/// A bilinear sample: the byte offset of the top-left pixel of a 2 × 2 source block and the weights of
/// its pixels (top-left, top-right, bottom-left, bottom-right). Near the image border the block is moved
/// inside and the weights of pixels outside the image are zero (black).
#[derive(Debug, Clone, Copy)]
struct Quad {
    base: u32,
    w: [u16; 4],
}

impl Calibration {
    /// Checks that the calibration can unwrap a `src_width × src_height` image.
    ///
    /// # Errors
    /// A message naming the bad field: radius ≤ 0, inner ≥ outer, a centre far outside the image,
    /// a panorama size of zero, non-finite numbers.
    pub fn validate(&self, src_width: u32, src_height: u32) -> Result<()> {
        let fields = [
            ("cx", self.cx),
            ("cy", self.cy),
            ("r_inner", self.r_inner),
            ("r_outer", self.r_outer),
            ("theta0_deg", self.theta0_deg),
        ];
        if let Some((name, v)) = fields.iter().find(|(_, v)| !v.is_finite()) {
            return Err(Error::invalid(format!(
                "calibration field `{name}` is {v}, not a finite number"
            )));
        }
        if self.r_inner <= 0.0 || self.r_outer <= 0.0 {
            return Err(Error::invalid(format!(
                "calibration radii must be positive (r_inner = {}, r_outer = {})",
                self.r_inner, self.r_outer
            )));
        }
        if self.r_inner >= self.r_outer {
            return Err(Error::invalid(format!(
                "calibration r_inner ({}) must be smaller than r_outer ({})",
                self.r_inner, self.r_outer
            )));
        }
        let (w, h) = (f64::from(src_width), f64::from(src_height));
        if self.cx < -0.25 * w || self.cx > 1.25 * w || self.cy < -0.25 * h || self.cy > 1.25 * h {
            return Err(Error::invalid(format!(
                "calibration centre ({}, {}) is far outside the {src_width}×{src_height} image; check cx and cy",
                self.cx, self.cy
            )));
        }
        if self.width < 2 || self.height < 1 {
            return Err(Error::invalid(format!(
                "panorama size {}×{} is too small (at least 1×2)",
                self.height, self.width
            )));
        }
        if u64::from(self.width) * u64::from(self.height) > 1 << 26 {
            return Err(Error::invalid(format!(
                "panorama size {}×{} is too large",
                self.height, self.width
            )));
        }
        Ok(())
    }

    /// The source point of panorama pixel (column `j`, row `i`), fractional indices allowed.
    pub fn source_point(&self, j: f64, i: f64) -> (f64, f64) {
        let r = self.radius(i);
        let theta = self.theta0_deg.to_radians() - 2.0 * PI * j / f64::from(self.width);
        (self.cx + r * theta.cos(), self.cy + r * theta.sin())
    }

    fn radius(&self, i: f64) -> f64 {
        let step = if self.height > 1 {
            (self.r_outer - self.r_inner) / f64::from(self.height - 1)
        } else {
            0.0
        };
        self.r_outer - step * i
    }
}

impl UnwrapMap {
    /// Builds the map for `calib` and a source of `src_width × src_height`.
    ///
    /// # Errors
    /// An invalid calibration (see [`Calibration::validate`]).
    pub fn new(
        calib: &Calibration,
        src_width: u32,
        src_height: u32,
        filter: Filter,
    ) -> Result<UnwrapMap> {
        calib.validate(src_width, src_height)?;
        if src_width < 2 || src_height < 2 {
            return Err(Error::invalid(format!(
                "a {src_width}×{src_height} source is too small to unwrap"
            )));
        }
        let (w, h) = (calib.width, calib.height);
        if filter == Filter::Bilinear {
            let mut quads = Vec::with_capacity((w * h) as usize);
            for i in 0..h {
                for j in 0..w {
                    let (x, y) = calib.source_point(f64::from(j), f64::from(i));
                    quads.push(quad(x, y, src_width, src_height));
                }
            }
            return Ok(UnwrapMap {
                src_width,
                src_height,
                width: w,
                height: h,
                filter,
                starts: Vec::new(),
                taps: Vec::new(),
                quads,
            });
        }
        let mut starts = Vec::with_capacity((w * h + 1) as usize);
        let mut taps: Vec<(u32, u16)> = Vec::with_capacity((w * h * 4) as usize);
        let mut acc: Vec<(u32, f64)> = Vec::with_capacity(64);
        let radial_step = if h > 1 {
            (calib.r_outer - calib.r_inner) / f64::from(h - 1)
        } else {
            1.0
        };
        for i in 0..h {
            // Sub-samples per pixel for the area filter: enough to step about half a source pixel.
            let r = calib.radius(f64::from(i));
            let (n_theta, n_r) = match filter {
                Filter::Bilinear => (1, 1),
                Filter::Area => (
                    ((2.0 * PI * r / f64::from(w)) * 2.0)
                        .ceil()
                        .clamp(1.0, 16.0) as u32,
                    (radial_step * 2.0).ceil().clamp(1.0, 16.0) as u32,
                ),
            };
            for j in 0..w {
                starts.push(taps.len() as u32);
                acc.clear();
                let share = 1.0 / f64::from(n_theta * n_r);
                for a in 0..n_theta {
                    for b in 0..n_r {
                        let dj = (f64::from(a) + 0.5) / f64::from(n_theta) - 0.5;
                        let di = (f64::from(b) + 0.5) / f64::from(n_r) - 0.5;
                        let (x, y) = calib.source_point(f64::from(j) + dj, f64::from(i) + di);
                        bilinear_taps(x, y, src_width, src_height, share, &mut acc);
                    }
                }
                push_fixed(&mut acc, &mut taps);
            }
        }
        starts.push(taps.len() as u32);
        Ok(UnwrapMap {
            src_width,
            src_height,
            width: w,
            height: h,
            filter,
            starts,
            taps,
            quads: Vec::new(),
        })
    }

    /// Panorama size (width, height).
    pub fn dimensions(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The source size the map was built for.
    pub fn source_dimensions(&self) -> (u32, u32) {
        (self.src_width, self.src_height)
    }

    /// The filter.
    pub fn filter(&self) -> Filter {
        self.filter
    }

    /// Source pixels read per output pixel on average (4 for bilinear).
    pub fn mean_taps(&self) -> f64 {
        match self.filter {
            Filter::Bilinear => 4.0,
            Filter::Area => self.taps.len() as f64 / f64::from(self.width * self.height),
        }
    }
}

/// The bilinear quad of source point (x, y) in a `sw × sh` image (sw, sh ≥ 2).
fn quad(x: f64, y: f64, sw: u32, sh: u32) -> Quad {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (x0, y0) = (x0 as i64, y0 as i64);
    // Keep the block inside the image; pixels outside get no weight.
    let bx = x0.clamp(0, i64::from(sw) - 2);
    let by = y0.clamp(0, i64::from(sh) - 2);
    let mut wf = [0f64; 4];
    for (dx, dy, wgt) in bilinear_weights(fx, fy) {
        let (px, py) = (x0 + dx, y0 + dy);
        if px < 0 || py < 0 || px >= i64::from(sw) || py >= i64::from(sh) {
            continue;
        }
        let slot = ((py - by) * 2 + (px - bx)) as usize;
        wf[slot] += wgt;
    }
    let mut acc: Vec<(u32, f64)> = (0..4u32).map(|k| (k, wf[k as usize])).collect();
    let mut fixed = Vec::with_capacity(4);
    push_fixed(&mut acc, &mut fixed);
    let mut w = [0u16; 4];
    for (k, f) in fixed {
        w[k as usize] = f;
    }
    Quad {
        base: ((by as u32) * sw + bx as u32) * 3,
        w,
    }
}

/// The four bilinear neighbours of a point at fraction (fx, fy) past pixel (x0, y0): their offsets from
/// it and their weights.
fn bilinear_weights(fx: f64, fy: f64) -> [(i64, i64, f64); 4] {
    [
        (0, 0, (1.0 - fx) * (1.0 - fy)),
        (1, 0, fx * (1.0 - fy)),
        (0, 1, (1.0 - fx) * fy),
        (1, 1, fx * fy),
    ]
}

/// Adds the four bilinear taps of (x, y), each scaled by `share`, merging repeated pixels; taps outside
/// the image are left out (black).
fn bilinear_taps(x: f64, y: f64, sw: u32, sh: u32, share: f64, acc: &mut Vec<(u32, f64)>) {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (x0, y0) = (x0 as i64, y0 as i64);
    for (dx, dy, wgt) in bilinear_weights(fx, fy) {
        let (px, py) = (x0 + dx, y0 + dy);
        if wgt <= 0.0 || px < 0 || py < 0 || px >= i64::from(sw) || py >= i64::from(sh) {
            continue;
        }
        let offset = ((py as u32) * sw + px as u32) * 3;
        match acc.iter_mut().find(|t| t.0 == offset) {
            Some(t) => t.1 += wgt * share,
            None => acc.push((offset, wgt * share)),
        }
    }
}

/// Converts float weights to fixed point. When all taps are inside, the weights sum to exactly 1 (the
/// rounding remainder goes to the largest weight); taps outside the image simply lower the sum (black).
fn push_fixed(acc: &mut [(u32, f64)], taps: &mut Vec<(u32, u16)>) {
    acc.sort_by_key(|t| t.0);
    let total: f64 = acc.iter().map(|t| t.1).sum();
    let target = (total * f64::from(ONE)).round() as i64;
    let mut fixed: Vec<i64> = acc
        .iter()
        .map(|t| (t.1 * f64::from(ONE)).round() as i64)
        .collect();
    let diff = target - fixed.iter().sum::<i64>();
    if let Some(k) = (0..fixed.len()).max_by(|&a, &b| acc[a].1.total_cmp(&acc[b].1)) {
        fixed[k] += diff;
    }
    for (t, f) in acc.iter().zip(fixed) {
        if f > 0 {
            taps.push((t.0, f.min(i64::from(ONE)) as u16));
        }
    }
}

/// Unwraps `src` into a new panorama.
///
/// # Panics
/// If `src` is not the size the map was built for (check [`UnwrapMap::source_dimensions`]).
#[must_use = "the function returns the panorama"]
pub fn unwrap(src: &RgbImage, map: &UnwrapMap) -> RgbImage {
    let mut out = RgbImage::new(map.width, map.height);
    unwrap_into(src, map, &mut out);
    out
}

/// Unwraps `src` into `out`, reusing its buffer (resized if needed).
///
/// # Panics
/// If `src` is not the size the map was built for.
pub fn unwrap_into(src: &RgbImage, map: &UnwrapMap, out: &mut RgbImage) {
    assert_eq!(
        src.dimensions(),
        (map.src_width, map.src_height),
        "the map was built for another source size"
    );
    if out.dimensions() != (map.width, map.height) {
        *out = RgbImage::new(map.width, map.height);
    }
    let s = src.as_raw().as_slice();
    let dst: &mut [u8] = out;
    let round = ONE / 2;
    if map.filter == Filter::Bilinear {
        #[cfg(target_arch = "x86_64")]
        if crate::simd::sse41() {
            // SAFETY: the CPU supports SSE4.1 (checked just above).
            unsafe { sse41::bilinear(s, map.src_width as usize * 3, &map.quads, dst) };
            return;
        }
        bilinear_scalar(s, map.src_width as usize * 3, &map.quads, dst);
        return;
    }
    for (p, px) in dst.chunks_exact_mut(3).enumerate() {
        let (a, b) = (map.starts[p] as usize, map.starts[p + 1] as usize);
        let (mut r, mut g, mut bl) = (round, round, round);
        for &(off, w) in &map.taps[a..b] {
            let o = off as usize;
            let w = u32::from(w);
            r += w * u32::from(s[o]);
            g += w * u32::from(s[o + 1]);
            bl += w * u32::from(s[o + 2]);
        }
        px[0] = (r >> WEIGHT_BITS) as u8;
        px[1] = (g >> WEIGHT_BITS) as u8;
        px[2] = (bl >> WEIGHT_BITS) as u8;
    }
}

/// The bilinear blend, one pixel at a time; the reference the vector path must equal bit for bit.
fn bilinear_scalar(s: &[u8], stride: usize, quads: &[Quad], dst: &mut [u8]) {
    let round = ONE / 2;
    for (q, px) in quads.iter().zip(dst.chunks_exact_mut(3)) {
        let o = q.base as usize;
        let (top, bottom) = (&s[o..o + 6], &s[o + stride..o + stride + 6]);
        let w = q.w.map(u32::from);
        for c in 0..3 {
            let v = w[0] * u32::from(top[c])
                + w[1] * u32::from(top[3 + c])
                + w[2] * u32::from(bottom[c])
                + w[3] * u32::from(bottom[3 + c]);
            px[c] = ((v + round) >> WEIGHT_BITS) as u8;
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod sse41 {
    //! The bilinear blend with SSE4.1: per pixel, two 8-byte loads (the top and bottom pixel pairs),
    //! a shuffle that pairs each channel of the left and right pixel, and `pmaddwd` with the two weights;
    //! the same integer arithmetic as the scalar path, so the same bytes.
    use super::{Quad, WEIGHT_BITS};
    use std::arch::x86_64::*;

    /// # Safety
    /// The CPU must support SSE4.1.
    #[target_feature(enable = "sse4.1")]
    pub(super) unsafe fn bilinear(s: &[u8], stride: usize, quads: &[Quad], dst: &mut [u8]) {
        // Bytes r0 g0 b0 r1 g1 b1 → r0 r1 g0 g1 b0 b1 (the last two lanes are zeroed).
        let pair = _mm_setr_epi8(0, 3, 1, 4, 2, 5, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1);
        let round = _mm_set1_epi32(1 << (WEIGHT_BITS - 1));
        for (q, px) in quads.iter().zip(dst.chunks_exact_mut(3)) {
            let o = q.base as usize;
            let w = q.w;
            if o + stride + 8 > s.len() {
                super::bilinear_scalar(s, stride, std::slice::from_ref(q), px);
                continue;
            }
            let top8: [u8; 8] = s[o..o + 8].try_into().expect("8 bytes");
            let bottom8: [u8; 8] = s[o + stride..o + stride + 8].try_into().expect("8 bytes");
            let top = _mm_cvtepu8_epi16(_mm_shuffle_epi8(
                _mm_set_epi64x(0, i64::from_le_bytes(top8)),
                pair,
            ));
            let bottom = _mm_cvtepu8_epi16(_mm_shuffle_epi8(
                _mm_set_epi64x(0, i64::from_le_bytes(bottom8)),
                pair,
            ));
            let wt = _mm_set1_epi32((i32::from(w[1]) << 16) | i32::from(w[0]));
            let wb = _mm_set1_epi32((i32::from(w[3]) << 16) | i32::from(w[2]));
            let sum = _mm_add_epi32(
                _mm_add_epi32(_mm_madd_epi16(top, wt), _mm_madd_epi16(bottom, wb)),
                round,
            );
            let v = _mm_srli_epi32::<{ WEIGHT_BITS as i32 }>(sum);
            px[0] = _mm_extract_epi32::<0>(v) as u8;
            px[1] = _mm_extract_epi32::<1>(v) as u8;
            px[2] = _mm_extract_epi32::<2>(v) as u8;
        }
    }
}

/// Paints the calibration's mask rectangles black.
pub fn apply_masks(pano: &mut RgbImage, calib: &Calibration) {
    let (w, h) = pano.dimensions();
    for m in &calib.masks {
        for y in m.y.min(h)..(m.y.saturating_add(m.h)).min(h) {
            for x in m.x.min(w)..(m.x.saturating_add(m.w)).min(w) {
                pano.put_pixel(x, y, image::Rgb([0, 0, 0]));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn calib() -> Calibration {
        Calibration {
            cx: 50.3,
            cy: 40.7,
            r_inner: 8.0,
            r_outer: 30.0,
            height: 12,
            width: 64,
            theta0_deg: 0.0,
            masks: vec![],
            confidence: None,
        }
    }

    #[test]
    fn bad_calibrations_are_rejected_by_field() {
        let e = |c: Calibration| {
            UnwrapMap::new(&c, 100, 80, Filter::Bilinear)
                .unwrap_err()
                .to_string()
        };
        let cases = [
            (
                Calibration {
                    r_inner: 0.0,
                    ..calib()
                },
                "positive",
            ),
            (
                Calibration {
                    r_inner: 40.0,
                    ..calib()
                },
                "smaller than r_outer",
            ),
            (
                Calibration {
                    cx: 900.0,
                    ..calib()
                },
                "far outside",
            ),
            (
                Calibration {
                    width: 1,
                    ..calib()
                },
                "too small",
            ),
            (
                Calibration {
                    cy: f64::NAN,
                    ..calib()
                },
                "`cy`",
            ),
        ];
        for (c, expected) in cases {
            let message = e(c);
            assert!(message.contains(expected), "{message}");
        }
    }

    #[test]
    fn a_flat_image_unwraps_flat_and_weights_sum_to_one() {
        let src = RgbImage::from_pixel(100, 80, image::Rgb([200, 100, 7]));
        for filter in [Filter::Bilinear, Filter::Area] {
            let map = UnwrapMap::new(&calib(), 100, 80, filter).unwrap();
            let pano = unwrap(&src, &map);
            assert!(pano.pixels().all(|p| p.0 == [200, 100, 7]), "{filter:?}");
        }
    }

    #[test]
    fn bilinear_matches_a_direct_evaluation() {
        // A smooth ramp: bilinear interpolation reproduces it exactly (up to fixed-point rounding).
        let src = RgbImage::from_fn(100, 80, |x, y| {
            image::Rgb([(x * 2) as u8, (y * 3) as u8, 128])
        });
        let c = calib();
        let map = UnwrapMap::new(&c, 100, 80, Filter::Bilinear).unwrap();
        let pano = unwrap(&src, &map);
        for (j, i, p) in pano.enumerate_pixels() {
            let (x, y) = c.source_point(f64::from(j), f64::from(i));
            assert!((f64::from(p.0[0]) - 2.0 * x).abs() <= 0.51, "({j},{i})");
            assert!((f64::from(p.0[1]) - 3.0 * y).abs() <= 0.51, "({j},{i})");
        }
        // Row 0 is the outer radius, column 0 at +x (3 o'clock), column W/4 at −90° (up on screen).
        let (x, y) = c.source_point(0.0, 0.0);
        assert!((x - 80.3).abs() < 1e-9 && (y - 40.7).abs() < 1e-9);
        let (x, y) = c.source_point(16.0, 11.0);
        assert!((x - 50.3).abs() < 1e-9 && (y - 32.7).abs() < 1e-9);
    }

    #[test]
    fn samples_outside_the_source_are_black() {
        let src = RgbImage::from_pixel(100, 80, image::Rgb([255, 255, 255]));
        let c = Calibration {
            cx: 5.0,
            cy: 40.0,
            ..calib()
        };
        let pano = unwrap(
            &src,
            &UnwrapMap::new(&c, 100, 80, Filter::Bilinear).unwrap(),
        );
        // Column W/2 looks left (θ = π): 5 − 30 < 0, outside.
        assert_eq!(pano.get_pixel(32, 0).0, [0, 0, 0]);
        assert_eq!(pano.get_pixel(0, 0).0, [255, 255, 255]);
    }

    #[test]
    fn the_vector_path_equals_the_scalar_path() {
        let src = RgbImage::from_fn(100, 80, |x, y| {
            let h = crate::seed::mix64(u64::from(x * 131 + y));
            image::Rgb([h as u8, (h >> 8) as u8, (h >> 16) as u8])
        });
        for c in [
            calib(),
            Calibration {
                cx: 3.0,
                cy: 77.5,
                r_outer: 40.0,
                ..calib()
            },
        ] {
            let map = UnwrapMap::new(&c, 100, 80, Filter::Bilinear).unwrap();
            let fast = unwrap(&src, &map);
            let mut slow = vec![0u8; fast.as_raw().len()];
            bilinear_scalar(src.as_raw(), 300, &map.quads, &mut slow);
            assert_eq!(fast.as_raw(), &slow);
        }
    }

    #[test]
    fn into_reuses_and_resizes_the_buffer() {
        let src = RgbImage::from_pixel(100, 80, image::Rgb([9, 9, 9]));
        let map = UnwrapMap::new(&calib(), 100, 80, Filter::Bilinear).unwrap();
        let mut out = RgbImage::new(3, 3);
        unwrap_into(&src, &map, &mut out);
        assert_eq!(out.dimensions(), (64, 12));
    }
}

//! Unwrapping: omni image → panorama through a precomputed sampling map.
//!
//! Geometry (`shared/spec/cold.md`): panorama row `i` samples radius `r_outer − (r_outer − r_inner)·i/(H−1)`,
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
const WEIGHT_BITS: u32 = 15;
const ONE: u32 = 1 << WEIGHT_BITS;

/// A precomputed sampling map from a `src_width × src_height` omni image to a panorama.
#[derive(Debug, Clone)]
pub struct UnwrapMap {
    src_width: u32,
    src_height: u32,
    width: u32,
    height: u32,
    filter: Filter,
    /// Per output pixel, the range of its taps in `taps`.
    starts: Vec<u32>,
    /// (byte offset of the source pixel, weight).
    taps: Vec<(u32, u16)>,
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
        let (w, h) = (calib.width, calib.height);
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

    /// Taps per output pixel on average (4 for bilinear inside the image).
    pub fn mean_taps(&self) -> f64 {
        self.taps.len() as f64 / f64::from(self.width * self.height)
    }
}

/// Adds the four bilinear taps of (x, y), each scaled by `share`, merging repeated pixels; taps outside
/// the image are left out (black).
fn bilinear_taps(x: f64, y: f64, sw: u32, sh: u32, share: f64, acc: &mut Vec<(u32, f64)>) {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (x0, y0) = (x0 as i64, y0 as i64);
    for (dx, dy, wgt) in [
        (0, 0, (1.0 - fx) * (1.0 - fy)),
        (1, 0, fx * (1.0 - fy)),
        (0, 1, (1.0 - fx) * fy),
        (1, 1, fx * fy),
    ] {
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
        }
    }

    #[test]
    fn bad_calibrations_are_rejected_by_field() {
        let e = |c: Calibration| {
            UnwrapMap::new(&c, 100, 80, Filter::Bilinear)
                .unwrap_err()
                .to_string()
        };
        assert!(
            e(Calibration {
                r_inner: 0.0,
                ..calib()
            })
            .contains("positive")
        );
        assert!(
            e(Calibration {
                r_inner: 40.0,
                ..calib()
            })
            .contains("smaller than r_outer")
        );
        assert!(
            e(Calibration {
                cx: 900.0,
                ..calib()
            })
            .contains("far outside")
        );
        assert!(
            e(Calibration {
                width: 1,
                ..calib()
            })
            .contains("too small")
        );
        assert!(
            e(Calibration {
                cy: f64::NAN,
                ..calib()
            })
            .contains("`cy`")
        );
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
    fn into_reuses_and_resizes_the_buffer() {
        let src = RgbImage::from_pixel(100, 80, image::Rgb([9, 9, 9]));
        let map = UnwrapMap::new(&calib(), 100, 80, Filter::Bilinear).unwrap();
        let mut out = RgbImage::new(3, 3);
        unwrap_into(&src, &map, &mut out);
        assert_eq!(out.dimensions(), (64, 12));
    }
}

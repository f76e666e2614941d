//! Local light shapes: a light (or a shadow) on a small patch, fading from its centre to its edge,
//! wrapping across the panorama's seam.

use image::RgbImage;
use serde::{Deserialize, Serialize};

/// The shape of a light patch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// A light bulb: `t = sqrt(dx² + dy²) / h`.
    Circle,
    /// A window or a reflection: `t = max(|dx|, |dy|) / h`.
    Square,
    /// A window's light on a surface, narrow at the top and wide at the bottom (`flipped` swaps):
    /// half-width `hw = (0.5 + 0.5·(dy + h)/s)·h`, `t = max(|dy|/h, |dx|/hw)`.
    Trapezoid,
}

impl Shape {
    /// The name used in recipes.
    pub fn as_str(self) -> &'static str {
        match self {
            Shape::Circle => "circle",
            Shape::Square => "square",
            Shape::Trapezoid => "trapezoid",
        }
    }
}

/// The parameters of a light patch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Light {
    /// Shape.
    pub shape: Shape,
    /// Centre column.
    pub cx: i32,
    /// Centre row.
    pub cy: i32,
    /// Size s in pixels (the paper: 15..=40).
    pub size: u32,
    /// Peak change A at the centre (the paper: 100 or 160), fading to 5 at the edge.
    pub peak: u32,
    /// +1 brightens (a light), −1 darkens (a shadow).
    pub sign: i32,
    /// For the trapezoid: wide at the top instead.
    pub flipped: bool,
}

/// The signed circular column difference of `x` to `cx` on a `w`-column panorama, in −W/2 .. W/2−1.
pub fn circular_dx(x: i64, cx: i64, w: i64) -> i64 {
    ((x - cx).rem_euclid(w) + w + w / 2).rem_euclid(w) - w / 2
}

impl Light {
    /// The rows (first, last) and the column reach (|dx| ≤ reach) that can be inside the shape.
    pub fn bounds(&self, height: u32) -> Option<(u32, u32, i64)> {
        let reach = i64::from(self.size.div_ceil(2));
        let (top, bottom) = (i64::from(self.cy) - reach, i64::from(self.cy) + reach);
        if bottom < 0 || top >= i64::from(height) {
            return None;
        }
        Some((
            top.max(0) as u32,
            bottom.min(i64::from(height) - 1) as u32,
            reach,
        ))
    }

    /// The normalised distance t of offset (dx, dy) from the centre (inside when t ≤ 1).
    pub fn distance(&self, dx: i64, dy: i64) -> f64 {
        let (dx, dy) = (dx as f64, dy as f64);
        let s = f64::from(self.size);
        let h = s / 2.0;
        match self.shape {
            Shape::Circle => (dx * dx + dy * dy).sqrt() / h,
            Shape::Square => dx.abs().max(dy.abs()) / h,
            Shape::Trapezoid => {
                let dyy = if self.flipped { -dy } else { dy };
                let hw = (0.5 + 0.5 * (dyy + h) / s) * h;
                (dy.abs() / h).max(dx.abs() / hw)
            }
        }
    }
}

/// Applies a light patch.
#[must_use = "the function does not modify the original image"]
pub fn light(image: &RgbImage, l: &Light) -> RgbImage {
    let mut out = image.clone();
    light_mut(&mut out, l);
    out
}

/// [`light`] in place: touches only the patch's bounding box.
pub fn light_mut(image: &mut RgbImage, l: &Light) {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::avx2() {
        /// The same arithmetic compiled for AVX2, where rounding is one instruction rather than a
        /// call and the row's changes vectorize: the same bytes.
        #[target_feature(enable = "avx2")]
        fn wide(image: &mut RgbImage, l: &Light) {
            light_in_place(image, l)
        }
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { wide(image, l) };
    }
    light_in_place(image, l)
}

#[inline(always)]
fn light_in_place(image: &mut RgbImage, l: &Light) {
    let (w, h) = (i64::from(image.width()), image.height());
    let Some((top, bottom, reach)) = l.bounds(h) else {
        return;
    };
    let a = f64::from(l.peak);
    let cx = i64::from(l.cx);
    // The columns the box covers, each once (all of them when the patch is wider than the panorama),
    // and their offsets from the centre.
    let columns: Vec<usize> = if 2 * reach + 1 >= w {
        (0..w as usize).collect()
    } else {
        (-reach..=reach)
            .map(|d| (cx + d).rem_euclid(w) as usize)
            .collect()
    };
    let dxs: Vec<f64> = columns
        .iter()
        .map(|&x| circular_dx(x as i64, cx, w) as f64)
        .collect();
    let mut deltas = vec![0i32; columns.len()];
    let row_bytes = w as usize * 3;
    let data: &mut [u8] = image;
    for y in top..=bottom {
        // A row's changes first (a loop of arithmetic alone, which the compiler vectorizes), then
        // the pixels; outside the shape the change is zero.
        l.row_deltas(&dxs, f64::from(y as i32 - l.cy), a, &mut deltas);
        let row = &mut data[y as usize * row_bytes..][..row_bytes];
        for (&x, &delta) in columns.iter().zip(&deltas) {
            for v in &mut row[3 * x..3 * x + 3] {
                *v = (i32::from(*v) + delta).clamp(0, 255) as u8;
            }
        }
    }
}

impl Light {
    /// The signed change of each pixel of the row `dy` from the centre at column offsets `dxs`:
    /// `round(A − (A − 5)·t)·sign` inside the shape (t ≤ 1), 0 outside. The same arithmetic as
    /// [`Light::distance`], one shape's loop at a time.
    #[inline(always)]
    fn row_deltas(&self, dxs: &[f64], dy: f64, a: f64, out: &mut [i32]) {
        let s = f64::from(self.size);
        let h = s / 2.0;
        let sign = self.sign;
        let change = |t: f64| {
            if t <= 1.0 {
                super::photometric::round_half_away(a - (a - 5.0) * t) as i32 * sign
            } else {
                0
            }
        };
        let pairs = out.iter_mut().zip(dxs);
        match self.shape {
            Shape::Circle => pairs.for_each(|(o, &dx)| *o = change((dx * dx + dy * dy).sqrt() / h)),
            Shape::Square => pairs.for_each(|(o, &dx)| *o = change(dx.abs().max(dy.abs()) / h)),
            Shape::Trapezoid => {
                let dyy = if self.flipped { -dy } else { dy };
                let hw = (0.5 + 0.5 * (dyy + h) / s) * h;
                pairs.for_each(|(o, &dx)| *o = change((dy.abs() / h).max(dx.abs() / hw)));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lamp(shape: Shape, cx: i32, cy: i32) -> Light {
        Light {
            shape,
            cx,
            cy,
            size: 10,
            peak: 100,
            sign: 1,
            flipped: false,
        }
    }

    /// The patch pixel by pixel, straight from [`Light::distance`].
    fn light_by_pixel(image: &RgbImage, l: &Light) -> RgbImage {
        let mut out = image.clone();
        let w = i64::from(image.width());
        for (x, y, px) in out.enumerate_pixels_mut() {
            let dy = i64::from(y) - i64::from(l.cy);
            let t = l.distance(circular_dx(i64::from(x), i64::from(l.cx), w), dy);
            if dy.abs() > i64::from(l.size.div_ceil(2)) || t > 1.0 {
                continue;
            }
            let a = f64::from(l.peak);
            let delta =
                super::super::photometric::round_half_away(a - (a - 5.0) * t) as i32 * l.sign;
            for v in px.0.iter_mut() {
                *v = (i32::from(*v) + delta).clamp(0, 255) as u8;
            }
        }
        out
    }

    #[test]
    fn the_row_by_row_patch_is_the_pixel_by_pixel_one() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = |n: u64| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state % n
        };
        for (w, h) in [(64u32, 24u32), (20, 9), (7, 5)] {
            let img = RgbImage::from_fn(w, h, |x, y| {
                image::Rgb([
                    (x * 7 + y * 3) as u8,
                    (x * 13) as u8 ^ 0x5a,
                    255 - (y * 11) as u8,
                ])
            });
            for i in 0..300 {
                let shape = [Shape::Circle, Shape::Square, Shape::Trapezoid][i % 3];
                let l = Light {
                    shape,
                    cx: next(u64::from(w)) as i32,
                    cy: next(u64::from(h) + 10) as i32 - 5,
                    size: 1 + next(40) as u32,
                    peak: [100, 160, 5, 255][next(4) as usize],
                    sign: if next(2) == 0 { 1 } else { -1 },
                    flipped: next(2) == 0,
                };
                assert_eq!(
                    light(&img, &l),
                    light_by_pixel(&img, &l),
                    "{l:?} on {w}×{h}"
                );
            }
        }
    }

    #[test]
    fn centre_gets_the_peak_and_the_edge_fades_to_five() {
        let img = RgbImage::new(40, 20);
        let out = light(&img, &lamp(Shape::Circle, 20, 10));
        assert_eq!(out.get_pixel(20, 10).0, [100; 3]);
        assert_eq!(
            out.get_pixel(25, 10).0,
            [5; 3],
            "t = 1 at the edge: delta 5"
        );
        assert_eq!(out.get_pixel(26, 10).0, [0; 3]);
    }

    #[test]
    fn a_patch_at_the_seam_wraps_around() {
        let img = RgbImage::new(40, 20);
        let out = light(&img, &lamp(Shape::Square, 1, 10));
        assert!(out.get_pixel(38, 10).0[0] > 0, "dx = −3 is column 38");
        assert_eq!(out.get_pixel(34, 10).0[0], 0);
    }

    #[test]
    fn trapezoid_is_narrow_at_the_top() {
        let l = lamp(Shape::Trapezoid, 20, 10);
        assert!(l.distance(4, -4) > 1.0 && l.distance(4, 4) <= 1.0);
        let f = Light { flipped: true, ..l };
        assert!(f.distance(4, -4) <= 1.0 && f.distance(4, 4) > 1.0);
    }

    #[test]
    fn circular_dx_range() {
        assert_eq!(circular_dx(0, 39, 40), 1);
        assert_eq!(circular_dx(39, 0, 40), -1);
        assert_eq!(circular_dx(20, 0, 40), -20);
        assert_eq!(circular_dx(19, 0, 40), 19);
    }
}

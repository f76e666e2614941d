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
    let (w, h) = (i64::from(image.width()), image.height());
    let Some((top, bottom, reach)) = l.bounds(h) else {
        return;
    };
    let a = f64::from(l.peak);
    let cx = i64::from(l.cx);
    // The columns the box covers, each once (all of them when the patch is wider than the panorama).
    let columns: Vec<i64> = if 2 * reach + 1 >= w {
        (0..w).collect()
    } else {
        (-reach..=reach).map(|d| (cx + d).rem_euclid(w)).collect()
    };
    for y in top..=bottom {
        let dy = i64::from(y) - i64::from(l.cy);
        for &x in &columns {
            let t = l.distance(circular_dx(x, cx, w), dy);
            if t > 1.0 {
                continue;
            }
            let delta = super::photometric::round_half_away(a - (a - 5.0) * t) as i32 * l.sign;
            let px = image.get_pixel_mut(x as u32, y);
            for v in px.0.iter_mut() {
                *v = (i32::from(*v) + delta).clamp(0, 255) as u8;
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

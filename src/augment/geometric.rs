//! Circular rotation of a panorama about the vertical axis.

use image::RgbImage;

/// The column shift of a rotation by `deg` on a `width`-column panorama: `round(deg·W/360) mod W`.
pub fn rotation_shift(deg: f64, width: u32) -> u32 {
    let w = i64::from(width);
    ((deg * f64::from(width) / 360.0).round() as i64).rem_euclid(w) as u32
}

/// Rotates by `deg` degrees: `out(x, y) = I((x − shift) mod W, y)` (as `numpy.roll(img, shift, axis=1)`).
#[must_use = "the function does not modify the original image"]
pub fn rotate(image: &RgbImage, deg: f64) -> RgbImage {
    roll(image, rotation_shift(deg, image.width()))
}

pub use crate::image_io::{roll, rolled};

/// [`rotate`] in place: each row's tail is held aside while the rest moves right, so no second image
/// is allocated (a recipe's last effect is often a rotation).
pub fn rotate_mut(image: &mut RgbImage, deg: f64) {
    let row = image.width() as usize * 3;
    let shift = rotation_shift(deg, image.width()) as usize * 3;
    if shift == 0 {
        return;
    }
    let mut tail = vec![0u8; shift];
    for r in image.chunks_exact_mut(row) {
        tail.copy_from_slice(&r[row - shift..]);
        r.copy_within(..row - shift, shift);
        r[..shift].copy_from_slice(&tail);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_is_numpy_roll() {
        let img = RgbImage::from_fn(8, 2, |x, y| image::Rgb([x as u8, y as u8, 0]));
        let out = rotate(&img, 90.0); // shift 2
        assert_eq!(out.get_pixel(2, 0).0[0], 0);
        assert_eq!(out.get_pixel(0, 1).0[0], 6);
        assert_eq!(rotation_shift(-45.0, 8), 7);
        assert_eq!(rotation_shift(360.0, 8), 0);
        assert_eq!(rotation_shift(22.5, 8), 1, "0.5 rounds away from zero");
        for deg in [0.0, 45.0, 90.0, 200.0, -30.0, 359.0] {
            let mut in_place = img.clone();
            rotate_mut(&mut in_place, deg);
            assert_eq!(in_place, rotate(&img, deg), "{deg}°");
        }
    }
}

//! The sharpen (3 × 3) and blur (5 × 5 box) kernels, with a circular horizontal axis and replicated rows.

use image::RgbImage;

/// Sharpen with `[[0,−1,0],[−1,5,−1],[0,−1,0]]` in integers, clamped.
#[must_use = "the function does not modify the original image"]
pub fn sharpen(image: &RgbImage) -> RgbImage {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let src = image.as_raw();
    let mut out = vec![0u8; src.len()];
    let row = w * 3;
    for y in 0..h {
        let up = &src[y.saturating_sub(1) * row..][..row];
        let mid = &src[y * row..][..row];
        let down = &src[(y + 1).min(h - 1) * row..][..row];
        let dst = &mut out[y * row..][..row];
        for x in 0..w {
            let left = if x == 0 { w - 1 } else { x - 1 } * 3;
            let right = if x + 1 == w { 0 } else { x + 1 } * 3;
            for c in 0..3 {
                let i = x * 3 + c;
                let v = 5 * i32::from(mid[i])
                    - i32::from(mid[left + c])
                    - i32::from(mid[right + c])
                    - i32::from(up[i])
                    - i32::from(down[i]);
                dst[i] = v.clamp(0, 255) as u8;
            }
        }
    }
    RgbImage::from_raw(w as u32, h as u32, out).expect("same size")
}

/// [`sharpen`] in place.
pub fn sharpen_mut(image: &mut RgbImage) {
    *image = sharpen(image);
}

/// Box blur over 5 × 5: `out = (S + 12) div 25`, S the sum of the 25 neighbours. Separable: a circular
/// running sum along each row, then a replicated running sum down each column.
#[must_use = "the function does not modify the original image"]
pub fn blur(image: &RgbImage) -> RgbImage {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let src = image.as_raw();
    let row = w * 3;
    // Horizontal sums of 5 (≤ 1275, fits u16).
    let mut hsum = vec![0u16; src.len()];
    for y in 0..h {
        let s = &src[y * row..][..row];
        let d = &mut hsum[y * row..][..row];
        for c in 0..3 {
            let at = |x: isize| u16::from(s[x.rem_euclid(w as isize) as usize * 3 + c]);
            let mut acc: u16 = (-2..=2).map(at).sum();
            for x in 0..w {
                d[x * 3 + c] = acc;
                acc = acc + at(x as isize + 3) - at(x as isize - 2);
            }
        }
    }
    // Vertical sums of 5 (≤ 6375, fits u16).
    let mut out = vec![0u8; src.len()];
    let rowsum = |y: isize| y.clamp(0, h as isize - 1) as usize * row;
    let mut acc: Vec<u16> = vec![0; row];
    for dy in -2..=2 {
        let r = rowsum(dy);
        acc.iter_mut()
            .zip(&hsum[r..r + row])
            .for_each(|(a, &v)| *a += v);
    }
    for y in 0..h {
        let dst = &mut out[y * row..][..row];
        dst.iter_mut()
            .zip(&acc)
            .for_each(|(o, &s)| *o = ((u32::from(s) + 12) / 25) as u8);
        let (add, sub) = (rowsum(y as isize + 3), rowsum(y as isize - 2));
        for i in 0..row {
            acc[i] = acc[i] + hsum[add + i] - hsum[sub + i];
        }
    }
    RgbImage::from_raw(w as u32, h as u32, out).expect("same size")
}

/// [`blur`] in place.
pub fn blur_mut(image: &mut RgbImage) {
    *image = blur(image);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition, evaluated directly.
    fn blur_direct(img: &RgbImage) -> RgbImage {
        let (w, h) = (img.width() as i64, img.height() as i64);
        RgbImage::from_fn(w as u32, h as u32, |x, y| {
            let mut s = [0u32; 3];
            for dy in -2..=2 {
                for dx in -2..=2 {
                    let xx = (i64::from(x) + dx).rem_euclid(w) as u32;
                    let yy = (i64::from(y) + dy).clamp(0, h - 1) as u32;
                    let p = img.get_pixel(xx, yy).0;
                    (0..3).for_each(|c| s[c] += u32::from(p[c]));
                }
            }
            image::Rgb(s.map(|v| ((v + 12) / 25) as u8))
        })
    }

    #[test]
    fn running_sums_equal_the_definition() {
        for (w, h) in [(2, 1), (3, 2), (7, 5), (16, 9)] {
            let img = RgbImage::from_fn(w, h, |x, y| {
                image::Rgb([
                    (x * 37 + y * 11) as u8,
                    (x * y * 5) as u8,
                    255 - (x * 9) as u8,
                ])
            });
            assert_eq!(blur(&img), blur_direct(&img), "{w}×{h}");
        }
    }

    #[test]
    fn sharpen_wraps_horizontally_and_replicates_vertically() {
        // One bright pixel at column 0 of a 4×1 image: its left neighbour is column 3.
        let img = RgbImage::from_fn(4, 1, |x, _| image::Rgb([if x == 0 { 100 } else { 10 }; 3]));
        let out = sharpen(&img);
        // 5·100 − 10 − 10 − 100 − 100 (replicated rows are the pixel itself) = 280 → 255.
        assert_eq!(out.get_pixel(0, 0).0[0], 255);
        // Column 3: 5·10 − 10 − 100 − 10 − 10 = −80 → 0.
        assert_eq!(out.get_pixel(3, 0).0[0], 0);
        assert_eq!(
            out.get_pixel(2, 0).0[0],
            10,
            "5·10 − 10 − 10 − 10 − 10 = 10"
        );
    }
}

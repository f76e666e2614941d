//! The HOG baseline (the paper's comparison table): imageproc's histogram of oriented gradients over the
//! grey panorama at a fixed working size, so that panoramas of any size give descriptors of one length.

use crate::{Error, Result};
use image::{GrayImage, RgbImage, imageops};
use imageproc::hog::{HogOptions, hog};

/// The working size (height, width): 128 × 512 panoramas are halved.
pub const SIZE: (u32, u32) = (64, 256);

/// The HOG parameters: 9 unsigned orientations, 8-pixel cells, 2 × 2-cell blocks with a stride of one
/// cell, each block scaled to unit L2 norm (imageproc's normalisation).
pub fn options() -> HogOptions {
    HogOptions::new(9, false, 8, 2, 1)
}

/// The descriptor length: 7 × 31 blocks × 4 cells × 9 bins = 7812.
pub fn len() -> usize {
    imageproc::hog::HogSpec::from_options(SIZE.1, SIZE.0, options())
        .expect("the working size fits the options")
        .descriptor_length()
}

/// `img` in grey at `height × width`: a box average when the size divides evenly (so it commutes with
/// whole-block circular shifts of a panorama), else a triangle filter.
pub fn working_grey(img: &RgbImage, height: u32, width: u32) -> GrayImage {
    let grey = imageops::grayscale(img);
    let (w, h) = grey.dimensions();
    if (w, h) == (width, height) {
        return grey;
    }
    if w % width == 0 && h % height == 0 {
        let (fx, fy) = (w / width, h / height);
        let n = fx * fy;
        return GrayImage::from_fn(width, height, |x, y| {
            let mut sum = 0u32;
            for dy in 0..fy {
                for dx in 0..fx {
                    sum += u32::from(grey.get_pixel(x * fx + dx, y * fy + dy)[0]);
                }
            }
            image::Luma([((sum + n / 2) / n) as u8])
        });
    }
    imageops::resize(&grey, width, height, imageops::FilterType::Triangle)
}

/// The HOG descriptor of a panorama.
///
/// # Errors
/// Never for the fixed working size; kept as an error rather than a panic should the options change.
pub fn describe(img: &RgbImage) -> Result<Vec<f32>> {
    let grey = working_grey(img, SIZE.0, SIZE.1);
    hog(&grey, options()).map_err(|e| Error::invalid(format!("HOG: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;

    #[test]
    fn the_descriptor_has_its_documented_length_and_sees_edges() {
        assert_eq!(len(), 7 * 31 * 4 * 9);
        let flat = RgbImage::from_pixel(512, 128, Rgb([90, 90, 90]));
        let d = describe(&flat).unwrap();
        assert_eq!(d.len(), len());
        // A flat image has no gradients.
        assert!(d.iter().all(|&v| v == 0.0));
        // Vertical and horizontal stripes: both have edges, in different directions.
        let stripes = |vertical: bool| {
            RgbImage::from_fn(512, 128, |x, y| {
                let t = if vertical { x } else { y };
                Rgb([if (t / 16) % 2 == 0 { 20 } else { 230 }; 3])
            })
        };
        let (v, h) = (
            describe(&stripes(true)).unwrap(),
            describe(&stripes(false)).unwrap(),
        );
        assert!(v.iter().any(|&x| x > 0.0) && h.iter().any(|&x| x > 0.0));
        let d2: f32 = v.iter().zip(&h).map(|(a, b)| (a - b) * (a - b)).sum();
        assert!(d2 > 1.0, "{d2}");
    }

    #[test]
    fn even_sizes_are_box_averaged() {
        let img = RgbImage::from_fn(4, 2, |x, _| Rgb([(x * 60) as u8; 3]));
        let g = working_grey(&img, 1, 2);
        // (0 + 60) / 2 and (120 + 180) / 2, rounded half up.
        assert_eq!(g.as_raw(), &vec![30, 150]);
    }
}

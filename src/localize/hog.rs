//! The HOG baseline (the paper's comparison table): a histogram of oriented gradients over the grey
//! panorama at a fixed working size, so that panoramas of any size give descriptors of one length.
//!
//! The descriptor (the algorithm imageproc 0.25's `hog` computes, and the same floats; coldforge used
//! that crate until it dropped the dependency for build time, and the test below holds the values it
//! gave):
//! - gradients by the 3 × 3 Sobel kernels, the border repeated;
//! - each pixel votes its gradient magnitude into 9 unsigned orientation bins over [0, π), split
//!   linearly between the two nearest bins (wrapping) and between the cells at `x / 8` and the next in
//!   each direction (no vote past the last cell), divided by the cell's 64 pixels;
//! - blocks of 2 × 2 cells at a stride of one cell, each cell's histogram in turn (row by row), every
//!   block scaled to unit L2 norm (left at zero when it is all zero).

use crate::{Error, Result};
use image::{GrayImage, RgbImage, imageops};
use std::f32::consts::PI;

/// The working size (height, width): 128 × 512 panoramas are halved.
pub const SIZE: (u32, u32) = (64, 256);

/// Orientation bins, unsigned (over half a turn).
const ORIENTATIONS: usize = 9;
/// Cell side in pixels.
const CELL: usize = 8;
/// Block side in cells; blocks step by one cell.
const BLOCK: usize = 2;

/// The descriptor length: 7 × 31 blocks × 4 cells × 9 bins = 7812.
pub fn len() -> usize {
    let (cells_x, cells_y) = (SIZE.1 as usize / CELL, SIZE.0 as usize / CELL);
    (cells_x + 1 - BLOCK) * (cells_y + 1 - BLOCK) * BLOCK * BLOCK * ORIENTATIONS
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
/// Never for the fixed working size; kept as an error rather than a panic should the size change.
pub fn describe(img: &RgbImage) -> Result<Vec<f32>> {
    let grey = working_grey(img, SIZE.0, SIZE.1);
    if !(grey.width() as usize).is_multiple_of(CELL)
        || !(grey.height() as usize).is_multiple_of(CELL)
    {
        return Err(Error::invalid(format!(
            "HOG: the working size {}×{} is not a whole number of {CELL}-pixel cells",
            grey.width(),
            grey.height()
        )));
    }
    Ok(blocks(&cell_histograms(&grey)))
}

/// The cells' histograms: `[cell y][cell x][bin]`, flattened.
struct Cells {
    wide: usize,
    high: usize,
    bins: Vec<f32>,
}

/// Sobel gradients (border repeated): horizontal, vertical.
fn sobel(grey: &GrayImage, x: usize, y: usize) -> (i32, i32) {
    let (w, h) = (grey.width() as usize, grey.height() as usize);
    let raw = grey.as_raw();
    let at = |dx: isize, dy: isize| -> i32 {
        let xx = (x as isize + dx).clamp(0, w as isize - 1) as usize;
        let yy = (y as isize + dy).clamp(0, h as isize - 1) as usize;
        i32::from(raw[yy * w + xx])
    };
    let gx = at(1, -1) - at(-1, -1) + 2 * (at(1, 0) - at(-1, 0)) + at(1, 1) - at(-1, 1);
    let gy = at(-1, 1) - at(-1, -1) + 2 * (at(0, 1) - at(0, -1)) + at(1, 1) - at(1, -1);
    (gx, gy)
}

/// Two neighbouring indices and their linear weights for a fractional position.
fn split(pos: f32) -> ([usize; 2], [f32; 2]) {
    let fraction = pos - pos.floor();
    ([pos as usize, pos as usize + 1], [1.0 - fraction, fraction])
}

fn cell_histograms(grey: &GrayImage) -> Cells {
    let (w, h) = (grey.width() as usize, grey.height() as usize);
    let (wide, high) = (w / CELL, h / CELL);
    let mut bins = vec![0f32; wide * high * ORIENTATIONS];
    let cell_area = (CELL * CELL) as f32;
    let bin_width = PI / ORIENTATIONS as f32;
    for y in 0..h {
        let (ys, wys) = split(y as f32 / CELL as f32);
        for x in 0..w {
            let (xs, wxs) = split(x as f32 / CELL as f32);
            let (gx, gy) = sobel(grey, x, y);
            let (gx, gy) = (gx as f32, gy as f32);
            let m = (gx * gx + gy * gy).sqrt();
            let mut d = gy.atan2(gx);
            if d < 0.0 {
                d += PI;
            }
            if d >= PI {
                d -= PI;
            }
            let (mut os, wos) = split(d / bin_width);
            if os[1] >= ORIENTATIONS {
                os[1] = 0;
            }
            for (&cy, &wy) in ys.iter().zip(&wys) {
                for (&cx, &wx) in xs.iter().zip(&wxs) {
                    if cx >= wide || cy >= high {
                        continue;
                    }
                    for (&o, &wo) in os.iter().zip(&wos) {
                        bins[(cy * wide + cx) * ORIENTATIONS + o] += wy * wx * wo * m / cell_area;
                    }
                }
            }
        }
    }
    Cells { wide, high, bins }
}

/// The blocks, left to right then top to bottom, each its cells' histograms row by row, normalised.
fn blocks(cells: &Cells) -> Vec<f32> {
    let (bw, bh) = (cells.wide + 1 - BLOCK, cells.high + 1 - BLOCK);
    let mut out = Vec::with_capacity(bw * bh * BLOCK * BLOCK * ORIENTATIONS);
    for by in 0..bh {
        for bx in 0..bw {
            let start = out.len();
            for iy in 0..BLOCK {
                for ix in 0..BLOCK {
                    let at = ((by + iy) * cells.wide + bx + ix) * ORIENTATIONS;
                    out.extend_from_slice(&cells.bins[at..at + ORIENTATIONS]);
                }
            }
            let block = &mut out[start..];
            let norm = block.iter().fold(0f32, |acc, v| acc + v * v).sqrt();
            if norm > 0.0 {
                block.iter_mut().for_each(|v| *v /= norm);
            }
        }
    }
    out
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
    fn the_descriptor_keeps_the_values_imageproc_gave() {
        // FNV-1a over the descriptors' f32 bits, as imageproc 0.25.1's `hog` (options 9, unsigned, 8, 2,
        // 1) computed them on these working greys, side by side with this module, before the dependency
        // was dropped: bit-identical then, held here since.
        const IMAGEPROC: [u64; 6] = [
            0x6b06bbd8dc90ccfd,
            0xd1f77315b0def532,
            0x2dc32116a7951f1d,
            0xb36cae214f89af17,
            0xafce44b5d9aaeb21,
            0x7d53c9d74d36c82e,
        ];
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as u32
        };
        for (k, want) in IMAGEPROC.iter().enumerate() {
            let img = RgbImage::from_fn(512, 128, |x, y| {
                let n = next();
                let base = match k {
                    0 => n & 255,
                    1 => (x * 255 / 511) ^ (y * 2),
                    2 => {
                        if ((x / 24) + (y / 16)) % 2 == 0 {
                            30
                        } else {
                            220
                        }
                    }
                    _ => ((x as f32 * 0.05 * (k as f32)).sin() * 100.0 + 120.0) as u32 + (n & 15),
                };
                Rgb([
                    base as u8,
                    (base / 2 + (n >> 8 & 63)) as u8,
                    (255 - base) as u8,
                ])
            });
            let d = describe(&img).unwrap();
            assert_eq!(d.len(), len());
            let h = d.iter().fold(0xcbf29ce484222325u64, |h, v| {
                (h ^ u64::from(v.to_bits())).wrapping_mul(0x100000001b3)
            });
            assert_eq!(h, *want, "image {k}: {h:#018x}");
        }
    }

    #[test]
    fn even_sizes_are_box_averaged() {
        let img = RgbImage::from_fn(4, 2, |x, _| Rgb([(x * 60) as u8; 3]));
        let g = working_grey(&img, 1, 2);
        // (0 + 60) / 2 and (120 + 180) / 2, rounded half up.
        assert_eq!(g.as_raw(), &vec![30, 150]);
    }
}

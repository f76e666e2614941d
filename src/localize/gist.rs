//! The gist baseline (the paper's comparison table), after Oliva & Torralba's reference implementation
//! (LMgist): the grey image, log and local-contrast normalised, filtered by a bank of Gabor filters (4 scales
//! × 8 orientations) in the frequency domain, and the magnitude of each response averaged over a 4 × 4 grid
//! — 512 values.
//!
//! Where a panorama differs from a photograph: horizontally it wraps around, so the FFT's periodic boundary
//! is the true one (a rotated panorama gives the same energies, moved along the grid); vertically the image is
//! extended by its mirror image, as LMgist pads symmetrically.

use super::hog::working_grey;
use image::RgbImage;
use rustfft::num_complex::Complex32;
use rustfft::{Fft, FftPlanner};
use std::f32::consts::PI;
use std::sync::Arc;

/// The working size (height, width): 128 × 512 panoramas are halved.
pub const SIZE: (usize, usize) = (64, 256);
/// Scales of the filter bank.
pub const SCALES: usize = 4;
/// Orientations per scale.
pub const ORIENTATIONS: usize = 8;
/// The pooling grid (blocks per side).
pub const GRID: usize = 4;

/// A ready filter bank for one working size.
pub struct Gist {
    h: usize,
    w: usize,
    rows: (Arc<dyn Fft<f32>>, Arc<dyn Fft<f32>>),
    cols: (Arc<dyn Fft<f32>>, Arc<dyn Fft<f32>>),
    /// The prefilter's low-pass transfer function, over the (2h × w) extended field.
    lowpass: Vec<f32>,
    /// Each Gabor filter's transfer function, over the extended field.
    filters: Vec<Vec<f32>>,
}

/// Signed frequency (cycles per pixel) of FFT bin `k` of `n`.
fn frequency(k: usize, n: usize) -> f32 {
    let k = if k < n.div_ceil(2) {
        k as f32
    } else {
        k as f32 - n as f32
    };
    k / n as f32
}

impl Default for Gist {
    fn default() -> Gist {
        Gist::new(SIZE.0, SIZE.1)
    }
}

impl Gist {
    /// The bank for images of `h × w` (h, w multiples of [`GRID`]).
    pub fn new(h: usize, w: usize) -> Gist {
        assert!(h.is_multiple_of(GRID) && w.is_multiple_of(GRID) && h > 0 && w > 0);
        let mut planner = FftPlanner::<f32>::new();
        let eh = 2 * h;
        let rows = (planner.plan_fft_forward(w), planner.plan_fft_inverse(w));
        let cols = (planner.plan_fft_forward(eh), planner.plan_fft_inverse(eh));
        // LMgist's prefilter: a Gaussian low-pass with s1 = fc / sqrt(ln 2), fc = 4 cycles per 256 pixels.
        let s1 = 4.0 / (2f32.ln().sqrt() * 256.0);
        let mut lowpass = Vec::with_capacity(eh * w);
        let mut filters: Vec<Vec<f32>> = (0..SCALES * ORIENTATIONS)
            .map(|_| Vec::with_capacity(eh * w))
            .collect();
        for ky in 0..eh {
            let fy = frequency(ky, eh);
            for kx in 0..w {
                let fx = frequency(kx, w);
                let fr = (fx * fx + fy * fy).sqrt();
                lowpass.push((-(fx * fx + fy * fy) / (s1 * s1)).exp());
                let t = fy.atan2(fx);
                for s in 0..SCALES {
                    // Centre frequency 0.3 cycles/pixel, each scale 1.85 times lower.
                    let f0 = 0.3 / 1.85f32.powi(s as i32);
                    for o in 0..ORIENTATIONS {
                        let mut tr = t + PI * o as f32 / ORIENTATIONS as f32;
                        tr = (tr + PI).rem_euclid(2.0 * PI) - PI;
                        // exp(−10·0.35·(fr/f0 − 1)² − 2·(16·8²/32²)·π·tr²), as LMgist's createGabor.
                        let g = (-3.5 * (fr / f0 - 1.0).powi(2) - 2.0 * PI * tr * tr).exp();
                        filters[s * ORIENTATIONS + o].push(g);
                    }
                }
            }
        }
        Gist {
            h,
            w,
            rows,
            cols,
            lowpass,
            filters,
        }
    }

    /// The descriptor length: scales × orientations × grid².
    pub fn len(&self) -> usize {
        SCALES * ORIENTATIONS * GRID * GRID
    }

    /// Whether the descriptor is empty (never).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// In-place 2-D FFT of the (2h × w) field.
    fn fft2(&self, field: &mut [Complex32], inverse: bool) {
        let (rows, cols) = if inverse {
            (&self.rows.1, &self.cols.1)
        } else {
            (&self.rows.0, &self.cols.0)
        };
        let (eh, w) = (2 * self.h, self.w);
        rows.process(field);
        let mut column = vec![Complex32::default(); eh];
        for x in 0..w {
            for y in 0..eh {
                column[y] = field[y * w + x];
            }
            cols.process(&mut column);
            for y in 0..eh {
                field[y * w + x] = column[y];
            }
        }
        if inverse {
            let scale = 1.0 / (eh * w) as f32;
            field.iter_mut().for_each(|v| *v *= scale);
        }
    }

    /// `field` through the transfer function `g` (a real, frequency-domain filter), in place.
    fn filtered(&self, spectrum: &[Complex32], g: &[f32]) -> Vec<Complex32> {
        let mut out: Vec<Complex32> = spectrum.iter().zip(g).map(|(s, &g)| s * g).collect();
        self.fft2(&mut out, true);
        out
    }

    /// The gist of a grey image of the bank's size, values in 0–255, row-major.
    pub fn describe_grey(&self, grey: &[f32]) -> Vec<f32> {
        let (h, w, eh) = (self.h, self.w, 2 * self.h);
        assert_eq!(grey.len(), h * w, "an image of the bank's size");
        // The extended field: the image over its vertical mirror image.
        let mut field = vec![Complex32::default(); eh * w];
        for y in 0..eh {
            let src = if y < h { y } else { eh - 1 - y };
            for x in 0..w {
                field[y * w + x] = Complex32::new((1.0 + grey[src * w + x]).ln(), 0.0);
            }
        }
        // Prefilter: subtract the low-pass, divide by the low-passed local standard deviation.
        let mut spectrum = field.clone();
        self.fft2(&mut spectrum, false);
        let low = self.filtered(&spectrum, &self.lowpass);
        let high: Vec<f32> = field.iter().zip(&low).map(|(a, b)| a.re - b.re).collect();
        let mut energy: Vec<Complex32> = high.iter().map(|v| Complex32::new(v * v, 0.0)).collect();
        self.fft2(&mut energy, false);
        let local = self.filtered(&energy, &self.lowpass);
        for (i, v) in field.iter_mut().enumerate() {
            *v = Complex32::new(high[i] / (0.2 + local[i].norm().sqrt()), 0.0);
        }
        self.fft2(&mut field, false);
        // Each filter's response magnitude, averaged over the grid blocks of the image (the upper half).
        let (bh, bw) = (h / GRID, w / GRID);
        let mut out = Vec::with_capacity(self.len());
        for g in &self.filters {
            let response = self.filtered(&field, g);
            for by in 0..GRID {
                for bx in 0..GRID {
                    let mut sum = 0.0f64;
                    for y in by * bh..(by + 1) * bh {
                        for x in bx * bw..(bx + 1) * bw {
                            sum += f64::from(response[y * w + x].norm());
                        }
                    }
                    out.push((sum / (bh * bw) as f64) as f32);
                }
            }
        }
        out
    }

    /// The gist of a panorama (grey, at the bank's size).
    pub fn describe(&self, img: &RgbImage) -> Vec<f32> {
        let grey = working_grey(img, self.h as u32, self.w as u32);
        let values: Vec<f32> = grey.as_raw().iter().map(|&v| f32::from(v)).collect();
        self.describe_grey(&values)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grating(h: usize, w: usize, cycles_per_pixel: f32, vertical_bars: bool) -> Vec<f32> {
        (0..h * w)
            .map(|i| {
                let (y, x) = ((i / w) as f32, (i % w) as f32);
                let t = if vertical_bars { x } else { y };
                128.0 + 100.0 * (2.0 * PI * cycles_per_pixel * t).cos()
            })
            .collect()
    }

    /// Total energy per filter (summed over the grid).
    fn per_filter(d: &[f32]) -> Vec<f32> {
        d.chunks(GRID * GRID).map(|c| c.iter().sum()).collect()
    }

    #[test]
    fn a_grating_excites_the_filter_of_its_frequency_and_orientation() {
        let gist = Gist::new(64, 256);
        // Vertical bars at 0.25 cycles/pixel horizontally: scale 0 (f0 = 0.3) or 1 (0.16), orientation 0
        // (frequency vector along x).
        let e = per_filter(&gist.describe_grey(&grating(64, 256, 0.25, true)));
        let top = (0..e.len()).max_by(|&a, &b| e[a].total_cmp(&e[b])).unwrap();
        assert_eq!(top % ORIENTATIONS, 0, "{e:?}");
        assert_eq!(top / ORIENTATIONS, 0);
        // Horizontal bars at 0.125 cycles/pixel: frequency along y (orientation 4 of 8, π/2), scale 1.
        let e = per_filter(&gist.describe_grey(&grating(64, 256, 0.125, false)));
        let top = (0..e.len()).max_by(|&a, &b| e[a].total_cmp(&e[b])).unwrap();
        assert_eq!(top % ORIENTATIONS, 4, "{e:?}");
        assert_eq!(top / ORIENTATIONS, 1);
    }

    #[test]
    fn rotating_a_panorama_by_a_grid_column_moves_its_gist_along_the_grid() {
        let gist = Gist::new(64, 256);
        let mut rng = crate::seed::rng(5);
        use rand::Rng as _;
        let img: Vec<f32> = (0..64 * 256)
            .map(|_| rng.random_range(0.0..255.0))
            .collect();
        // Shift right by one grid column (64 pixels), wrapping.
        let shifted: Vec<f32> = (0..64 * 256)
            .map(|i| {
                let (y, x) = (i / 256, i % 256);
                img[y * 256 + (x + 256 - 64) % 256]
            })
            .collect();
        let (a, b) = (gist.describe_grey(&img), gist.describe_grey(&shifted));
        assert_eq!(a.len(), 512);
        for f in 0..SCALES * ORIENTATIONS {
            for by in 0..GRID {
                for bx in 0..GRID {
                    let va = a[f * 16 + by * GRID + bx];
                    let vb = b[f * 16 + by * GRID + (bx + 1) % GRID];
                    assert!(
                        (va - vb).abs() <= 1e-4 * va.abs().max(1e-3),
                        "{f} {by} {bx}: {va} {vb}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_flat_image_has_no_energy() {
        let d = Gist::default().describe_grey(&vec![77.0; 64 * 256]);
        assert!(d.iter().all(|v| v.abs() < 1e-4), "{:?}", &d[..8]);
    }
}

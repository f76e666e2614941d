//! An image as the network's input: area-averaged to the input size, CHW, as floats in [0, 1]
//! (optionally normalised with ImageNet's mean and deviation) or as bytes.

use image::RgbImage;

/// The area-average taps of resampling `n_in` pixels to `n_out`: for each output pixel, the source
/// pixels it covers and the share of the output each covers (fractional at the edges), flat: output `o`
/// has taps `start[o]..start[o + 1]` of `index` and `weight`.
struct Taps {
    start: Vec<usize>,
    index: Vec<usize>,
    weight: Vec<f32>,
}

impl Taps {
    fn new(n_in: usize, n_out: usize) -> Taps {
        let scale = n_in as f64 / n_out as f64;
        let mut t = Taps {
            start: vec![0],
            index: Vec::new(),
            weight: Vec::new(),
        };
        for o in 0..n_out {
            let (a, b) = (o as f64 * scale, (o + 1) as f64 * scale);
            let mut i = a.floor() as usize;
            while (i as f64) < b && i < n_in {
                let cover = (b.min(i as f64 + 1.0) - a.max(i as f64)) / scale;
                if cover > 0.0 {
                    t.index.push(i);
                    t.weight.push(cover as f32);
                }
                i += 1;
            }
            t.start.push(t.index.len());
        }
        t
    }

    /// Output `o`'s taps.
    fn of(&self, o: usize) -> impl Iterator<Item = (usize, f32)> + '_ {
        let r = self.start[o]..self.start[o + 1];
        self.index[r.clone()]
            .iter()
            .copied()
            .zip(self.weight[r].iter().copied())
    }
}

/// An image as CHW floats in [0, 1] at `h × w`, area-averaged (each output pixel the mean of the source
/// area it covers, fractional at the edges), optionally normalised with ImageNet's mean and deviation.
/// Separable: along x into rows of `w` pixels, then along y; each output value is the same sum, in the
/// same order, whatever the loop layout (the tests hold it to the direct formula bit for bit).
pub fn to_input(img: &RgbImage, h: usize, w: usize, imagenet: bool) -> Vec<f32> {
    let mut out = vec![0f32; 3 * h * w];
    to_input_into(img, h, w, imagenet, &mut out);
    out
}

/// [`to_input`] into `out` (`3 × h × w` values, CHW), without allocating the output: what a caller that
/// fills one buffer for a whole batch uses.
///
/// # Panics
/// If `out` does not hold exactly `3 × h × w` values (a caller's bug, not an input's).
pub fn to_input_into(img: &RgbImage, h: usize, w: usize, imagenet: bool, out: &mut [f32]) {
    const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
    const STD: [f32; 3] = [0.229, 0.224, 0.225];
    area_average(img, h, w, out, |c, v| {
        let v = v / 255.0;
        if imagenet { (v - MEAN[c]) / STD[c] } else { v }
    });
}

/// The area average of [`to_input`] as CHW bytes: each value rounded to the nearest integer (the pixels
/// themselves at the image's own size), for a consumer that converts to floats itself (on a GPU, say)
/// and moves a quarter of the bytes.
///
/// # Panics
/// If `out` does not hold exactly `3 × h × w` values (a caller's bug, not an input's).
pub fn to_input_u8_into(img: &RgbImage, h: usize, w: usize, out: &mut [u8]) {
    // Every weight set sums to 1, so the average lies in 0..=255 up to rounding (at the image's own
    // size it is the pixel itself). `(v + 0.5) as u8` is round-half-up, saturating at both ends:
    // `round().clamp(0, 255)` for these values, without a libm call per value.
    if (w, h) == (img.width() as usize, img.height() as usize) {
        // The pixels themselves, planed without a trip through floats (a third of the time).
        assert_eq!(
            out.len(),
            3 * h * w,
            "the output holds 3 × {h} × {w} values"
        );
        let (r, rest) = out.split_at_mut(h * w);
        let (g, b) = rest.split_at_mut(h * w);
        for (((px, r), g), b) in img.as_raw().chunks_exact(3).zip(r).zip(g).zip(b) {
            (*r, *g, *b) = (px[0], px[1], px[2]);
        }
        return;
    }
    area_average(img, h, w, out, |_, v| (v + 0.5) as u8);
}

/// The separable area average of `img` at `h × w` (values in 0..=255), written as CHW through `emit`
/// (channel, value).
fn area_average<T>(
    img: &RgbImage,
    h: usize,
    w: usize,
    out: &mut [T],
    emit: impl Fn(usize, f32) -> T,
) {
    assert_eq!(
        out.len(),
        3 * h * w,
        "the output holds 3 × {h} × {w} values"
    );
    let (sw, sh) = (img.width() as usize, img.height() as usize);
    let raw = img.as_raw();
    if (w, h) == (sw, sh) {
        // One tap of weight 1 each way: the pixels themselves, plane by plane.
        for (c, plane) in out.chunks_exact_mut(h * w).enumerate() {
            for (o, px) in plane.iter_mut().zip(raw.chunks_exact(3)) {
                *o = emit(c, f32::from(px[c]));
            }
        }
        return;
    }
    let (tx, ty) = (Taps::new(sw, w), Taps::new(sh, h));
    // Pass 1, along x: rows[y][x][c]. At the same width every output has one tap of weight 1, and
    // -0 + 1·v is v: the pixels themselves, read straight from the image in pass 2.
    let rows: Vec<f32> = if w == sw {
        Vec::new()
    } else {
        let mut rows = vec![0f32; sh * w * 3];
        for (src, dst) in raw.chunks_exact(sw * 3).zip(rows.chunks_exact_mut(w * 3)) {
            for (x, px) in dst.chunks_exact_mut(3).enumerate() {
                let mut acc = [-0.0f32; 3];
                for (i, k) in tx.of(x) {
                    let s = &src[i * 3..i * 3 + 3];
                    for c in 0..3 {
                        acc[c] += k * f32::from(s[c]);
                    }
                }
                px.copy_from_slice(&acc);
            }
        }
        rows
    };
    // Pass 2, along y, into the three planes. At the same height the width differs (the same size
    // returned above), so each output row is its pass-1 row: one tap of weight 1, as along x.
    let mut acc = vec![-0.0f32; w * 3];
    for y in 0..h {
        if h == sh {
            acc.copy_from_slice(&rows[y * w * 3..(y + 1) * w * 3]);
        } else {
            acc.fill(-0.0);
            for (i, k) in ty.of(y) {
                let r = i * w * 3..(i + 1) * w * 3;
                if w == sw {
                    for (a, &v) in acc.iter_mut().zip(&raw[r]) {
                        *a += k * f32::from(v);
                    }
                } else {
                    for (a, &v) in acc.iter_mut().zip(&rows[r]) {
                        *a += k * v;
                    }
                }
            }
        }
        for c in 0..3 {
            let plane = &mut out[(c * h + y) * w..(c * h + y + 1) * w];
            for (x, o) in plane.iter_mut().enumerate() {
                *o = emit(c, acc[x * 3 + c]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::RgbImage;

    fn reference(img: &RgbImage, h: usize, w: usize, imagenet: bool) -> Vec<f32> {
        let (sw, sh) = (img.width() as usize, img.height() as usize);
        let (tx, ty) = (Taps::new(sw, w), Taps::new(sh, h));
        let raw = img.as_raw();
        let mut rows = vec![0f32; sh * w * 3];
        for y in 0..sh {
            for x in 0..w {
                for c in 0..3 {
                    rows[(y * w + x) * 3 + c] = tx
                        .of(x)
                        .map(|(i, k)| k * f32::from(raw[(y * sw + i) * 3 + c]))
                        .sum();
                }
            }
        }
        const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
        const STD: [f32; 3] = [0.229, 0.224, 0.225];
        let mut out = vec![0f32; 3 * h * w];
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    let v: f32 = ty
                        .of(y)
                        .map(|(i, k)| k * rows[(i * w + x) * 3 + c])
                        .sum::<f32>()
                        / 255.0;
                    out[(c * h + y) * w + x] = if imagenet { (v - MEAN[c]) / STD[c] } else { v };
                }
            }
        }
        out
    }

    #[test]
    fn to_input_is_the_direct_area_average_bit_for_bit() {
        let img = RgbImage::from_fn(128, 40, |x, y| {
            image::Rgb([(x * 7 + y) as u8, (x * y % 251) as u8, (255 - x) as u8])
        });
        for (h, w) in [
            (40, 128),
            (10, 32),
            (16, 64),
            (13, 50),
            (40, 77),
            (7, 200),
            (80, 256),
            (20, 128),
            (40, 64),
        ] {
            for imagenet in [false, true] {
                let got = to_input(&img, h, w, imagenet);
                let want = reference(&img, h, w, imagenet);
                assert_eq!(got.len(), 3 * h * w);
                assert!(
                    got.iter()
                        .zip(&want)
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "{h}×{w} imagenet {imagenet}"
                );
            }
        }
        // Same size: the pixels themselves over 255.
        let same = to_input(&img, 40, 128, false);
        assert_eq!(same[0], f32::from(img.get_pixel(0, 0)[0]) / 255.0);
        assert_eq!(
            same[40 * 128 + 5],
            f32::from(img.get_pixel(5, 0)[1]) / 255.0
        );
    }

    #[test]
    fn to_input_u8_is_the_rounded_area_average() {
        let img = RgbImage::from_fn(128, 40, |x, y| {
            image::Rgb([(x * 7 + y) as u8, (x * y % 251) as u8, (255 - x) as u8])
        });
        // At the image's own size: the pixels themselves, as CHW planes.
        let mut same = vec![0u8; 3 * 40 * 128];
        to_input_u8_into(&img, 40, 128, &mut same);
        for (x, y) in (0..128).flat_map(|x| (0..40).map(move |y| (x, y))) {
            for c in 0..3 {
                assert_eq!(
                    same[(c * 40 + y) * 128 + x],
                    img.get_pixel(x as u32, y as u32)[c]
                );
            }
        }
        // Resized: within half a level of the direct formula's value.
        for (h, w) in [(10, 32), (13, 50), (40, 77), (80, 256)] {
            let mut got = vec![0u8; 3 * h * w];
            to_input_u8_into(&img, h, w, &mut got);
            let want = reference(&img, h, w, false);
            for (g, v) in got.iter().zip(&want) {
                assert!(
                    (f32::from(*g) - v * 255.0).abs() <= 0.5 + 1e-3,
                    "{h}×{w}: {g} vs {v}"
                );
            }
        }
    }
}

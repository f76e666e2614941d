//! The sharpen (3 × 3) and blur (5 × 5 box) kernels, with a circular horizontal axis and replicated rows.

use image::RgbImage;

/// A row with `pad` pixels of wrap-around on each side: columns −pad..W+pad as one contiguous slice, so
/// that the kernels below are plain sums of shifted slices, which the compiler vectorizes.
#[inline(always)]
fn wrapped_row(row: &[u8], pad: usize, out: &mut Vec<u8>) {
    let n = row.len();
    out.clear();
    for k in (1..=pad).rev() {
        let x = (n / 3 * pad - k).rem_euclid(n / 3) * 3;
        out.extend_from_slice(&row[x..x + 3]);
    }
    out.extend_from_slice(row);
    for k in 0..pad {
        let x = (k % (n / 3)) * 3;
        out.extend_from_slice(&row[x..x + 3]);
    }
}

/// Calls `$body` compiled for the widest vector extension the CPU has (AVX-512 BW, AVX2, or the baseline):
/// the same integer code, so the same bytes, only faster.
macro_rules! dispatch_wide {
    ($impl:ident($($arg:expr),*)) => {{
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx512f,avx512bw")]
            unsafe fn wide512(image: &RgbImage) -> RgbImage { $impl(image) }
            #[target_feature(enable = "avx2")]
            unsafe fn wide256(image: &RgbImage) -> RgbImage { $impl(image) }
            if crate::simd::avx512bw() {
                // SAFETY: the CPU supports AVX-512 F and BW (checked just above).
                return unsafe { wide512($($arg),*) };
            }
            if crate::simd::avx2() {
                // SAFETY: the CPU supports AVX2 (checked just above).
                return unsafe { wide256($($arg),*) };
            }
        }
        $impl($($arg),*)
    }};
}

/// Sharpen with `[[0,−1,0],[−1,5,−1],[0,−1,0]]` in integers, clamped.
#[must_use = "the function does not modify the original image"]
pub fn sharpen(image: &RgbImage) -> RgbImage {
    dispatch_wide!(sharpen_impl(image))
}

#[inline(always)]
fn sharpen_impl(image: &RgbImage) -> RgbImage {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let src = image.as_raw();
    let row = w * 3;
    let mut out = vec![0u8; src.len()];
    let mut mid = Vec::with_capacity(row + 6);
    for y in 0..h {
        let up = &src[y.saturating_sub(1) * row..][..row];
        let down = &src[(y + 1).min(h - 1) * row..][..row];
        wrapped_row(&src[y * row..][..row], 1, &mut mid);
        let (left, centre, right) = (&mid[..row], &mid[3..3 + row], &mid[6..6 + row]);
        let dst = &mut out[y * row..][..row];
        for i in 0..row {
            let v = 5 * i16::from(centre[i])
                - i16::from(left[i])
                - i16::from(right[i])
                - i16::from(up[i])
                - i16::from(down[i]);
            dst[i] = v.clamp(0, 255) as u8;
        }
    }
    RgbImage::from_raw(w as u32, h as u32, out).expect("same size")
}

/// [`sharpen`] in place.
pub fn sharpen_mut(image: &mut RgbImage) {
    *image = sharpen(image);
}

/// Box blur over 5 × 5: `out = (S + 12) div 25`, S the sum of the 25 neighbours.
#[must_use = "the function does not modify the original image"]
pub fn blur(image: &RgbImage) -> RgbImage {
    let mut out = image.clone();
    blur_mut(&mut out);
    out
}

/// [`blur`] in place, with no image-sized allocation: sums of 5 along each (wrapped) row, kept for the five
/// rows of the window, and their running sum down the columns (rows replicated at the edges). Row y is
/// written once the rows it needs have entered the window, and no later row needs it, so it can be
/// overwritten; writing it and sliding the window is one pass over the row.
pub fn blur_mut(image: &mut RgbImage) {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx512f,avx512bw")]
        unsafe fn wide512(image: &mut RgbImage) {
            blur_in_place(image)
        }
        #[target_feature(enable = "avx2")]
        unsafe fn wide256(image: &mut RgbImage) {
            blur_in_place(image)
        }
        if crate::simd::avx512bw() {
            // SAFETY: the CPU supports AVX-512 F and BW (checked just above).
            return unsafe { wide512(image) };
        }
        if crate::simd::avx2() {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { wide256(image) };
        }
    }
    blur_in_place(image)
}

/// Horizontal sums of 5 along one row, wrapped: ≤ 1275, fits u16.
#[inline(always)]
fn hsum5(row: &[u8], ext: &mut Vec<u8>, out: &mut Vec<u16>) {
    let n = row.len();
    wrapped_row(row, 2, ext);
    let (a, b, c, e, f) = (
        &ext[..n],
        &ext[3..3 + n],
        &ext[6..6 + n],
        &ext[9..9 + n],
        &ext[12..12 + n],
    );
    out.resize(n, 0);
    for i in 0..n {
        out[i] =
            u16::from(a[i]) + u16::from(b[i]) + u16::from(c[i]) + u16::from(e[i]) + u16::from(f[i]);
    }
}

/// How far into `buf` to start so that element `index` of the rest lies on a 64-byte boundary (< 32).
fn aligned_from(buf: &[u16], index: usize) -> usize {
    let address = buf.as_ptr() as usize + 2 * index;
    (64 - address % 64) % 64 / 2
}

#[inline(always)]
fn blur_in_place(image: &mut RgbImage) {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let row = w * 3;
    let data: &mut [u8] = image;
    let mut ext = Vec::with_capacity(row + 12);
    let clamp = |y: isize| y.clamp(0, h as isize - 1) as usize;
    // The five rows of horizontal sums in the window (a ring, slot y mod 5 holds row y − 2), and their
    // running sum (≤ 6375).
    // Both placed so that element 6, where the vector loop below starts, lies on a 64-byte boundary:
    // unaligned 512-bit loads and stores each straddle two cache lines.
    let mut ring_buf = vec![0u16; 5 * row + 32];
    let mut acc_buf = vec![0u16; row + 32];
    let (ring_at, acc_at) = (aligned_from(&ring_buf, 6), aligned_from(&acc_buf, 6));
    let ring = &mut ring_buf[ring_at..ring_at + 5 * row];
    let acc = &mut acc_buf[acc_at..acc_at + row];
    // The first and last two pixels' five taps, wrapped: the same byte offsets in every row, so found
    // once (found per value, they were a sixth of the blur's time on an AVX-512 CPU).
    let edges: Vec<(usize, [usize; 5])> = if w < 5 {
        Vec::new()
    } else {
        (0..6)
            .chain(row - 6..row)
            .map(|i| {
                let tap = |d: isize| (i as isize + 3 * d).rem_euclid(row as isize) as usize;
                (i, [tap(-2), tap(-1), tap(0), tap(1), tap(2)])
            })
            .collect()
    };
    for (slot, dy) in (-2..=2).enumerate() {
        let mut r = Vec::with_capacity(row);
        hsum5(&data[clamp(dy) * row..][..row], &mut ext, &mut r);
        ring[slot * row..][..row].copy_from_slice(&r);
        acc.iter_mut().zip(&r).for_each(|(a, &v)| *a += v);
    }
    for y in 0..h {
        let (head, tail) = data.split_at_mut((y + 1) * row);
        let dst = &mut head[y * row..];
        if y + 1 == h {
            dst.iter_mut()
                .zip(acc.iter())
                .for_each(|(o, &s)| *o = ((s + 12) / 25) as u8);
            break;
        }
        // One pass: write row y, then slide the window down a row, the leaving row's sums replaced by
        // the entering row's (below y, or the last row replicated, so not yet overwritten). The
        // entering row is read in place; only its first and last two pixels need the wrap-around.
        let entering = clamp(y as isize + 3) - (y + 1);
        let src = &tail[entering * row..][..row];
        let slot = &mut ring[(y % 5) * row..][..row];
        let (dst, acc) = (&mut dst[..row], &mut acc[..row]);
        let mut slide = |i: usize, new: u16| {
            let s = acc[i];
            dst[i] = ((s + 12) / 25) as u8;
            acc[i] = s - slot[i] + new;
            slot[i] = new;
        };
        if w < 5 {
            for i in 0..row {
                let x = i / 3;
                let new = (-2..=2)
                    .map(|d: isize| {
                        u16::from(src[(x as isize + d).rem_euclid(w as isize) as usize * 3 + i % 3])
                    })
                    .sum();
                slide(i, new);
            }
            continue;
        }
        for &(i, taps) in &edges {
            let new = taps.iter().map(|&t| u16::from(src[t])).sum();
            slide(i, new);
        }
        let n = row - 12;
        let (a, b, c, e, f) = (
            &src[..n],
            &src[3..3 + n],
            &src[6..6 + n],
            &src[9..9 + n],
            &src[12..12 + n],
        );
        let (dst, acc, slot) = (&mut dst[6..6 + n], &mut acc[6..6 + n], &mut slot[6..6 + n]);
        for i in 0..n {
            let s = acc[i];
            dst[i] = ((s + 12) / 25) as u8;
            let new = u16::from(a[i])
                + u16::from(b[i])
                + u16::from(c[i])
                + u16::from(e[i])
                + u16::from(f[i]);
            acc[i] = s - slot[i] + new;
            slot[i] = new;
        }
    }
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
        for (w, h) in [(2, 1), (3, 2), (4, 3), (5, 6), (6, 1), (7, 5), (16, 9)] {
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
    fn wide_and_baseline_builds_agree() {
        let img = RgbImage::from_fn(61, 9, |x, y| {
            image::Rgb([
                (x * 37 + y * 11) as u8,
                (x * y * 5) as u8,
                255 - (x * 9) as u8,
            ])
        });
        let mut base = img.clone();
        blur_in_place(&mut base);
        assert_eq!(blur(&img), base);
        assert_eq!(sharpen(&img), sharpen_impl(&img));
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

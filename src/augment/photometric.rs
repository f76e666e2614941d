//! Functions for changing brightness, contrast, histogram and saturation (docs/effects.md).

use image::RgbImage;

/// `v.round()` (half away from zero) as truncation plus a correction by the (exact) remainder: the
/// same values, but a form that vectorizes (`trunc` is one instruction on SSE4.1 and AVX).
#[inline(always)]
pub fn round_half_away(v: f64) -> f64 {
    let t = v.trunc();
    let r = v - t;
    t + f64::from(u8::from(r >= 0.5)) - f64::from(u8::from(r <= -0.5))
}

/// Global brightness: `out = clamp(I + c)` on every channel.
#[must_use = "the function does not modify the original image"]
pub fn brightness(image: &RgbImage, c: i32) -> RgbImage {
    // Written straight from the source (no copy first).
    let shift = brightened(c);
    let data: Vec<u8> = image.as_raw().iter().map(|&v| shift(v)).collect();
    RgbImage::from_raw(image.width(), image.height(), data).expect("same size")
}

/// [`brightness`] in place.
pub fn brightness_mut(image: &mut RgbImage, c: i32) {
    let shift = brightened(c);
    let data: &mut [u8] = image;
    data.iter_mut().for_each(|v| *v = shift(*v));
}

/// One byte's `clamp(v + c)`, as a saturating add then a saturating subtract of which one is zero:
/// branch-free byte arithmetic, which the compiler turns into packed instructions.
fn brightened(c: i32) -> impl Fn(u8) -> u8 {
    let up = c.clamp(0, 255) as u8;
    let down = (-c).clamp(0, 255) as u8;
    move |v| v.saturating_add(up).saturating_sub(down)
}

/// The 256-entry table of `contrast(c)`: `clamp(round(64 + c·(v − 64)))`.
pub fn contrast_lut(c: f64) -> [u8; 256] {
    std::array::from_fn(|v| (64.0 + c * (v as f64 - 64.0)).round().clamp(0.0, 255.0) as u8)
}

/// Contrast about grey level 64: `out = clamp(round(64 + c·(I − 64)))`.
#[must_use = "the function does not modify the original image"]
pub fn contrast(image: &RgbImage, c: f64) -> RgbImage {
    let mut out = image.clone();
    contrast_mut(&mut out, c);
    out
}

/// [`contrast`] in place.
pub fn contrast_mut(image: &mut RgbImage, c: f64) {
    let lut = contrast_lut(c);
    let data: &mut [u8] = image;
    apply_lut(data, &lut);
}

/// `v = lut[v]` for every byte of `data`.
fn apply_lut(data: &mut [u8], lut: &[u8; 256]) {
    #[cfg(target_arch = "x86_64")]
    let data = if crate::simd::avx2() {
        let whole = data.len() / 32 * 32;
        let (head, tail) = data.split_at_mut(whole);
        // SAFETY: the CPU has AVX2 (checked just above).
        unsafe { apply_lut_avx2(head, lut) };
        tail
    } else {
        data
    };
    data.iter_mut().for_each(|v| *v = lut[usize::from(*v)]);
}

/// [`apply_lut`] 32 bytes at a time, for a length that is a multiple of 32: the table as sixteen
/// 16-entry tables, each looked up by the low nibble and kept where the high nibble selects it.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn apply_lut_avx2(data: &mut [u8], lut: &[u8; 256]) {
    use std::arch::x86_64::*;
    let tables: [__m256i; 16] = std::array::from_fn(|t| {
        let sixteen: [u8; 16] = lut[t * 16..t * 16 + 16].try_into().expect("16 entries");
        // SAFETY: an unaligned 16-byte load from a 16-byte array.
        _mm256_broadcastsi128_si256(unsafe { _mm_loadu_si128(sixteen.as_ptr().cast()) })
    });
    let nibble = _mm256_set1_epi8(0x0F);
    for chunk in data.chunks_exact_mut(32) {
        // SAFETY: 32-byte unaligned load and store within the chunk.
        let v = unsafe { _mm256_loadu_si256(chunk.as_ptr().cast()) };
        let lo = _mm256_and_si256(v, nibble);
        let hi = _mm256_and_si256(_mm256_srli_epi16(v, 4), nibble);
        let mut out = _mm256_setzero_si256();
        for (t, table) in tables.iter().enumerate() {
            let here = _mm256_cmpeq_epi8(hi, _mm256_set1_epi8(t as i8));
            out = _mm256_or_si256(out, _mm256_and_si256(here, _mm256_shuffle_epi8(*table, lo)));
        }
        unsafe { _mm256_storeu_si256(chunk.as_mut_ptr().cast(), out) };
    }
}

/// The equalization table of one channel's histogram (as `cv2.equalizeHist`), or `None` for a constant
/// channel, which stays unchanged.
pub fn equalize_lut(hist: &[u64; 256]) -> Option<[u8; 256]> {
    let n: u64 = hist.iter().sum();
    let i0 = hist.iter().position(|&h| h > 0)?;
    let d = n - hist[i0];
    if d == 0 {
        return None;
    }
    let mut lut = [0u8; 256];
    let mut cum = 0u64;
    for v in i0..256 {
        if v > i0 {
            cum += hist[v];
        }
        lut[v] = ((2 * 255 * cum + d) / (2 * d)) as u8;
    }
    Some(lut)
}

/// Histogram equalization of each channel independently.
#[must_use = "the function does not modify the original image"]
pub fn equalize(image: &RgbImage) -> RgbImage {
    let mut out = image.clone();
    equalize_mut(&mut out);
    out
}

/// [`equalize`] in place.
pub fn equalize_mut(image: &mut RgbImage) {
    let mut hist = [[0u64; 256]; 3];
    for px in image.as_raw().chunks_exact(3) {
        for c in 0..3 {
            hist[c][usize::from(px[c])] += 1;
        }
    }
    let luts: [Option<[u8; 256]>; 3] = std::array::from_fn(|c| equalize_lut(&hist[c]));
    let identity: [u8; 256] = std::array::from_fn(|v| v as u8);
    let luts = luts.map(|l| l.unwrap_or(identity));
    let data: &mut [u8] = image;
    for px in data.chunks_exact_mut(3) {
        for c in 0..3 {
            px[c] = luts[c][usize::from(px[c])];
        }
    }
}

/// Scales HSV saturation by `c` in closed form, keeping value (= max) and hue:
/// `S = (M − m)/M`, `S2 = min(1, c·S)`, `k = S2/S`, `out = clamp(round(M − (M − I)·k))`; grey pixels stay.
#[must_use = "the function does not modify the original image"]
pub fn saturation(image: &RgbImage, c: f64) -> RgbImage {
    let mut out = image.clone();
    saturation_mut(&mut out, c);
    out
}

/// [`saturation`] in place.
pub fn saturation_mut(image: &mut RgbImage, c: f64) {
    let data: &mut [u8] = image;
    #[cfg(target_arch = "x86_64")]
    {
        if crate::simd::avx512bw() {
            // SAFETY: the CPU supports AVX-512 F and BW (checked just above).
            unsafe { saturation_all_avx512(data, c) };
            return;
        }
        if crate::simd::avx2() {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { saturation_all_avx2(data, c) };
            return;
        }
    }
    saturation_all::<LANES>(data, c);
}

#[inline(always)]
fn saturation_all<const LANES: usize>(data: &mut [u8], c: f64) {
    let mut blocks = data.chunks_exact_mut(3 * LANES);
    for block in &mut blocks {
        saturation_block::<LANES>(block, c);
    }
    for px in blocks.into_remainder().chunks_exact_mut(3) {
        saturation_pixel(px, c);
    }
}

/// Pixels per block of the vectorized saturation loop: two with AVX2 and the baseline (measured on
/// an AMD EPYC, AVX2: 317 µs on the benchmark panorama, against 382 with four and 465 with eight —
/// the planar copies of wider blocks cost more than they save), eight with AVX-512 (one register of
/// f64 lanes).
const LANES: usize = 2;
const LANES_AVX512: usize = 8;

/// One pixel, exactly as the spec writes it.
fn saturation_pixel(px: &mut [u8], c: f64) {
    let mx = px[0].max(px[1]).max(px[2]);
    let mn = px[0].min(px[1]).min(px[2]);
    if mx == mn {
        return;
    }
    let m = f64::from(mx);
    let s = (m - f64::from(mn)) / m;
    let k = (c * s).min(1.0) / s;
    for v in px.iter_mut() {
        *v = round_half_away(m - (m - f64::from(*v)) * k).clamp(0.0, 255.0) as u8;
    }
}

/// `LANES` pixels at once with the same arithmetic as [`saturation_pixel`], written as straight-line
/// array code so that the compiler can vectorize the divisions; grey pixels are kept by a select.
#[inline(always)]
fn saturation_block<const LANES: usize>(block: &mut [u8], c: f64) {
    // Planar copies of the channels, so that every loop below runs over contiguous lanes.
    let mut bytes = [[0u8; LANES]; 3];
    for p in 0..LANES {
        for (k, plane) in bytes.iter_mut().enumerate() {
            plane[p] = block[3 * p + k];
        }
    }
    let mut mx = [0f64; LANES];
    let mut mn = [0f64; LANES];
    let mut k = [0f64; LANES];
    for p in 0..LANES {
        mx[p] = f64::from(bytes[0][p].max(bytes[1][p]).max(bytes[2][p]));
        mn[p] = f64::from(bytes[0][p].min(bytes[1][p]).min(bytes[2][p]));
        // A grey pixel (mx = mn) gives s = 0 and k = NaN here; it is kept as it is below.
        let s = (mx[p] - mn[p]) / mx[p].max(1.0);
        k[p] = (c * s).min(1.0) / s;
    }
    // 2^52: adding it to an integer-valued f64 in 0..=255 puts the integer in the low mantissa bits,
    // an exact conversion that vectorizes (a saturating `as u8` does not).
    const MAGIC: f64 = 4_503_599_627_370_496.0;
    for plane in bytes.iter_mut() {
        for p in 0..LANES {
            let v = round_half_away(mx[p] - (mx[p] - f64::from(plane[p])) * k[p]).clamp(0.0, 255.0);
            let out = (v + MAGIC).to_bits() as u8;
            plane[p] = if mx[p] == mn[p] { plane[p] } else { out };
        }
    }
    for p in 0..LANES {
        for (k, plane) in bytes.iter().enumerate() {
            block[3 * p + k] = plane[p];
        }
    }
}

/// [`saturation_all`] compiled for AVX2 (its wider registers and instructions); the same results.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn saturation_all_avx2(data: &mut [u8], c: f64) {
    saturation_all::<LANES>(data, c);
}

/// [`saturation_all`] compiled for AVX-512, eight pixels a block (one register of f64 lanes); the same results.
///
/// # Safety
/// The CPU must support AVX-512 F and BW.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw")]
unsafe fn saturation_all_avx512(data: &mut [u8], c: f64) {
    saturation_all::<LANES_AVX512>(data, c);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(pixels: &[[u8; 3]], w: u32) -> RgbImage {
        RgbImage::from_raw(
            w,
            pixels.len() as u32 / w,
            pixels.iter().flatten().copied().collect(),
        )
        .unwrap()
    }

    #[test]
    fn saturation_gives_the_same_bytes_whatever_its_block_width() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let data: Vec<u8> = (0..3 * 1001)
            .map(|i| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                // Grey pixels among the others (a third of them).
                if i / 3 % 3 == 0 {
                    77
                } else {
                    (state >> 40) as u8
                }
            })
            .collect();
        for c in [0.0, 0.3, 1.0, 1.7, 4.0] {
            let mut by_pixel = data.clone();
            by_pixel
                .chunks_exact_mut(3)
                .for_each(|px| saturation_pixel(px, c));
            for run in [
                saturation_all::<1>,
                saturation_all::<2>,
                saturation_all::<8>,
            ] {
                let mut out = data.clone();
                run(&mut out, c);
                assert_eq!(out, by_pixel, "c = {c}");
            }
        }
    }

    #[test]
    fn round_half_away_is_f64_round() {
        let mut values = vec![
            0.5,
            1.5,
            2.5,
            -0.5,
            -2.5,
            0.49999999999999994,
            -0.49999999999999994,
            254.5,
            255.49999,
            0.0,
            -0.0,
            1e15 + 0.5,
        ];
        values.extend((0..20_000).map(|k| (k as f64) * 0.0137 - 60.0));
        for v in values {
            assert_eq!(round_half_away(v), v.round(), "{v}");
        }
    }

    #[test]
    fn brightness_saturates_at_both_ends() {
        let i = img(&[[0, 100, 250], [5, 255, 30]], 2);
        assert_eq!(brightness(&i, 10).as_raw(), &[10, 110, 255, 15, 255, 40]);
        assert_eq!(brightness(&i, -40).as_raw(), &[0, 60, 210, 0, 215, 0]);
        assert_eq!(brightness(&i, 1000).as_raw(), &[255; 6]);
    }

    #[test]
    fn the_vector_table_lookup_gives_the_tables_values() {
        // Every byte value, in several lengths (a tail shorter than a vector included), through the
        // dispatching path; the expectation is the table itself.
        let lut: [u8; 256] = std::array::from_fn(|v| (v as u8).wrapping_mul(167).wrapping_add(13));
        for len in [0, 5, 32, 256, 1000, 3 * 512] {
            let mut data: Vec<u8> = (0..len).map(|i| (i * 7 % 256) as u8).collect();
            let want: Vec<u8> = data.iter().map(|&v| lut[usize::from(v)]).collect();
            apply_lut(&mut data, &lut);
            assert_eq!(data, want, "length {len}");
        }
    }

    #[test]
    fn contrast_rounds_half_away_from_zero_about_64() {
        let lut = contrast_lut(0.5);
        assert_eq!(lut[64], 64);
        assert_eq!(lut[65], 65, "64.5 rounds up");
        assert_eq!(lut[63], 64, "63.5 rounds up too (half away from zero)");
        assert_eq!(lut[0], 32);
        assert_eq!(contrast_lut(1.5)[255], 255);
        assert_eq!(contrast_lut(1.5)[10], 0, "64 + 1.5·(−54) = −17 clamps to 0");
    }

    #[test]
    fn equalize_matches_hand_computed_values() {
        // Values 10 (×2), 20 (×1), 30 (×1): i0 = 10, D = 2; cum(20) = 1, cum(30) = 2.
        let mut h = [0u64; 256];
        h[10] = 2;
        h[20] = 1;
        h[30] = 1;
        let lut = equalize_lut(&h).unwrap();
        assert_eq!((lut[10], lut[20], lut[30]), (0, 128, 255)); // (510 + 2) div 4 = 128
        h = [0; 256];
        h[7] = 9;
        assert!(
            equalize_lut(&h).is_none(),
            "a constant channel is unchanged"
        );
    }

    #[test]
    fn vector_blocks_equal_single_pixels() {
        let data: Vec<u8> = (0..3 * 1000u32)
            .map(|k| (crate::seed::mix64(u64::from(k)) % 256) as u8)
            .collect();
        let mut grey = data.clone();
        grey[30..33].copy_from_slice(&[7, 7, 7]);
        for c in [0.0, 0.3, 1.0, 1.7, 2.0, 5.0] {
            let img = RgbImage::from_raw(1000, 1, grey.clone()).unwrap();
            let fast = saturation(&img, c);
            let mut slow = grey.clone();
            slow.chunks_exact_mut(3)
                .for_each(|px| saturation_pixel(px, c));
            assert_eq!(fast.as_raw(), &slow, "c = {c}");
        }
    }

    #[test]
    fn saturation_keeps_value_and_grey() {
        let i = img(&[[200, 100, 50], [90, 90, 90]], 2);
        let out = saturation(&i, 0.0);
        assert_eq!(out.as_raw(), &[200, 200, 200, 90, 90, 90]);
        let out = saturation(&i, 10.0);
        // S = 0.75 → S2 = 1, k = 4/3: G = 200 − 100·4/3 = 66.7 → 67, B = 200 − 150·4/3 = 0 (hue kept).
        assert_eq!(
            out.get_pixel(0, 0).0,
            [200, 67, 0],
            "fully saturated, value and hue kept"
        );
    }
}

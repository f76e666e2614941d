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
    let src = image.as_raw();
    #[cfg(target_arch = "x86_64")]
    if crate::simd::avx2() {
        let mut data = Vec::with_capacity(src.len());
        // SAFETY: the CPU supports AVX2 (checked just above).
        unsafe { brightness_avx2(src, data.spare_capacity_mut(), c) };
        // SAFETY: `brightness_avx2` wrote every one of the `src.len()` bytes.
        unsafe { data.set_len(src.len()) };
        return RgbImage::from_raw(image.width(), image.height(), data).expect("same size");
    }
    let shift = brightened(c);
    let data: Vec<u8> = src.iter().map(|&v| shift(v)).collect();
    RgbImage::from_raw(image.width(), image.height(), data).expect("same size")
}

/// [`brightness`]'s bytes of `src` written to `out` (as long), 32 at a time: the same saturating add
/// and subtract as [`brightened`]'s (the compiler's own vectors of it were 16 bytes wide).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn brightness_avx2(src: &[u8], out: &mut [std::mem::MaybeUninit<u8>], c: i32) {
    use std::arch::x86_64::*;
    assert_eq!(src.len(), out.len(), "as many bytes out as in");
    let (up, down) = brightness_shifts(c);
    let (vu, vd) = (_mm256_set1_epi8(up as i8), _mm256_set1_epi8(down as i8));
    let whole = src.len() / 32 * 32;
    for i in (0..whole).step_by(32) {
        // SAFETY: 32 bytes at `i` lie within both slices (`i + 32 <= whole <= len`).
        unsafe {
            let v = _mm256_loadu_si256(src.as_ptr().add(i).cast());
            let r = _mm256_subs_epu8(_mm256_adds_epu8(v, vu), vd);
            _mm256_storeu_si256(out.as_mut_ptr().add(i).cast(), r);
        }
    }
    let shift = brightened(c);
    for (o, &v) in out[whole..].iter_mut().zip(&src[whole..]) {
        o.write(shift(v));
    }
}

/// [`brightness_avx2`] in place.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn brightness_in_place_avx2(data: &mut [u8], c: i32) {
    use std::arch::x86_64::*;
    let (up, down) = brightness_shifts(c);
    let (vu, vd) = (_mm256_set1_epi8(up as i8), _mm256_set1_epi8(down as i8));
    let mut chunks = data.chunks_exact_mut(32);
    for chunk in &mut chunks {
        // SAFETY: a 32-byte load and store within the chunk.
        unsafe {
            let v = _mm256_loadu_si256(chunk.as_ptr().cast());
            let r = _mm256_subs_epu8(_mm256_adds_epu8(v, vu), vd);
            _mm256_storeu_si256(chunk.as_mut_ptr().cast(), r);
        }
    }
    let shift = brightened(c);
    for v in chunks.into_remainder() {
        *v = shift(*v);
    }
}

/// What [`brightened`] adds and then subtracts, one of them zero.
fn brightness_shifts(c: i32) -> (u8, u8) {
    (c.clamp(0, 255) as u8, (-c).clamp(0, 255) as u8)
}

/// [`brightness`] in place.
pub fn brightness_mut(image: &mut RgbImage, c: i32) {
    let data: &mut [u8] = image;
    #[cfg(target_arch = "x86_64")]
    if crate::simd::avx2() {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { brightness_in_place_avx2(data, c) };
    }
    let shift = brightened(c);
    data.iter_mut().for_each(|v| *v = shift(*v));
}

/// One byte's `clamp(v + c)`, as a saturating add then a saturating subtract of which one is zero:
/// branch-free byte arithmetic, which the compiler turns into packed instructions.
fn brightened(c: i32) -> impl Fn(u8) -> u8 {
    let (up, down) = brightness_shifts(c);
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
    let hist = channel_histograms(image.as_raw());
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

/// The histogram of each channel of interleaved RGB `data`. Counted into four sets of counters, pixel
/// `i` into set `i mod 4`, added up at the end: neighbouring pixels are often alike, and one set would
/// make each count wait for the previous one's store to the same counter (2.3× slower measured).
fn channel_histograms(data: &[u8]) -> [[u64; 256]; 3] {
    let mut hist = [[0u64; 256]; 3];
    // u32 counters, emptied into `hist` after every 2^20 pixels (2^18 a set), so none can overflow.
    let mut sets = [[[0u32; 256]; 3]; 4];
    for chunk in data.chunks(12 << 20) {
        let mut quads = chunk.chunks_exact(12);
        for quad in &mut quads {
            for (set, px) in sets.iter_mut().zip(quad.chunks_exact(3)) {
                for c in 0..3 {
                    set[c][usize::from(px[c])] += 1;
                }
            }
        }
        for px in quads.remainder().chunks_exact(3) {
            for c in 0..3 {
                sets[0][c][usize::from(px[c])] += 1;
            }
        }
        for set in &mut sets {
            for (total, counts) in hist.iter_mut().zip(set.iter_mut()) {
                for (t, n) in total.iter_mut().zip(counts.iter_mut()) {
                    *t += u64::from(std::mem::take(n));
                }
            }
        }
    }
    hist
}

/// Scales HSV saturation by `c` in closed form, keeping value (= max) and hue:
/// `S = (M − m)/M`, `S2 = min(1, c·S)`, `k = S2/S`, `out = clamp(round(M − (M − I)·k))`; grey pixels stay.
#[must_use = "the function does not modify the original image"]
pub fn saturation(image: &RgbImage, c: f64) -> RgbImage {
    #[cfg(target_arch = "x86_64")]
    if vector_kernel(c) {
        // Written straight from the source (no copy first).
        let mut data = Vec::with_capacity(image.as_raw().len());
        // SAFETY: the CPU supports AVX2 (checked by `vector_kernel`).
        unsafe { avx2::saturation_into(image.as_raw(), &mut data, c) };
        return RgbImage::from_raw(image.width(), image.height(), data).expect("same size");
    }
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
        if vector_kernel(c) {
            // SAFETY: the CPU supports AVX2 (checked by `vector_kernel`).
            unsafe { avx2::saturation_in_place(data, c) };
            return;
        }
    }
    saturation_all::<LANES>(data, c);
}

/// Whether [`avx2`]'s kernel runs: an AVX2 CPU without AVX-512 (which has its own path) and a factor
/// in the effect's range (finite, ≥ 0), for which the kernel's shortcuts give the same bytes.
#[cfg(target_arch = "x86_64")]
fn vector_kernel(c: f64) -> bool {
    c.is_finite() && c >= 0.0 && !crate::simd::avx512bw() && crate::simd::avx2()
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

/// Pixels per block of the compiler-vectorized saturation loop: two for the portable path (measured on
/// an AMD EPYC compiled for AVX2: 317 µs on the benchmark panorama, against 382 with four and 465 with
/// eight — the planar copies of wider blocks cost more than they save), eight with AVX-512 (one register
/// of f64 lanes). With AVX2 alone, [`avx2`]'s hand-written kernel runs instead.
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

/// [`saturation_all`] compiled for AVX-512, eight pixels a block (one register of f64 lanes); the same results.
///
/// # Safety
/// The CPU must support AVX-512 F and BW.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw")]
unsafe fn saturation_all_avx512(data: &mut [u8], c: f64) {
    saturation_all::<LANES_AVX512>(data, c);
}

/// [`saturation_pixel`] eight pixels at a time with AVX2 (f64 in two registers of four lanes): the
/// same operations in the same order, so the same bytes; grey pixels are kept by a byte select.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    /// Byte shuffles that gather one channel of eight pixels (24 bytes, read as bytes 0–15 and 16–23)
    /// into the low eight bytes; -1 zeroes a byte.
    const fn gather(channel: usize) -> ([i8; 16], [i8; 16]) {
        let (mut lo, mut hi) = ([-1i8; 16], [-1i8; 16]);
        let mut p = 0;
        while p < 8 {
            let byte = 3 * p + channel;
            if byte < 16 {
                lo[p] = byte as i8;
            } else {
                hi[p] = (byte - 16) as i8;
            }
            p += 1;
        }
        (lo, hi)
    }

    /// The inverse: bytes 0–15 of the pixels from (R, G) in one register (R in bytes 0–7, G in 8–15)
    /// and B in another, then bytes 16–23 the same way.
    const fn scatter(first: usize) -> ([i8; 16], [i8; 16]) {
        let (mut rg, mut b) = ([-1i8; 16], [-1i8; 16]);
        let mut i = 0;
        while i < 16 {
            let byte = first + i;
            if byte < 24 {
                let (p, channel) = (byte / 3, byte % 3);
                match channel {
                    0 => rg[i] = p as i8,
                    1 => rg[i] = (8 + p) as i8,
                    _ => b[i] = p as i8,
                }
            }
            i += 1;
        }
        (rg, b)
    }

    /// The shuffles of R, G and B, and of the two output halves.
    const GATHER: [([i8; 16], [i8; 16]); 3] = [gather(0), gather(1), gather(2)];
    const SCATTER: [([i8; 16], [i8; 16]); 2] = [scatter(0), scatter(16)];

    /// Appends the saturation of `src`'s pixels to `out`.
    #[target_feature(enable = "avx2")]
    pub(super) fn saturation_into(src: &[u8], out: &mut Vec<u8>, c: f64) {
        let mut blocks = src.chunks_exact(24);
        for block in &mut blocks {
            out.extend_from_slice(&eight(block.try_into().expect("24 bytes"), c));
        }
        for px in blocks.remainder().chunks_exact(3) {
            let mut px: [u8; 3] = px.try_into().expect("3 bytes");
            super::saturation_pixel(&mut px, c);
            out.extend_from_slice(&px);
        }
    }

    /// The saturation of `data`'s pixels in place.
    #[target_feature(enable = "avx2")]
    pub(super) fn saturation_in_place(data: &mut [u8], c: f64) {
        let mut blocks = data.chunks_exact_mut(24);
        for block in &mut blocks {
            let pixels: [u8; 24] = (*block).try_into().expect("24 bytes");
            block.copy_from_slice(&eight(&pixels, c));
        }
        for px in blocks.into_remainder().chunks_exact_mut(3) {
            super::saturation_pixel(px, c);
        }
    }

    /// A byte shuffle's indices as a register.
    #[inline(always)]
    fn load(bytes: [i8; 16]) -> __m128i {
        // SAFETY: an unaligned 16-byte load from a 16-byte array.
        unsafe { _mm_loadu_si128(bytes.as_ptr().cast()) }
    }

    /// Eight u8 lanes (the low eight bytes of `v`) as f64, four in each register.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn wide(v: __m128i) -> [__m256d; 2] {
        let words = _mm256_cvtepu8_epi32(v);
        [
            _mm256_cvtepi32_pd(_mm256_castsi256_si128(words)),
            _mm256_cvtepi32_pd(_mm256_extracti128_si256::<1>(words)),
        ]
    }

    /// Eight pixels' saturation scaled by `c` (finite, ≥ 0: the callers check).
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn eight(px: &[u8; 24], c: f64) -> [u8; 24] {
        // SAFETY: loads of 16 and 8 bytes inside the 24-byte array.
        let (lo, hi) = unsafe {
            (
                _mm_loadu_si128(px.as_ptr().cast()),
                _mm_loadl_epi64(px.as_ptr().add(16).cast()),
            )
        };
        // No closures here: they would be compiled without AVX2, and called.
        let mut rgb = [_mm_setzero_si128(); 3];
        for (channel, (l, h)) in rgb.iter_mut().zip(GATHER) {
            *channel = _mm_or_si128(_mm_shuffle_epi8(lo, load(l)), _mm_shuffle_epi8(hi, load(h)));
        }
        let mx8 = _mm_max_epu8(_mm_max_epu8(rgb[0], rgb[1]), rgb[2]);
        let mn8 = _mm_min_epu8(_mm_min_epu8(rgb[0], rgb[1]), rgb[2]);
        let (one, half, cv) = (_mm256_set1_pd(1.0), _mm256_set1_pd(0.5), _mm256_set1_pd(c));
        let (mx, mn) = (wide(mx8), wide(mn8));
        // s = (M − m) / max(M, 1), k = min(c·s, 1) / s: a grey pixel gives NaN, replaced below.
        let mut k = [_mm256_setzero_pd(); 2];
        for h in 0..2 {
            let s = _mm256_div_pd(_mm256_sub_pd(mx[h], mn[h]), _mm256_max_pd(mx[h], one));
            k[h] = _mm256_div_pd(_mm256_min_pd(_mm256_mul_pd(cv, s), one), s);
        }
        let grey = _mm_cmpeq_epi8(mx8, mn8);
        let mut out = [_mm_setzero_si128(); 3];
        for (o, channel) in out.iter_mut().zip(rgb) {
            let v = wide(channel);
            let mut ints = [_mm_setzero_si128(); 2];
            for h in 0..2 {
                let v = _mm256_sub_pd(mx[h], _mm256_mul_pd(_mm256_sub_pd(mx[h], v[h]), k[h]));
                // round_half_away, then the clamp to 0..=255: truncate, add one where the remainder
                // is at least one half. The remainder's "− 1 at −0.5 or below" is left out: it only
                // changes values below zero, which the clamp makes 0 either way; the clamp itself is
                // the saturating packs below (v ≤ M ≤ 255 for c ≥ 0).
                let t = _mm256_round_pd::<{ _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC }>(v);
                let r = _mm256_sub_pd(v, t);
                let up = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(r, half), one);
                ints[h] = _mm256_cvttpd_epi32(_mm256_add_pd(t, up));
            }
            let bytes = _mm_packus_epi16(_mm_packs_epi32(ints[0], ints[1]), _mm_setzero_si128());
            *o = _mm_blendv_epi8(bytes, channel, grey);
        }
        let rg = _mm_unpacklo_epi64(out[0], out[1]);
        let mut result = [0u8; 32];
        for (part, (s_rg, s_b)) in SCATTER.into_iter().enumerate() {
            let v = _mm_or_si128(
                _mm_shuffle_epi8(rg, load(s_rg)),
                _mm_shuffle_epi8(out[2], load(s_b)),
            );
            // SAFETY: a 16-byte store at 0 or 16 of a 32-byte array.
            unsafe { _mm_storeu_si128(result.as_mut_ptr().add(16 * part).cast(), v) };
        }
        result[..24].try_into().expect("24 bytes")
    }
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
            // Each vector path this CPU can run, whichever the dispatcher would pick: the AVX2 kernel
            // runs in production only on AVX2 CPUs without AVX-512, so an AVX-512 machine tests it here.
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx2") {
                    let mut into = Vec::new();
                    // SAFETY: the CPU has AVX2 (checked just above).
                    unsafe { avx2::saturation_into(&data, &mut into, c) };
                    assert_eq!(into, by_pixel, "AVX2 into, c = {c}");
                    let mut in_place = data.clone();
                    // SAFETY: as above.
                    unsafe { avx2::saturation_in_place(&mut in_place, c) };
                    assert_eq!(in_place, by_pixel, "AVX2 in place, c = {c}");
                }
                if std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512bw")
                {
                    let mut out = data.clone();
                    // SAFETY: the CPU has AVX-512 F and BW (checked just above).
                    unsafe { saturation_all_avx512(&mut out, c) };
                    assert_eq!(out, by_pixel, "AVX-512, c = {c}");
                }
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
    fn brightness_of_every_byte_value_in_vectors_and_their_tail_is_the_clamped_sum() {
        // 1,029 bytes: 32 whole vectors of every value (and more), then a 5-byte tail.
        let data: Vec<u8> = (0..1029u32).map(|i| (i * 7 % 256) as u8).collect();
        let i = RgbImage::from_raw(343, 1, data.clone()).expect("sized");
        for c in [-300, -255, -128, -1, 0, 1, 77, 255, 300] {
            let want: Vec<u8> = data
                .iter()
                .map(|&v| (i32::from(v) + c).clamp(0, 255) as u8)
                .collect();
            assert_eq!(brightness(&i, c).as_raw(), &want, "c = {c}");
            let mut in_place = i.clone();
            brightness_mut(&mut in_place, c);
            assert_eq!(in_place.as_raw(), &want, "in place, c = {c}");
        }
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
    fn the_split_histograms_count_every_pixel_once() {
        // Lengths around the four-pixel step, on smooth data (runs of equal pixels) and on noise.
        for pixels in [0usize, 1, 3, 4, 5, 7, 4097] {
            for smooth in [true, false] {
                let data: Vec<u8> = (0..3 * pixels as u64)
                    .map(|i| {
                        if smooth {
                            (i / 3 / 6 * (i % 3 + 1)) as u8
                        } else {
                            (crate::seed::mix64(i) % 256) as u8
                        }
                    })
                    .collect();
                let mut want = [[0u64; 256]; 3];
                for (i, &v) in data.iter().enumerate() {
                    want[i % 3][usize::from(v)] += 1;
                }
                assert!(
                    channel_histograms(&data) == want,
                    "{pixels} pixels, smooth {smooth}"
                );
            }
        }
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
    fn saturation_gives_the_per_pixel_bytes_on_a_grid_of_colours_in_place_and_not() {
        // Every colour of a grid over the cube (its faces, where the clamps act, included), in an
        // image whose width leaves a tail the 8-pixel kernel does not cover; both entry points, which
        // take the CPU's vector path where it has one.
        let levels: Vec<u8> = (0..=255u8).step_by(5).chain([1, 254]).collect();
        let mut pixels = Vec::new();
        for &r in &levels {
            for &g in &levels {
                pixels.extend(levels.iter().map(|&b| [r, g, b]));
            }
        }
        let width = 1001;
        let height = pixels.len().div_ceil(width);
        let mut data: Vec<u8> = pixels.iter().flatten().copied().collect();
        data.resize(width * height * 3, 77);
        let image = RgbImage::from_raw(width as u32, height as u32, data.clone()).unwrap();
        for c in [0.0, 0.25, 0.3, 0.5, 0.7, 1.0, 1.3, 1.7, 2.0, 3.0, 1e6] {
            let mut want = data.clone();
            want.chunks_exact_mut(3)
                .for_each(|px| saturation_pixel(px, c));
            assert!(saturation(&image, c).as_raw() == &want, "c = {c}");
            let mut in_place = image.clone();
            saturation_mut(&mut in_place, c);
            assert!(in_place.as_raw() == &want, "in place, c = {c}");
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

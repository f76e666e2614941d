//! RGB to the three planes the encoder transforms, as libjpeg makes them for 4:2:0: YCbCr by JFIF's
//! 16-bit fixed-point equations, each row extended to whole MCUs by repeating its last pixel, chroma
//! averaged over 2×2 with libjpeg's alternating 1, 2 rounding bias, and the planes extended down to
//! whole MCU rows by repeating their last row (the full-resolution rows first to an even count).

/// The planes of one image: Y at full resolution, Cb and Cr at half in each direction, each padded;
/// empty by default, then filled (and refilled, reusing the buffers) by [`Planes::fill`].
#[derive(Default)]
pub(super) struct Planes {
    pub y: Vec<u8>,
    pub cb: Vec<u8>,
    pub cr: Vec<u8>,
    /// Row length of `y` (a multiple of 16); the chroma planes' rows are half as long.
    pub y_stride: usize,
    /// Scratch: two full-resolution rows of Cb, then of Cr.
    rows: Vec<u8>,
}

// FIX(x) = round(x · 2^16), JFIF's coefficients.
const Y_R: i32 = 19595; // 0.29900
const Y_G: i32 = 38470; // 0.58700
const Y_B: i32 = 7471; // 0.11400
const CB_R: i32 = 11059; // 0.16874
const CB_G: i32 = 21709; // 0.33126
const CR_G: i32 = 27439; // 0.41869
const CR_B: i32 = 5329; // 0.08131
const HALF: i32 = 32768; // 0.5
const ONE_HALF: i32 = 1 << 15;
const CBCR_OFFSET: i32 = 128 << 16;

/// One pixel's Y, Cb, Cr (libjpeg's `rgb_ycc_convert`: the chroma rounding adds one half less one).
#[inline(always)]
fn ycc(r: i32, g: i32, b: i32) -> (u8, u8, u8) {
    let y = (Y_R * r + Y_G * g + Y_B * b + ONE_HALF) >> 16;
    let cb = (-CB_R * r - CB_G * g + HALF * b + CBCR_OFFSET + ONE_HALF - 1) >> 16;
    let cr = (HALF * r - CR_G * g - CR_B * b + CBCR_OFFSET + ONE_HALF - 1) >> 16;
    (y as u8, cb as u8, cr as u8)
}

impl Planes {
    /// Makes these the padded planes of `rgb` (`width`×`height`, 3 bytes a pixel, rows packed) turned
    /// by `roll` < `width` columns (column x comes from column (x − roll) mod width); `avx2` lets the
    /// vector paths run (the caller checked the CPU).
    #[inline(always)]
    pub(super) fn fill(
        &mut self,
        rgb: &[u8],
        roll: usize,
        width: usize,
        height: usize,
        avx2: bool,
    ) {
        let mcus_x = width.div_ceil(16);
        let mcus_y = height.div_ceil(16);
        let y_stride = mcus_x * 16;
        let c_stride = mcus_x * 8;
        // Every byte is written below, so stale contents of reused buffers never show.
        self.y.resize(y_stride * mcus_y * 16, 0);
        self.cb.resize(c_stride * mcus_y * 8, 0);
        self.cr.resize(c_stride * mcus_y * 8, 0);
        self.rows.resize(4 * y_stride, 0);
        self.y_stride = y_stride;
        // Two full-resolution rows of each chroma component, padded to `y_stride`.
        let (cb_rows, cr_rows) = self.rows.split_at_mut(2 * y_stride);
        let pairs = height.div_ceil(2);
        for pair in 0..pairs {
            for half in 0..2 {
                // An odd height repeats its last row to complete the pair (libjpeg's conversion buffer).
                let src_row = (pair * 2 + half).min(height - 1);
                let src = &rgb[src_row * width * 3..(src_row + 1) * width * 3];
                let y_row = &mut self.y[(pair * 2 + half) * y_stride..][..y_stride];
                let cb_row = &mut cb_rows[half * y_stride..][..y_stride];
                let cr_row = &mut cr_rows[half * y_stride..][..y_stride];
                // Turned by `roll` columns: the row's last `roll` pixels come first.
                let split = (width - roll) * 3;
                let (y_head, y_tail) = y_row.split_at_mut(roll);
                let (cb_head, cb_tail) = cb_row.split_at_mut(roll);
                let (cr_head, cr_tail) = cr_row.split_at_mut(roll);
                convert_row(&src[split..], y_head, cb_head, cr_head, avx2);
                convert_row(&src[..split], y_tail, cb_tail, cr_tail, avx2);
                for row in [y_row, cb_row, cr_row] {
                    let last = row[width - 1];
                    row[width..].fill(last);
                }
            }
            let out = pair * c_stride;
            downsample(cb_rows, y_stride, &mut self.cb[out..out + c_stride], avx2);
            downsample(cr_rows, y_stride, &mut self.cr[out..out + c_stride], avx2);
        }
        repeat_last_row(&mut self.y, y_stride, pairs * 2);
        repeat_last_row(&mut self.cb, c_stride, pairs);
        repeat_last_row(&mut self.cr, c_stride, pairs);
    }
}

/// Converts the pixels of `src` into the first `src.len() / 3` entries of the three rows.
#[inline(always)]
fn convert_row(src: &[u8], y_row: &mut [u8], cb_row: &mut [u8], cr_row: &mut [u8], avx2: bool) {
    #[cfg(target_arch = "x86_64")]
    let done = if avx2 {
        // SAFETY: the caller checked that the CPU has AVX2.
        unsafe { avx2::convert(src, y_row, cb_row, cr_row) }
    } else {
        0
    };
    #[cfg(not(target_arch = "x86_64"))]
    let done = {
        let _ = avx2;
        0
    };
    let n = src.len() / 3;
    let (y_row, cb_row, cr_row) = (
        &mut y_row[done..n],
        &mut cb_row[done..n],
        &mut cr_row[done..n],
    );
    for (i, px) in src[done * 3..].chunks_exact(3).enumerate() {
        let (y, cb, cr) = ycc(i32::from(px[0]), i32::from(px[1]), i32::from(px[2]));
        y_row[i] = y;
        cb_row[i] = cb;
        cr_row[i] = cr;
    }
}

/// libjpeg's `h2v2_downsample`: the mean of each 2×2, rounded with a bias of 1, 2, 1, 2, … along the row.
#[inline(always)]
fn downsample(two_rows: &[u8], stride: usize, out: &mut [u8], avx2: bool) {
    let (r0, r1) = two_rows.split_at(stride);
    #[cfg(target_arch = "x86_64")]
    let done = if avx2 {
        // SAFETY: the caller checked that the CPU has AVX2.
        unsafe { avx2::downsample(r0, r1, out) }
    } else {
        0
    };
    #[cfg(not(target_arch = "x86_64"))]
    let done = {
        let _ = avx2;
        0
    };
    for (x, o) in out.iter_mut().enumerate().skip(done) {
        let bias = 1 + (x as u32 & 1);
        let s = u32::from(r0[2 * x])
            + u32::from(r0[2 * x + 1])
            + u32::from(r1[2 * x])
            + u32::from(r1[2 * x + 1]);
        *o = ((s + bias) >> 2) as u8;
    }
}

/// Copies row `filled - 1` of `plane` over every row after it.
#[inline(always)]
fn repeat_last_row(plane: &mut [u8], stride: usize, filled: usize) {
    let (done, rest) = plane.split_at_mut(filled * stride);
    let last = &done[(filled - 1) * stride..];
    for row in rest.chunks_exact_mut(stride) {
        row.copy_from_slice(last);
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::*;
    use std::arch::x86_64::*;

    /// [`convert_row`]'s pixels eight at a time, the same integers: each group reads its own 24 bytes
    /// (two 16-byte loads, 8 apart), and a row that is not a whole number of groups ends with a group
    /// over its last eight pixels (some converted twice, to the same values), so every pixel of a row
    /// of at least eight is converted here. Returns how many pixels it converted: all, or none.
    #[target_feature(enable = "avx2")]
    pub(super) fn convert(src: &[u8], y: &mut [u8], cb: &mut [u8], cr: &mut [u8]) -> usize {
        let n = src.len() / 3;
        // Per 128-bit half: bytes 0, 3, 6, 9 (+1 for G, +2 for B) into the low byte of each 32-bit lane.
        // Each 32-bit lane gets one pixel's two channels as 16-bit halves (`first`, `second`), for
        // `_mm256_madd_epi16`: one instruction for two products and their sum.
        // The upper half's pixels lie 4 bytes into its load.
        let pick = |first: i8, second: i8| {
            let bytes: [i8; 32] = std::array::from_fn(|i| {
                let px = 3 * (i % 16 / 4) as i8 + if i < 16 { 0 } else { 4 };
                match i % 4 {
                    0 => px + first,
                    2 => px + second,
                    _ => -1,
                }
            });
            unsafe { _mm256_loadu_si256(bytes.as_ptr().cast()) }
        };
        let (p_rg, p_bg) = (pick(0, 1), pick(2, 1));
        // A pair of 16-bit factors for the lanes' (low, high) halves.
        let pair = |lo: i32, hi: i32| _mm256_set1_epi32((hi << 16) | (lo & 0xFFFF));
        // Y_G does not fit 16 signed bits: G·Y_G = G·(Y_G − 2^14) + G·2^14, the second with B.
        let (y_rg, y_bg) = (pair(Y_R, Y_G - (1 << 14)), pair(Y_B, 1 << 14));
        let (cb_rg, cr_bg) = (pair(CB_R, CB_G), pair(CR_B, CR_G));
        let madd = _mm256_madd_epi16;
        let add = _mm256_add_epi32;
        let sub = _mm256_sub_epi32;
        let offset = _mm256_set1_epi32(CBCR_OFFSET + ONE_HALF - 1);
        let one_half = _mm256_set1_epi32(ONE_HALF);
        // The low half of each lane times 2^15 (R of an (R, G) lane, B of a (B, G) one).
        let low_x_half = |v: __m256i| _mm256_srli_epi32(_mm256_slli_epi32(v, 16), 1);
        // Eight pixels from byte 3·x (the 24 bytes there: two 16-byte loads, 8 apart): Y, Cb, Cr in
        // the low 8 bits of 32-bit lanes.
        let eight = |x: usize| -> [__m256i; 3] {
            assert!(x * 3 + 24 <= src.len());
            // SAFETY: bytes 3·x .. 3·x + 24 lie inside `src` (checked above).
            let v = unsafe {
                let p = src.as_ptr().add(x * 3);
                _mm256_set_m128i(_mm_loadu_si128(p.add(8).cast()), _mm_loadu_si128(p.cast()))
            };
            let (rg, bg) = (_mm256_shuffle_epi8(v, p_rg), _mm256_shuffle_epi8(v, p_bg));
            let yv = add(add(madd(rg, y_rg), madd(bg, y_bg)), one_half);
            let cbv = sub(add(low_x_half(bg), offset), madd(rg, cb_rg));
            let crv = sub(add(low_x_half(rg), offset), madd(bg, cr_bg));
            [yv, cbv, crv].map(|v| _mm256_srli_epi32(v, 16))
        };
        if n < 8 {
            return 0;
        }
        let mut x = 0;
        // Sixteen pixels a round, packed together: each 32-bit group of the packed bytes holds four
        // pixels, in the order a0–3, b0–3, (copies), a4–7, b4–7 across the two halves.
        let order = _mm256_setr_epi32(0, 4, 1, 5, 0, 0, 0, 0);
        while x + 16 <= n {
            let (a, b) = (eight(x), eight(x + 8));
            for ((va, vb), out) in a.into_iter().zip(b).zip([&mut *y, &mut *cb, &mut *cr]) {
                let words = _mm256_packus_epi32(va, vb);
                let bytes = _mm256_permutevar8x32_epi32(_mm256_packus_epi16(words, words), order);
                let mut sixteen = [0u8; 16];
                // SAFETY: a 16-byte store into a 16-byte array.
                unsafe {
                    _mm_storeu_si128(sixteen.as_mut_ptr().cast(), _mm256_castsi256_si128(bytes))
                };
                out[x..x + 16].copy_from_slice(&sixteen);
            }
            x += 16;
        }
        // What is left (fewer than 16 pixels): a group at x, then one that ends at the row's end.
        while x < n {
            let at = x.min(n - 8);
            for (v, out) in eight(at).into_iter().zip([&mut *y, &mut *cb, &mut *cr]) {
                let bytes = _mm256_packus_epi16(_mm256_packus_epi32(v, v), _mm256_setzero_si256());
                let bytes = _mm256_permutevar8x32_epi32(bytes, order);
                let eight = (_mm256_extract_epi64::<0>(bytes) as u64).to_le_bytes();
                out[at..at + 8].copy_from_slice(&eight);
            }
            x = at + 8;
        }
        n
    }

    /// [`downsample`]'s outputs sixteen at a time (32 bytes of each row); returns how many it wrote.
    #[target_feature(enable = "avx2")]
    pub(super) fn downsample(r0: &[u8], r1: &[u8], out: &mut [u8]) -> usize {
        let ones = _mm256_set1_epi8(1);
        let bias = _mm256_set1_epi32(0x0002_0001); // 1, 2, 1, 2, … as 16-bit lanes
        let mut x = 0;
        while 2 * x + 32 <= r0.len().min(r1.len()) && x + 16 <= out.len() {
            // SAFETY: 32 bytes at 2x lie in both rows (the loop's condition).
            let (a, b) = unsafe {
                (
                    _mm256_loadu_si256(r0.as_ptr().add(2 * x).cast()),
                    _mm256_loadu_si256(r1.as_ptr().add(2 * x).cast()),
                )
            };
            let sums =
                _mm256_add_epi16(_mm256_maddubs_epi16(a, ones), _mm256_maddubs_epi16(b, ones));
            let v = _mm256_srli_epi16(_mm256_add_epi16(sums, bias), 2);
            let packed = _mm256_permute4x64_epi64(_mm256_packus_epi16(v, v), 0b1000);
            let mut sixteen = [0u8; 16];
            // SAFETY: an unaligned 16-byte store into a 16-byte array.
            unsafe {
                _mm_storeu_si128(sixteen.as_mut_ptr().cast(), _mm256_castsi256_si128(packed))
            };
            out[x..x + 16].copy_from_slice(&sixteen);
            x += 16;
        }
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fixed_point_coefficients_are_jfifs_rounded() {
        let fix = |x: f64| (x * 65536.0 + 0.5) as i32;
        assert_eq!(
            [Y_R, Y_G, Y_B, CB_R, CB_G, CR_G, CR_B, HALF],
            [0.299, 0.587, 0.114, 0.16874, 0.33126, 0.41869, 0.08131, 0.5].map(fix)
        );
        // Grey stays grey with neutral chroma; pure colours land where JFIF puts them.
        assert_eq!(ycc(0, 0, 0), (0, 128, 128));
        assert_eq!(ycc(255, 255, 255), (255, 128, 128));
        assert_eq!(ycc(255, 0, 0), (76, 85, 255));
        assert_eq!(ycc(0, 0, 255), (29, 255, 107));
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_vector_conversion_computes_ycc_for_every_red_green_pair() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        // Every (r, g) with blue stepping through 0..=255 (its extremes included), as rows of 256.
        for b in (0..=255u8).step_by(5).chain([254, 255]) {
            for r in 0..=255u8 {
                let src: Vec<u8> = (0..=255u8).flat_map(|g| [r, g, b]).collect();
                let (mut y, mut cb, mut cr) = ([0u8; 256], [0u8; 256], [0u8; 256]);
                // SAFETY: the CPU has AVX2 (checked above).
                let done = unsafe { avx2::convert(&src, &mut y, &mut cb, &mut cr) };
                assert_eq!(done, 256);
                for (g, i) in (0..=255u8).zip(0..done) {
                    let want = ycc(i32::from(r), i32::from(g), i32::from(b));
                    assert_eq!((y[i], cb[i], cr[i]), want, "rgb ({r}, {g}, {b})");
                }
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_vector_conversion_converts_rows_of_every_length_whole() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let src: Vec<u8> = (0..3 * 80u32).map(|i| (i * 97 % 256) as u8).collect();
        for n in 0..=80 {
            let (mut y, mut cb, mut cr) = ([7u8; 80], [7u8; 80], [7u8; 80]);
            // SAFETY: the CPU has AVX2 (checked above).
            let done = unsafe { avx2::convert(&src[..3 * n], &mut y, &mut cb, &mut cr) };
            assert_eq!(done, if n < 8 { 0 } else { n }, "{n} pixels");
            for i in 0..done {
                let px = &src[3 * i..3 * i + 3];
                let want = ycc(i32::from(px[0]), i32::from(px[1]), i32::from(px[2]));
                assert_eq!((y[i], cb[i], cr[i]), want, "pixel {i} of {n}");
            }
            // Nothing past the row is written.
            assert!(
                y[done..]
                    .iter()
                    .chain(&cb[done..])
                    .chain(&cr[done..])
                    .all(|&v| v == 7)
            );
        }
    }

    #[test]
    fn odd_sizes_are_padded_by_repeating_the_last_pixel_row_and_chroma_row() {
        // 3×3 image: column 2 and row 2 are repeated into the 16×16 MCU; chroma averages 2×2 cells.
        let rgb: Vec<u8> = (0..9u8).flat_map(|i| [i * 20, i * 20, i * 20]).collect();
        let mut p = Planes::default();
        p.fill(&rgb, 0, 3, 3, false);
        assert_eq!(p.y_stride, 16);
        assert_eq!(&p.y[..4], &[0, 20, 40, 40]);
        assert_eq!(&p.y[2 * 16..2 * 16 + 4], &[120, 140, 160, 160]);
        assert_eq!(&p.y[15 * 16..15 * 16 + 4], &[120, 140, 160, 160]);
        // Chroma of a grey image is 128 everywhere, padding included.
        assert!(p.cb.iter().chain(&p.cr).all(|&c| c == 128));
        assert_eq!(p.cb.len(), 8 * 8);
    }

    #[test]
    fn downsampling_alternates_its_rounding_bias() {
        // Sum 2 per cell: (2 + 1) >> 2 = 0, (2 + 2) >> 2 = 1.
        let rows = [1, 1, 1, 1, 0, 0, 0, 0];
        let mut out = [9; 2];
        downsample(&rows, 4, &mut out, false);
        assert_eq!(out, [0, 1]);
    }
}

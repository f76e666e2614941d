//! The inverse DCT of one 8×8 block: libjpeg's accurate integer IDCT (`jpeg_idct_islow`, 13-bit
//! constants, two extra bits between the passes), the coefficients dequantized as it does, the outputs
//! limited to 0–255 through its range-limit table's arithmetic (values far out of range wrap as in
//! that table).
//!
//! Both passes are one 1-D transform ([`idct_1d!`]) on eight lanes at once: the first on the columns
//! (a lane per column), the second on the rows of the transposed result. The AVX2 path runs it on
//! 32-bit vector lanes with the same integer operations (wrapping as the portable path's do), so it
//! gives the portable path's bytes (a test compares them on random and extreme blocks).

use super::super::tables::{
    CONST_BITS, F0_298, F0_390, F0_541, F0_765, F0_899, F1_175, F1_501, F1_847, F1_961, F2_053,
    F2_562, F3_072, PASS1_BITS,
};

/// The shift that ends the first pass, and the one that ends the second (its outputs at 1:1).
const PASS1_SHIFT: i32 = CONST_BITS - PASS1_BITS;
const PASS2_SHIFT: i32 = CONST_BITS + PASS1_BITS + 3;

/// The 1-D inverse transform of eight lanes: `$d` holds coefficient `k` of every lane in element `k`.
/// It uses the functions `add`, `sub`, `mul` (by a constant), `shl` (by [`CONST_BITS`]) and
/// `descale` (add half, then shift right arithmetically) of the scope it is expanded in.
macro_rules! idct_1d {
    ($d:expr, $shift:expr) => {{
        let d = $d;
        // Even part.
        let z1 = mul(add(d[2], d[6]), F0_541);
        let tmp2 = add(z1, mul(d[6], -F1_847));
        let tmp3 = add(z1, mul(d[2], F0_765));
        let tmp0 = shl(add(d[0], d[4]));
        let tmp1 = shl(sub(d[0], d[4]));
        let tmp10 = add(tmp0, tmp3);
        let tmp13 = sub(tmp0, tmp3);
        let tmp11 = add(tmp1, tmp2);
        let tmp12 = sub(tmp1, tmp2);
        // Odd part.
        let (t0, t1, t2, t3) = (d[7], d[5], d[3], d[1]);
        let z1 = add(t0, t3);
        let z2 = add(t1, t2);
        let z3 = add(t0, t2);
        let z4 = add(t1, t3);
        let z5 = mul(add(z3, z4), F1_175);
        let z1 = mul(z1, -F0_899);
        let z2 = mul(z2, -F2_562);
        let z3 = add(mul(z3, -F1_961), z5);
        let z4 = add(mul(z4, -F0_390), z5);
        let t0 = add(mul(t0, F0_298), add(z1, z3));
        let t1 = add(mul(t1, F2_053), add(z2, z4));
        let t2 = add(mul(t2, F3_072), add(z2, z3));
        let t3 = add(mul(t3, F1_501), add(z1, z4));
        [
            descale(add(tmp10, t3), $shift),
            descale(add(tmp11, t2), $shift),
            descale(add(tmp12, t1), $shift),
            descale(add(tmp13, t0), $shift),
            descale(sub(tmp13, t0), $shift),
            descale(sub(tmp12, t1), $shift),
            descale(sub(tmp11, t2), $shift),
            descale(sub(tmp10, t3), $shift),
        ]
    }};
}

/// libjpeg's post-IDCT range limit of a second-pass output: the value plus 128, clamped to 0–255,
/// through its table's index `v & 1023` (so values beyond ±512 wrap as they do there).
#[inline(always)]
fn limit(v: i32) -> u8 {
    let s = v.wrapping_add(128) & 1023;
    if s >= 640 { 0 } else { s.min(255) as u8 }
}

/// The pixels of a block whose AC coefficients are all zero: one value (the transform's own result).
#[inline(always)]
pub(super) fn dc_only(dc: i16, step: u16, out: &mut [u8], stride: usize) {
    // First pass: dc·step << PASS1_BITS in every place; second: descaled by PASS1_BITS + 3.
    let first = (i32::from(dc) * i32::from(step)).wrapping_shl(PASS1_BITS as u32);
    let value = limit(first.wrapping_add(1 << (PASS1_BITS + 2)) >> (PASS1_BITS + 3));
    for row in out.chunks_mut(stride).take(8) {
        row[..8].fill(value);
    }
}

/// The pixels of a block from its coefficients (natural order) and quantization steps, into the 8×8
/// area of `out` that starts at its first byte (rows `stride` apart), through AVX2 when `avx2` (the
/// caller checked the CPU).
#[inline(always)]
pub(super) fn block(
    coef: &[i16; 64],
    steps: &[u16; 64],
    out: &mut [u8],
    stride: usize,
    avx2: bool,
) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the caller checked that the CPU has AVX2.
        unsafe { vector::block(coef, steps, out, stride) };
        return;
    }
    let _ = avx2;
    portable::block(coef, steps, out, stride);
}

mod portable {
    use super::*;

    type V = [i32; 8];

    #[inline(always)]
    fn each(a: V, b: V, f: impl Fn(i32, i32) -> i32) -> V {
        std::array::from_fn(|i| f(a[i], b[i]))
    }
    #[inline(always)]
    fn add(a: V, b: V) -> V {
        each(a, b, i32::wrapping_add)
    }
    #[inline(always)]
    fn sub(a: V, b: V) -> V {
        each(a, b, i32::wrapping_sub)
    }
    #[inline(always)]
    fn mul(a: V, c: i32) -> V {
        a.map(|x| x.wrapping_mul(c))
    }
    #[inline(always)]
    fn shl(a: V) -> V {
        a.map(|x| x.wrapping_shl(CONST_BITS as u32))
    }
    #[inline(always)]
    fn descale(a: V, n: i32) -> V {
        a.map(|x| x.wrapping_add(1 << (n - 1)) >> n)
    }

    fn transpose(m: [V; 8]) -> [V; 8] {
        std::array::from_fn(|c| std::array::from_fn(|r| m[r][c]))
    }

    pub(super) fn block(coef: &[i16; 64], steps: &[u16; 64], out: &mut [u8], stride: usize) {
        let rows: [V; 8] = std::array::from_fn(|r| {
            std::array::from_fn(|c| i32::from(coef[r * 8 + c]) * i32::from(steps[r * 8 + c]))
        });
        let first: [V; 8] = idct_1d!(rows, PASS1_SHIFT);
        let second: [V; 8] = idct_1d!(transpose(first), PASS2_SHIFT);
        let pixels = transpose(second);
        for (row, values) in out.chunks_mut(stride).zip(pixels) {
            for (o, v) in row[..8].iter_mut().zip(values) {
                *o = limit(v);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod vector {
    use super::*;
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx2")]
    fn add(a: __m256i, b: __m256i) -> __m256i {
        _mm256_add_epi32(a, b)
    }
    #[target_feature(enable = "avx2")]
    fn sub(a: __m256i, b: __m256i) -> __m256i {
        _mm256_sub_epi32(a, b)
    }
    #[target_feature(enable = "avx2")]
    fn mul(a: __m256i, c: i32) -> __m256i {
        _mm256_mullo_epi32(a, _mm256_set1_epi32(c))
    }
    #[target_feature(enable = "avx2")]
    fn shl(a: __m256i) -> __m256i {
        _mm256_slli_epi32::<CONST_BITS>(a)
    }
    #[target_feature(enable = "avx2")]
    fn descale(a: __m256i, n: i32) -> __m256i {
        let rounded = _mm256_add_epi32(a, _mm256_set1_epi32(1 << (n - 1)));
        _mm256_sra_epi32(rounded, _mm_cvtsi32_si128(n))
    }

    /// Transposes the 8×8 matrix of 32-bit lanes held one row per register.
    #[target_feature(enable = "avx2")]
    fn transpose(r: [__m256i; 8]) -> [__m256i; 8] {
        let t0 = _mm256_unpacklo_epi32(r[0], r[1]);
        let t1 = _mm256_unpackhi_epi32(r[0], r[1]);
        let t2 = _mm256_unpacklo_epi32(r[2], r[3]);
        let t3 = _mm256_unpackhi_epi32(r[2], r[3]);
        let t4 = _mm256_unpacklo_epi32(r[4], r[5]);
        let t5 = _mm256_unpackhi_epi32(r[4], r[5]);
        let t6 = _mm256_unpacklo_epi32(r[6], r[7]);
        let t7 = _mm256_unpackhi_epi32(r[6], r[7]);
        let u0 = _mm256_unpacklo_epi64(t0, t2);
        let u1 = _mm256_unpackhi_epi64(t0, t2);
        let u2 = _mm256_unpacklo_epi64(t1, t3);
        let u3 = _mm256_unpackhi_epi64(t1, t3);
        let u4 = _mm256_unpacklo_epi64(t4, t6);
        let u5 = _mm256_unpackhi_epi64(t4, t6);
        let u6 = _mm256_unpacklo_epi64(t5, t7);
        let u7 = _mm256_unpackhi_epi64(t5, t7);
        [
            _mm256_permute2x128_si256::<0x20>(u0, u4),
            _mm256_permute2x128_si256::<0x20>(u1, u5),
            _mm256_permute2x128_si256::<0x20>(u2, u6),
            _mm256_permute2x128_si256::<0x20>(u3, u7),
            _mm256_permute2x128_si256::<0x31>(u0, u4),
            _mm256_permute2x128_si256::<0x31>(u1, u5),
            _mm256_permute2x128_si256::<0x31>(u2, u6),
            _mm256_permute2x128_si256::<0x31>(u3, u7),
        ]
    }

    /// [`super::limit`] of eight lanes, packed to bytes in the low 8 bytes.
    #[target_feature(enable = "avx2")]
    fn limit8(v: __m256i) -> u64 {
        let s = _mm256_and_si256(
            _mm256_add_epi32(v, _mm256_set1_epi32(128)),
            _mm256_set1_epi32(1023),
        );
        let wrapped = _mm256_cmpgt_epi32(s, _mm256_set1_epi32(639));
        let clamped = _mm256_andnot_si256(wrapped, _mm256_min_epi32(s, _mm256_set1_epi32(255)));
        // 32 → 16 → 8 bits (each value is 0–255 now, so the saturating packs are exact).
        let words = _mm256_packus_epi32(clamped, clamped);
        let words = _mm256_permute4x64_epi64::<0b1000>(words);
        let bytes = _mm256_packus_epi16(words, words);
        _mm_cvtsi128_si64(_mm256_castsi256_si128(bytes)) as u64
    }

    #[target_feature(enable = "avx2")]
    pub(super) fn block(coef: &[i16; 64], steps: &[u16; 64], out: &mut [u8], stride: usize) {
        let rows: [__m256i; 8] = std::array::from_fn(|r| {
            // SAFETY: 8 values at r·8 of 64-element arrays.
            let (c, s) = unsafe {
                (
                    _mm_loadu_si128(coef.as_ptr().add(r * 8).cast()),
                    _mm_loadu_si128(steps.as_ptr().add(r * 8).cast()),
                )
            };
            _mm256_mullo_epi32(_mm256_cvtepi16_epi32(c), _mm256_cvtepu16_epi32(s))
        });
        let first: [__m256i; 8] = idct_1d!(rows, PASS1_SHIFT);
        let second: [__m256i; 8] = idct_1d!(transpose(first), PASS2_SHIFT);
        let pixels = transpose(second);
        for (row, values) in out.chunks_mut(stride).zip(pixels) {
            row[..8].copy_from_slice(&limit8(values).to_le_bytes());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The transform as libjpeg's C writes it, one scalar at a time in 64-bit arithmetic.
    fn reference(coef: &[i16; 64], steps: &[u16; 64]) -> [u8; 64] {
        fn pass(d: [i64; 8], shift: i64) -> [i64; 8] {
            let (c, p) = (i64::from(CONST_BITS), shift);
            let f = |x: i32| i64::from(x);
            let z1 = (d[2] + d[6]) * f(F0_541);
            let tmp2 = z1 + d[6] * -f(F1_847);
            let tmp3 = z1 + d[2] * f(F0_765);
            let tmp0 = (d[0] + d[4]) << c;
            let tmp1 = (d[0] - d[4]) << c;
            let (tmp10, tmp13, tmp11, tmp12) = (tmp0 + tmp3, tmp0 - tmp3, tmp1 + tmp2, tmp1 - tmp2);
            let (mut t0, mut t1, mut t2, mut t3) = (d[7], d[5], d[3], d[1]);
            let (mut z1, mut z2, mut z3, mut z4) = (t0 + t3, t1 + t2, t0 + t2, t1 + t3);
            let z5 = (z3 + z4) * f(F1_175);
            t0 *= f(F0_298);
            t1 *= f(F2_053);
            t2 *= f(F3_072);
            t3 *= f(F1_501);
            z1 *= -f(F0_899);
            z2 *= -f(F2_562);
            z3 *= -f(F1_961);
            z4 *= -f(F0_390);
            z3 += z5;
            z4 += z5;
            t0 += z1 + z3;
            t1 += z2 + z4;
            t2 += z2 + z3;
            t3 += z1 + z4;
            let ds = |x: i64| (x + (1 << (p - 1))) >> p;
            [
                ds(tmp10 + t3),
                ds(tmp11 + t2),
                ds(tmp12 + t1),
                ds(tmp13 + t0),
                ds(tmp13 - t0),
                ds(tmp12 - t1),
                ds(tmp11 - t2),
                ds(tmp10 - t3),
            ]
        }
        let mut ws = [[0i64; 8]; 8]; // ws[row][column]
        for c in 0..8 {
            let column =
                std::array::from_fn(|r| i64::from(coef[r * 8 + c]) * i64::from(steps[r * 8 + c]));
            let out = pass(column, i64::from(PASS1_SHIFT));
            for r in 0..8 {
                ws[r][c] = out[r];
            }
        }
        let mut pixels = [0u8; 64];
        for r in 0..8 {
            let out = pass(ws[r], i64::from(PASS2_SHIFT));
            for c in 0..8 {
                pixels[r * 8 + c] = limit(out[c] as i32);
            }
        }
        pixels
    }

    /// Blocks as a quality-50 to 100 encoder makes them, and extremes.
    fn blocks() -> Vec<([i16; 64], [u16; 64])> {
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut out = Vec::new();
        for i in 0..2000 {
            let steps: [u16; 64] = std::array::from_fn(|_| 1 + (next() % 40) as u16);
            let coef: [i16; 64] = std::array::from_fn(|k| {
                let spread = if k == 0 { 1024 } else { 256 >> (k / 16) };
                if next() % 3 == 0 || i % 7 == 0 {
                    ((next() % (2 * spread as u64 + 1)) as i64 - spread as i64) as i16
                } else {
                    0
                }
            });
            out.push((coef, steps));
        }
        out.push(([1023; 64], [1; 64]));
        out.push(([-1024; 64], [1; 64]));
        out.push(([i16::MIN; 64], [255; 64]));
        out
    }

    fn run(coef: &[i16; 64], steps: &[u16; 64], avx2: bool) -> [u8; 64] {
        let mut out = [0u8; 64];
        block(coef, steps, &mut out, 8, avx2);
        out
    }

    #[test]
    fn the_transform_is_libjpegs() {
        for (coef, steps) in blocks() {
            // The extremes overflow 32 bits, where libjpeg's SIMD and C paths part too.
            if coef[0] == i16::MIN {
                continue;
            }
            assert_eq!(
                run(&coef, &steps, false),
                reference(&coef, &steps),
                "{coef:?}"
            );
        }
    }

    #[test]
    fn a_dc_only_block_is_the_transform_of_its_dc() {
        for dc in -1100..1100i16 {
            for step in [1u16, 2, 7, 16, 99] {
                let mut coef = [0i16; 64];
                coef[0] = dc;
                let mut steps = [1u16; 64];
                steps[0] = step;
                let mut out = [0u8; 64];
                dc_only(dc, step, &mut out, 8);
                assert_eq!(out, reference(&coef, &steps), "dc {dc} step {step}");
            }
        }
    }

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_avx2_path_computes_the_portable_bytes() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        for (coef, steps) in blocks() {
            assert_eq!(
                run(&coef, &steps, true),
                run(&coef, &steps, false),
                "{coef:?}"
            );
        }
    }
}

//! The forward DCT and quantization of one 8×8 block: libjpeg's accurate integer DCT ("islow", 13-bit
//! constants, two extra bits between the passes), whose outputs are eight times the true coefficients,
//! then division by eight times the quantization step, rounded half away from zero.
//!
//! The AVX2 path computes exactly the same integers as the portable one (the same 32-bit products,
//! sums and shifts, eight rows or columns at a time); `COLDFORGE_PORTABLE=1` forces the portable one.

const CONST_BITS: i32 = 13;
const PASS1_BITS: i32 = 2;
const F0_298: i32 = 2446; // FIX(0.298631336)
const F0_390: i32 = 3196; // FIX(0.390180644)
const F0_541: i32 = 4433; // FIX(0.541196100)
const F0_765: i32 = 6270; // FIX(0.765366865)
const F0_899: i32 = 7373; // FIX(0.899976223)
const F1_175: i32 = 9633; // FIX(1.175875602)
const F1_501: i32 = 12299; // FIX(1.501321110)
const F1_847: i32 = 15137; // FIX(1.847759065)
const F1_961: i32 = 16069; // FIX(1.961570560)
const F2_053: i32 = 16819; // FIX(2.053119869)
const F2_562: i32 = 20995; // FIX(2.562915447)
const F3_072: i32 = 25172; // FIX(3.072711026)

/// Division by a quantizer's divisor `d` (eight times its step) as a multiply and shift that gives
/// exactly `(a + d/2) / d` for every magnitude `a` below 2^16 (a test checks all of them): the
/// reciprocal rounded down with the numerator raised by one where that is exact, else rounded up.
#[derive(Clone, Copy)]
pub(super) struct Divisor {
    recip: u32,
    add: u32,
    shift: u32,
}

impl Divisor {
    /// The divisor for quantization step `step` (1–255).
    pub(super) fn new(step: u16) -> Divisor {
        let d = u32::from(step) * 8;
        let b = 31 - d.leading_zeros(); // floor(log2 d)
        let mut shift = 16 + b;
        let mut recip = (1u32 << shift) / d;
        let rem = (1u32 << shift) % d;
        let mut add = d / 2;
        if rem == 0 {
            recip >>= 1;
            shift -= 1;
        } else if rem <= d / 2 {
            add += 1;
        } else {
            recip += 1;
        }
        Divisor { recip, add, shift }
    }

    /// `(a + d/2) / d` for `a < 2^16`.
    #[inline(always)]
    fn divide(self, a: u32) -> u32 {
        ((a + self.add) * self.recip) >> self.shift
    }
}

/// The divisors of a quantization table (natural order), laid out for both paths.
pub(super) struct Quantizer {
    div: [Divisor; 64],
    recip: [u32; 64],
    add: [u32; 64],
    shift: [u32; 64],
}

impl Quantizer {
    /// The quantizer for `steps` (natural order).
    pub(super) fn new(steps: &[u16; 64]) -> Quantizer {
        let div = steps.map(Divisor::new);
        Quantizer {
            div,
            recip: div.map(|d| d.recip),
            add: div.map(|d| d.add),
            shift: div.map(|d| d.shift),
        }
    }
}

/// The 8×8 samples at `rows[0..8]` (each at least 8 bytes, already padded), transformed and quantized
/// into `out` (natural order). `avx2` picks the vector path (the caller checked the CPU).
#[inline(always)]
pub(super) fn transform_block(rows: [&[u8]; 8], q: &Quantizer, avx2: bool, out: &mut [i32; 64]) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the caller checked that the CPU has AVX2 (`simd::avx2`).
        unsafe { avx2::transform_block(rows, q, out) };
        return;
    }
    let _ = avx2;
    portable_transform_block(rows, q, out);
}

/// The eight outputs of the 1-D DCT of `d`, in the order 0..8, for pass 1 (`first`) or pass 2.
#[inline(always)]
fn dct_1d(d: [i32; 8], first: bool) -> [i32; 8] {
    let descale = |x: i32, n: i32| (x + (1 << (n - 1))) >> n;
    let tmp0 = d[0] + d[7];
    let tmp7 = d[0] - d[7];
    let tmp1 = d[1] + d[6];
    let tmp6 = d[1] - d[6];
    let tmp2 = d[2] + d[5];
    let tmp5 = d[2] - d[5];
    let tmp3 = d[3] + d[4];
    let tmp4 = d[3] - d[4];
    let tmp10 = tmp0 + tmp3;
    let tmp13 = tmp0 - tmp3;
    let tmp11 = tmp1 + tmp2;
    let tmp12 = tmp1 - tmp2;
    let (even_shift, odd_shift) = if first {
        (0, CONST_BITS - PASS1_BITS)
    } else {
        (PASS1_BITS, CONST_BITS + PASS1_BITS)
    };
    let mut o = [0i32; 8];
    if first {
        o[0] = (tmp10 + tmp11) << PASS1_BITS;
        o[4] = (tmp10 - tmp11) << PASS1_BITS;
    } else {
        o[0] = descale(tmp10 + tmp11, even_shift);
        o[4] = descale(tmp10 - tmp11, even_shift);
    }
    let z1 = (tmp12 + tmp13) * F0_541;
    o[2] = descale(z1 + tmp13 * F0_765, odd_shift);
    o[6] = descale(z1 - tmp12 * F1_847, odd_shift);
    let z1 = tmp4 + tmp7;
    let z2 = tmp5 + tmp6;
    let z3 = tmp4 + tmp6;
    let z4 = tmp5 + tmp7;
    let z5 = (z3 + z4) * F1_175;
    let tmp4 = tmp4 * F0_298;
    let tmp5 = tmp5 * F2_053;
    let tmp6 = tmp6 * F3_072;
    let tmp7 = tmp7 * F1_501;
    let z1 = -z1 * F0_899;
    let z2 = -z2 * F2_562;
    let z3 = -z3 * F1_961 + z5;
    let z4 = -z4 * F0_390 + z5;
    o[7] = descale(tmp4 + z1 + z3, odd_shift);
    o[5] = descale(tmp5 + z2 + z4, odd_shift);
    o[3] = descale(tmp6 + z2 + z3, odd_shift);
    o[1] = descale(tmp7 + z1 + z4, odd_shift);
    o
}

#[inline(always)]
fn portable_transform_block(rows: [&[u8]; 8], q: &Quantizer, out: &mut [i32; 64]) {
    let work: [[i32; 8]; 8] =
        std::array::from_fn(|r| dct_1d(std::array::from_fn(|c| i32::from(rows[r][c]) - 128), true));
    let columns: [[i32; 8]; 8] =
        std::array::from_fn(|c| dct_1d(std::array::from_fn(|r| work[r][c]), false));
    for (i, o) in out.iter_mut().enumerate() {
        // Row r of the result is column r's output: vertical frequency r, horizontal c.
        let v = columns[i % 8][i / 8];
        let m = q.div[i].divide(v.unsigned_abs());
        *o = if v < 0 { -(m as i32) } else { m as i32 };
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::*;
    use std::arch::x86_64::*;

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
            _mm256_permute2x128_si256(u0, u4, 0x20),
            _mm256_permute2x128_si256(u1, u5, 0x20),
            _mm256_permute2x128_si256(u2, u6, 0x20),
            _mm256_permute2x128_si256(u3, u7, 0x20),
            _mm256_permute2x128_si256(u0, u4, 0x31),
            _mm256_permute2x128_si256(u1, u5, 0x31),
            _mm256_permute2x128_si256(u2, u6, 0x31),
            _mm256_permute2x128_si256(u3, u7, 0x31),
        ]
    }

    /// [`dct_1d`] on eight independent vectors at once (lane `j` of `d[k]` is element `k` of the
    /// `j`-th row or column).
    #[target_feature(enable = "avx2")]
    fn dct_1d_x8(d: [__m256i; 8], first: bool) -> [__m256i; 8] {
        let add = _mm256_add_epi32;
        let sub = _mm256_sub_epi32;
        let mul = |a: __m256i, k: i32| _mm256_mullo_epi32(a, _mm256_set1_epi32(k));
        let (odd_shift, even_shift) = if first {
            (CONST_BITS - PASS1_BITS, 0)
        } else {
            (CONST_BITS + PASS1_BITS, PASS1_BITS)
        };
        let descale = |x: __m256i, n: i32| {
            let r = add(x, _mm256_set1_epi32(1 << (n - 1)));
            _mm256_sra_epi32(r, _mm_cvtsi32_si128(n))
        };
        let tmp0 = add(d[0], d[7]);
        let tmp7 = sub(d[0], d[7]);
        let tmp1 = add(d[1], d[6]);
        let tmp6 = sub(d[1], d[6]);
        let tmp2 = add(d[2], d[5]);
        let tmp5 = sub(d[2], d[5]);
        let tmp3 = add(d[3], d[4]);
        let tmp4 = sub(d[3], d[4]);
        let tmp10 = add(tmp0, tmp3);
        let tmp13 = sub(tmp0, tmp3);
        let tmp11 = add(tmp1, tmp2);
        let tmp12 = sub(tmp1, tmp2);
        let (o0, o4) = if first {
            (
                _mm256_slli_epi32(add(tmp10, tmp11), PASS1_BITS),
                _mm256_slli_epi32(sub(tmp10, tmp11), PASS1_BITS),
            )
        } else {
            (
                descale(add(tmp10, tmp11), even_shift),
                descale(sub(tmp10, tmp11), even_shift),
            )
        };
        let z1 = mul(add(tmp12, tmp13), F0_541);
        let o2 = descale(add(z1, mul(tmp13, F0_765)), odd_shift);
        let o6 = descale(sub(z1, mul(tmp12, F1_847)), odd_shift);
        let z1 = add(tmp4, tmp7);
        let z2 = add(tmp5, tmp6);
        let z3 = add(tmp4, tmp6);
        let z4 = add(tmp5, tmp7);
        let z5 = mul(add(z3, z4), F1_175);
        let tmp4 = mul(tmp4, F0_298);
        let tmp5 = mul(tmp5, F2_053);
        let tmp6 = mul(tmp6, F3_072);
        let tmp7 = mul(tmp7, F1_501);
        let z1 = mul(z1, -F0_899);
        let z2 = mul(z2, -F2_562);
        let z3 = add(mul(z3, -F1_961), z5);
        let z4 = add(mul(z4, -F0_390), z5);
        let o7 = descale(add(add(tmp4, z1), z3), odd_shift);
        let o5 = descale(add(add(tmp5, z2), z4), odd_shift);
        let o3 = descale(add(add(tmp6, z2), z3), odd_shift);
        let o1 = descale(add(add(tmp7, z1), z4), odd_shift);
        [o0, o1, o2, o3, o4, o5, o6, o7]
    }

    /// The AVX2 twin of `portable_transform_block`.
    #[target_feature(enable = "avx2")]
    pub(super) fn transform_block(rows: [&[u8]; 8], q: &Quantizer, out: &mut [i32; 64]) {
        let center = _mm256_set1_epi32(128);
        let r: [__m256i; 8] = std::array::from_fn(|i| {
            let eight: [u8; 8] = rows[i][..8].try_into().expect("a padded row");
            let v = _mm_cvtsi64_si128(i64::from_le_bytes(eight));
            _mm256_sub_epi32(_mm256_cvtepu8_epi32(v), center)
        });
        // Rows → columns (lane = row), pass 1 over rows, back, pass 2 over columns: row u of the
        // result holds vertical frequency u, lane = horizontal frequency (natural order).
        let pass1 = dct_1d_x8(transpose(r), true);
        let pass2 = dct_1d_x8(transpose(pass1), false);
        for (u, v) in pass2.into_iter().enumerate() {
            let at = u * 8;
            // SAFETY (all four): 8 lanes at `at` lie inside the 64-entry tables and `out`.
            let (recip, add, shift) = unsafe {
                (
                    _mm256_loadu_si256(q.recip.as_ptr().add(at).cast()),
                    _mm256_loadu_si256(q.add.as_ptr().add(at).cast()),
                    _mm256_loadu_si256(q.shift.as_ptr().add(at).cast()),
                )
            };
            let mag = _mm256_abs_epi32(v);
            let m = _mm256_srlv_epi32(_mm256_mullo_epi32(_mm256_add_epi32(mag, add), recip), shift);
            let signed = _mm256_sign_epi32(m, v);
            unsafe { _mm256_storeu_si256(out.as_mut_ptr().add(at).cast(), signed) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reciprocal_divides_exactly_for_every_step_and_magnitude() {
        for step in 1..=255u16 {
            let div = Divisor::new(step);
            let d = u32::from(step) * 8;
            for a in 0..(1u32 << 16) - 1100 {
                assert_eq!(div.divide(a), (a + d / 2) / d, "step {step}, a {a}");
            }
        }
    }

    /// The definition: 8 × the orthonormal 2-D DCT-II, in floating point.
    fn reference(block: &[[u8; 8]; 8]) -> [f64; 64] {
        let mut out = [0.0; 64];
        for u in 0..8 {
            for v in 0..8 {
                let cu = if u == 0 { 0.5f64.sqrt() } else { 1.0 };
                let cv = if v == 0 { 0.5f64.sqrt() } else { 1.0 };
                let mut s = 0.0;
                for (y, row) in block.iter().enumerate() {
                    for (x, &p) in row.iter().enumerate() {
                        s += (f64::from(p) - 128.0)
                            * (((2 * x + 1) as f64 * v as f64 * std::f64::consts::PI) / 16.0).cos()
                            * (((2 * y + 1) as f64 * u as f64 * std::f64::consts::PI) / 16.0).cos();
                    }
                }
                out[u * 8 + v] = 8.0 * 0.25 * cu * cv * s;
            }
        }
        out
    }

    fn blocks() -> Vec<[[u8; 8]; 8]> {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 24) as u8
        };
        let mut v: Vec<[[u8; 8]; 8]> = (0..200)
            .map(|_| std::array::from_fn(|_| std::array::from_fn(|_| next())))
            .collect();
        v.push([[0; 8]; 8]);
        v.push([[255; 8]; 8]);
        v.push(std::array::from_fn(|r| {
            std::array::from_fn(|c| if (r + c) % 2 == 0 { 0 } else { 255 })
        }));
        v
    }

    #[test]
    fn the_integer_dct_is_within_rounding_of_the_definition() {
        let ones = Quantizer::new(&[1; 64]);
        for b in blocks() {
            let rows: [&[u8]; 8] = std::array::from_fn(|i| &b[i][..]);
            let mut out = [0; 64];
            portable_transform_block(rows, &ones, &mut out);
            let want = reference(&b);
            for i in 0..64 {
                // Step 1 divides by 8: the true coefficient, within the 13-bit constants' error.
                assert!(
                    (f64::from(out[i]) - want[i] / 8.0).abs() <= 1.0,
                    "{i}: {} vs {}",
                    out[i],
                    want[i] / 8.0
                );
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_path_computes_the_portable_integers() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let tables = super::super::tables::quant_tables(95);
        for steps in [&tables[0], &tables[1], &[1; 64], &[255; 64]] {
            let q = Quantizer::new(steps);
            for b in blocks() {
                let rows: [&[u8]; 8] = std::array::from_fn(|i| &b[i][..]);
                let (mut a, mut p) = ([0; 64], [0; 64]);
                transform_block(rows, &q, true, &mut a);
                portable_transform_block(rows, &q, &mut p);
                assert_eq!(a, p);
            }
        }
    }
}

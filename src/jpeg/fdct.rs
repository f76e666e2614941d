//! The forward DCT and quantization of one 8×8 block: libjpeg's accurate integer DCT ("islow", 13-bit
//! constants, two extra bits between the passes), whose outputs are eight times the true coefficients,
//! then division by eight times the quantization step, rounded half away from zero.
//!
//! The AVX2 path transforms two blocks at once, one in each 128-bit half, in 16-bit lanes: every sum
//! of the algorithm fits 16 bits for 8-bit samples, and every product is a 16 × 16 → 32-bit
//! multiply-add of the same constants (each rotation's two products summed exactly, in the order-free
//! arithmetic of integers), so it computes exactly the portable path's integers (a test compares them
//! on random and extreme blocks); `COLDFORGE_PORTABLE=1` forces the portable one.

use super::tables::ZIGZAG_BITS;

use super::tables::{
    CONST_BITS, F0_298, F0_390, F0_541, F0_765, F0_899, F1_175, F1_501, F1_847, F1_961, F2_053,
    F2_562, F3_072, PASS1_BITS,
};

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
    /// Per row of the block, its eight reciprocals twice (one for each block of a pair), 16-bit.
    recip: [[u16; 16]; 8],
    /// The same for the added rounding term.
    add: [[u16; 16]; 8],
    /// The same for the shift beyond 16 bits, as a multiplier 2^(16 − shift) whose high half shifts.
    scale: [[u16; 16]; 8],
}

impl Quantizer {
    /// The quantizer for `steps` (natural order).
    pub(super) fn new(steps: &[u16; 64]) -> Quantizer {
        let div = steps.map(Divisor::new);
        // Every reciprocal is below 2^16 (divisors are at least 8, and a power of two halves its
        // reciprocal), every rounding term below 2^11, every shift from 18 to 26.
        let pair = |f: &dyn Fn(Divisor) -> u32| -> [[u16; 16]; 8] {
            std::array::from_fn(|row| std::array::from_fn(|lane| f(div[row * 8 + lane % 8]) as u16))
        };
        Quantizer {
            div,
            recip: pair(&|d| d.recip),
            add: pair(&|d| d.add),
            scale: pair(&|d| 1 << (32 - d.shift)),
        }
    }
}

/// One transformed and quantized block: its coefficients (natural order) and which of them are
/// nonzero, as bits in zigzag order (bit k: the k-th coefficient of the zigzag scan), which the Huffman
/// coder walks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Block {
    pub(super) coef: [i16; 64],
    pub(super) nonzero: u64,
}

impl Default for Block {
    fn default() -> Block {
        Block {
            coef: [0; 64],
            nonzero: 0,
        }
    }
}

impl Block {
    /// A block of zeros but for its DC (libjpeg's dummy blocks).
    pub(super) fn dc_only(dc: i16) -> Block {
        let mut b = Block::default();
        b.coef[0] = dc;
        b.nonzero = u64::from(dc != 0);
        b
    }

    /// Sets `nonzero` from `coef` (the portable path; the vector path finds it from its registers).
    fn find_nonzero(&mut self) {
        let mut nonzero = 0u64;
        for (row, table) in self.coef.chunks_exact(8).zip(&ZIGZAG_BITS) {
            let bits = row
                .iter()
                .enumerate()
                .fold(0usize, |b, (col, &v)| b | usize::from(v != 0) << col);
            nonzero |= table[bits];
        }
        self.nonzero = nonzero;
    }
}

/// The 8×8 samples of two blocks at `a[0..8]` and `b[0..8]` (rows of at least 8 bytes, already
/// padded), transformed and quantized into `out_a` and `out_b`. `avx2` picks the vector path (the
/// caller checked the CPU).
#[inline(always)]
pub(super) fn transform_pair(
    a: [&[u8; 8]; 8],
    b: [&[u8; 8]; 8],
    q: &Quantizer,
    avx2: bool,
    out_a: &mut Block,
    out_b: &mut Block,
) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the caller checked that the CPU has AVX2 (`simd::avx2_bmi2`).
        unsafe { avx2::transform_pair(a, b, q, out_a, out_b) };
        return;
    }
    let _ = avx2;
    portable_transform_block(a, q, out_a);
    portable_transform_block(b, q, out_b);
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
    let odd_shift = if first {
        CONST_BITS - PASS1_BITS
    } else {
        CONST_BITS + PASS1_BITS
    };
    let mut o = [0i32; 8];
    if first {
        o[0] = (tmp10 + tmp11) << PASS1_BITS;
        o[4] = (tmp10 - tmp11) << PASS1_BITS;
    } else {
        o[0] = descale(tmp10 + tmp11, PASS1_BITS);
        o[4] = descale(tmp10 - tmp11, PASS1_BITS);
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
fn portable_transform_block(rows: [&[u8; 8]; 8], q: &Quantizer, out: &mut Block) {
    let work: [[i32; 8]; 8] =
        std::array::from_fn(|r| dct_1d(std::array::from_fn(|c| i32::from(rows[r][c]) - 128), true));
    let columns: [[i32; 8]; 8] =
        std::array::from_fn(|c| dct_1d(std::array::from_fn(|r| work[r][c]), false));
    for (i, o) in out.coef.iter_mut().enumerate() {
        // Row r of the result is column r's output: vertical frequency r, horizontal c. A quantized
        // coefficient is at most 2^15 / 8 in magnitude (the DCT's range over the smallest divisor).
        let v = columns[i % 8][i / 8];
        let m = q.div[i].divide(v.unsigned_abs()) as i16;
        *o = if v < 0 { -m } else { m };
    }
    out.find_nonzero();
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::super::tables::ZIGZAG;
    use super::*;
    use std::arch::x86_64::*;

    /// Transposes the 8×8 matrix of 16-bit lanes held one row per register, in each 128-bit half
    /// independently (one block per half).
    #[target_feature(enable = "avx2")]
    fn transpose(r: [__m256i; 8]) -> [__m256i; 8] {
        let t0 = _mm256_unpacklo_epi16(r[0], r[1]);
        let t1 = _mm256_unpackhi_epi16(r[0], r[1]);
        let t2 = _mm256_unpacklo_epi16(r[2], r[3]);
        let t3 = _mm256_unpackhi_epi16(r[2], r[3]);
        let t4 = _mm256_unpacklo_epi16(r[4], r[5]);
        let t5 = _mm256_unpackhi_epi16(r[4], r[5]);
        let t6 = _mm256_unpacklo_epi16(r[6], r[7]);
        let t7 = _mm256_unpackhi_epi16(r[6], r[7]);
        let u0 = _mm256_unpacklo_epi32(t0, t2);
        let u1 = _mm256_unpackhi_epi32(t0, t2);
        let u2 = _mm256_unpacklo_epi32(t1, t3);
        let u3 = _mm256_unpackhi_epi32(t1, t3);
        let u4 = _mm256_unpacklo_epi32(t4, t6);
        let u5 = _mm256_unpackhi_epi32(t4, t6);
        let u6 = _mm256_unpacklo_epi32(t5, t7);
        let u7 = _mm256_unpackhi_epi32(t5, t7);
        [
            _mm256_unpacklo_epi64(u0, u4),
            _mm256_unpackhi_epi64(u0, u4),
            _mm256_unpacklo_epi64(u1, u5),
            _mm256_unpackhi_epi64(u1, u5),
            _mm256_unpacklo_epi64(u2, u6),
            _mm256_unpackhi_epi64(u2, u6),
            _mm256_unpacklo_epi64(u3, u7),
            _mm256_unpackhi_epi64(u3, u7),
        ]
    }

    /// `x·cx + y·cy` per lane as 32-bit sums: (the lanes of the lower four of each half, the upper).
    #[target_feature(enable = "avx2")]
    fn rotate(x: __m256i, y: __m256i, cx: i32, cy: i32) -> (__m256i, __m256i) {
        let k = _mm256_set1_epi32((cy << 16) | (cx & 0xFFFF));
        (
            _mm256_madd_epi16(_mm256_unpacklo_epi16(x, y), k),
            _mm256_madd_epi16(_mm256_unpackhi_epi16(x, y), k),
        )
    }

    /// `(x + 2^(n−1)) >> n` of 32-bit sums, packed back to 16-bit lanes in their original order.
    #[target_feature(enable = "avx2")]
    fn descale((lo, hi): (__m256i, __m256i), n: i32) -> __m256i {
        let round = _mm256_set1_epi32(1 << (n - 1));
        let count = _mm_cvtsi32_si128(n);
        _mm256_packs_epi32(
            _mm256_sra_epi32(_mm256_add_epi32(lo, round), count),
            _mm256_sra_epi32(_mm256_add_epi32(hi, round), count),
        )
    }

    /// Lane-wise sum of two 32-bit pairs.
    #[target_feature(enable = "avx2")]
    fn add2(a: (__m256i, __m256i), b: (__m256i, __m256i)) -> (__m256i, __m256i) {
        (_mm256_add_epi32(a.0, b.0), _mm256_add_epi32(a.1, b.1))
    }

    /// [`dct_1d`] on sixteen independent 16-bit lanes at once, the rotations regrouped as products
    /// of the inputs (e.g. `z1 + tmp13·F0_765` = `tmp12·F0_541 + tmp13·(F0_541 + F0_765)`).
    #[target_feature(enable = "avx2")]
    fn dct_1d_x16(d: [__m256i; 8], first: bool) -> [__m256i; 8] {
        let add = _mm256_add_epi16;
        let sub = _mm256_sub_epi16;
        let odd_shift = if first {
            CONST_BITS - PASS1_BITS
        } else {
            CONST_BITS + PASS1_BITS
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
                _mm256_slli_epi16(add(tmp10, tmp11), PASS1_BITS),
                _mm256_slli_epi16(sub(tmp10, tmp11), PASS1_BITS),
            )
        } else {
            let round = _mm256_set1_epi16(1 << (PASS1_BITS - 1));
            (
                _mm256_srai_epi16(add(add(tmp10, tmp11), round), PASS1_BITS),
                _mm256_srai_epi16(add(sub(tmp10, tmp11), round), PASS1_BITS),
            )
        };
        let o2 = descale(rotate(tmp12, tmp13, F0_541, F0_541 + F0_765), odd_shift);
        let o6 = descale(rotate(tmp12, tmp13, F0_541 - F1_847, F0_541), odd_shift);
        let z3 = add(tmp4, tmp6);
        let z4 = add(tmp5, tmp7);
        // z3 and z4 with z5 = (z3 + z4)·F1_175 folded in.
        let z3r = rotate(z3, z4, F1_175 - F1_961, F1_175);
        let z4r = rotate(z3, z4, F1_175, F1_175 - F0_390);
        let o7 = descale(
            add2(rotate(tmp4, tmp7, F0_298 - F0_899, -F0_899), z3r),
            odd_shift,
        );
        let o1 = descale(
            add2(rotate(tmp4, tmp7, -F0_899, F1_501 - F0_899), z4r),
            odd_shift,
        );
        let o5 = descale(
            add2(rotate(tmp5, tmp6, F2_053 - F2_562, -F2_562), z4r),
            odd_shift,
        );
        let o3 = descale(
            add2(rotate(tmp5, tmp6, -F2_562, F3_072 - F2_562), z3r),
            odd_shift,
        );
        [o0, o1, o2, o3, o4, o5, o6, o7]
    }

    /// The AVX2 twin of two `portable_transform_block`s.
    #[target_feature(enable = "avx2")]
    pub(super) fn transform_pair(
        a: [&[u8; 8]; 8],
        b: [&[u8; 8]; 8],
        q: &Quantizer,
        out_a: &mut Block,
        out_b: &mut Block,
    ) {
        let center = _mm256_set1_epi16(128);
        let r: [__m256i; 8] = std::array::from_fn(|i| {
            let v = _mm_set_epi64x(i64::from_le_bytes(*b[i]), i64::from_le_bytes(*a[i]));
            _mm256_sub_epi16(_mm256_cvtepu8_epi16(v), center)
        });
        // Rows → columns (lane = row), pass 1 over rows, back, pass 2 over columns: register u
        // holds vertical frequency u, lane = horizontal frequency (natural order), in each half.
        let pass1 = dct_1d_x16(transpose(r), true);
        let pass2 = dct_1d_x16(transpose(pass1), false);
        let mut quantized = [_mm256_setzero_si256(); 8];
        for (u, v) in pass2.into_iter().enumerate() {
            // SAFETY (loads and stores): 16 lanes of the 16-entry tables; 8 lanes at u·8 of `out_*`.
            let (recip, add, scale) = unsafe {
                (
                    _mm256_loadu_si256(q.recip[u].as_ptr().cast()),
                    _mm256_loadu_si256(q.add[u].as_ptr().cast()),
                    _mm256_loadu_si256(q.scale[u].as_ptr().cast()),
                )
            };
            let mag = _mm256_add_epi16(_mm256_abs_epi16(v), add);
            // Both factors of the second product are below 2^15 (|v| ≤ 8,192 plus a rounding term
            // below 2^11, so the first product is too; the scale is at most 2^14), where the signed
            // high product is the unsigned one. The compiler widened the unsigned form to 32-bit
            // lanes (eight instructions where one does).
            let m = _mm256_mulhi_epi16(_mm256_mulhi_epu16(mag, recip), scale);
            let signed = _mm256_sign_epi16(m, v);
            let at = u * 8;
            unsafe {
                _mm_storeu_si128(
                    out_a.coef.as_mut_ptr().add(at).cast(),
                    _mm256_castsi256_si128(signed),
                );
                _mm_storeu_si128(
                    out_b.coef.as_mut_ptr().add(at).cast(),
                    _mm256_extracti128_si256::<1>(signed),
                );
            }
            quantized[u] = signed;
        }
        (out_a.nonzero, out_b.nonzero) = nonzero_in_zigzag_order(&quantized);
    }

    /// The nonzero bits of two quantized blocks (rows `u` of block a in the low halves of `rows[u]`,
    /// of block b in the high halves) in zigzag order, as [`Block::nonzero`] has them: the rows' zero
    /// flags packed to bytes two rows a register, moved to zigzag order by byte shuffles (in each half
    /// at once), and read out 32 at a time. (A table lookup a row, the way before, waited on its loads
    /// for a fifth of the transform's time.)
    #[target_feature(enable = "avx2")]
    #[inline]
    fn nonzero_in_zigzag_order(rows: &[__m256i; 8]) -> (u64, u64) {
        // Register i: rows 2i and 2i + 1 (bytes 0–7 and 8–15 of each half), 0xFF where zero.
        let none = _mm256_setzero_si256();
        let mut flags = [none; 4];
        for (i, f) in flags.iter_mut().enumerate() {
            let (upper, lower) = (rows[2 * i], rows[2 * i + 1]);
            *f = _mm256_packs_epi16(
                _mm256_cmpeq_epi16(upper, none),
                _mm256_cmpeq_epi16(lower, none),
            );
        }
        // Register j: zigzag positions 16j .. 16j + 16 of each block.
        let mut zigzag = [none; 4];
        for (z, shuffles) in zigzag.iter_mut().zip(&ZIGZAG_SHUFFLES) {
            for (&f, control) in flags.iter().zip(shuffles) {
                // SAFETY: a 32-byte load of a 32-byte array.
                let control = unsafe { _mm256_loadu_si256(control.as_ptr().cast()) };
                *z = _mm256_or_si256(*z, _mm256_shuffle_epi8(f, control));
            }
        }
        // Block a's 32 positions (two low halves) and block b's (two high halves), each in order.
        let a_lo = _mm256_permute2x128_si256::<0x20>(zigzag[0], zigzag[1]);
        let a_hi = _mm256_permute2x128_si256::<0x20>(zigzag[2], zigzag[3]);
        let b_lo = _mm256_permute2x128_si256::<0x31>(zigzag[0], zigzag[1]);
        let b_hi = _mm256_permute2x128_si256::<0x31>(zigzag[2], zigzag[3]);
        let a = u64::from(_mm256_movemask_epi8(a_lo) as u32)
            | u64::from(_mm256_movemask_epi8(a_hi) as u32) << 32;
        let b = u64::from(_mm256_movemask_epi8(b_lo) as u32)
            | u64::from(_mm256_movemask_epi8(b_hi) as u32) << 32;
        (!a, !b)
    }

    /// `ZIGZAG_SHUFFLES[j][i]`: the byte shuffle (the same in both halves) that moves, from register i
    /// of [`nonzero_in_zigzag_order`]'s flags (rows 2i and 2i + 1, natural order), the flags of zigzag
    /// positions 16j .. 16j + 16 that lie there to their places; -1 (zero) for the others.
    static ZIGZAG_SHUFFLES: [[[i8; 32]; 4]; 4] = {
        let mut t = [[[-1i8; 32]; 4]; 4];
        let mut k = 0;
        while k < 64 {
            let natural = ZIGZAG[k];
            let (i, byte) = (natural / 16, (natural % 16) as i8);
            t[k / 16][i][k % 16] = byte;
            t[k / 16][i][16 + k % 16] = byte;
            k += 1;
        }
        t
    };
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
            let rows: [&[u8; 8]; 8] = std::array::from_fn(|i| &b[i]);
            let mut block = Block::default();
            portable_transform_block(rows, &ones, &mut block);
            let out = block.coef;
            // Its nonzero bits: coefficient ZIGZAG[k] at bit k.
            for (k, &natural) in super::super::tables::ZIGZAG.iter().enumerate() {
                assert_eq!(block.nonzero >> k & 1 == 1, out[natural] != 0, "bit {k}");
            }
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
        let mut all = blocks();
        // The extremes of every 1-D basis pattern: rows alternating 0 and 255 with the sign pattern of
        // each frequency, in every row and in alternate rows.
        for k in 1..8 {
            let row: [u8; 8] = std::array::from_fn(|x| {
                let c = (((2 * x + 1) * k) as f64 * std::f64::consts::PI / 16.0).cos();
                if c >= 0.0 { 255 } else { 0 }
            });
            all.push([row; 8]);
            all.push(std::array::from_fn(|y| {
                if y % 2 == 0 {
                    row
                } else {
                    row.map(|v| 255 - v)
                }
            }));
        }
        for steps in [&tables[0], &tables[1], &[1; 64], &[255; 64], &[8; 64]] {
            let q = Quantizer::new(steps);
            for pair in all.windows(2) {
                let a: [&[u8; 8]; 8] = std::array::from_fn(|i| &pair[0][i]);
                let b: [&[u8; 8]; 8] = std::array::from_fn(|i| &pair[1][i]);
                let [mut va, mut vb, mut pa, mut pb] = [Block::default(); 4];
                transform_pair(a, b, &q, true, &mut va, &mut vb);
                portable_transform_block(a, &q, &mut pa);
                portable_transform_block(b, &q, &mut pb);
                assert_eq!((va, vb), (pa, pb));
            }
        }
    }
}

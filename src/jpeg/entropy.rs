//! Baseline Huffman coding of quantized blocks into the entropy-coded segment: a 64-bit bit buffer,
//! zero runs found from a bit mask of the nonzero coefficients, each (run, coefficient) pair's code and
//! magnitude bits in one table lookup, and 0xFF bytes stuffed with 0x00 (when the staged bytes are
//! moved to the output, a few blocks at a time).

use super::fdct::Block;
use super::tables::{HuffmanSpec, ZIGZAG};

/// A Huffman table as the encoder uses it: each symbol's code and its length, and both with room for
/// the magnitude bits that follow the code (a symbol's low four bits are their count, in the DC and
/// AC tables alike), so that coding a value takes one lookup of each.
pub(super) struct HuffmanCodes {
    code: [u32; 256],
    len: [u32; 256],
    /// `code[s] << (s & 15)`.
    prefix: [u32; 256],
    /// `len[s] + (s & 15)`.
    span: [u32; 256],
}

impl HuffmanCodes {
    /// The canonical codes of `spec` (T.81 Annex C: codes of each length count up from the previous
    /// length's last code, shifted left by one).
    pub(super) fn new(spec: &HuffmanSpec) -> HuffmanCodes {
        let mut t = HuffmanCodes {
            code: [0; 256],
            len: [0; 256],
            prefix: [0; 256],
            span: [0; 256],
        };
        let (mut code, mut k) = (0u32, 0usize);
        for (i, &count) in spec.bits.iter().enumerate() {
            for _ in 0..count {
                let s = usize::from(spec.values[k]);
                t.code[s] = code;
                t.len[s] = i as u32 + 1;
                code += 1;
                k += 1;
            }
            code <<= 1;
        }
        for s in 0..256 {
            let size = s as u32 & 15;
            t.prefix[s] = t.code[s] << size;
            t.span[s] = t.len[s] + size;
        }
        t
    }
}

/// An AC table as the coder's loop uses it: for every zero run (0–15) before a nonzero coefficient and
/// every 12-bit two's-complement value of the coefficient, the symbol's code with the value's magnitude
/// bits after it, and their count — one lookup a coefficient where the run's symbol (size category,
/// then code) took three (and the table's ZRL and EOB for the rest). 512 KiB a table; a block's
/// coefficients are mostly small, so the entries in use are a few KiB of it.
pub(super) struct AcCodes {
    codes: HuffmanCodes,
    /// At `run << 12 | (v & 0xFFF)`: `[code << size | bits, len + size]` of [`magnitude`]`(v)`'s
    /// (size, bits) after `run` zeros (entries of sizes the table has no code for are never used:
    /// AC coefficients of 8-bit samples have at most 10 bits).
    coded: Box<[[u32; 2]; 1 << 16]>,
}

impl AcCodes {
    /// The loop's table of the AC table `spec`.
    pub(super) fn new(spec: &HuffmanSpec) -> AcCodes {
        let codes = HuffmanCodes::new(spec);
        let mut coded: Box<[[u32; 2]; 1 << 16]> = vec![[0u32; 2]; 1 << 16]
            .into_boxed_slice()
            .try_into()
            .expect("65,536 entries");
        for (at, entry) in coded.iter_mut().enumerate() {
            let (run, value) = (at as u32 >> 12, at & 0xFFF);
            // Sign-extend the 12 bits.
            let (size, bits) = magnitude(((value as i32) << 20) >> 20);
            let sym = ((run << 4) | size) as usize & 0xFF;
            *entry = [codes.prefix[sym] | bits, codes.span[sym]];
        }
        AcCodes { codes, coded }
    }
}

/// Bytes of the segment staged before they are appended to the output: room for several blocks (a
/// power of two, see [`Bits::flush`]); the stage has eight bytes more, for the last word written.
const STAGE: usize = 4096;

/// The most bytes one block can add to the stage: its bits (a DC code and magnitude of at most 22
/// bits; 63 AC codes of at most 16 bits with magnitudes of at most 10, and at most three ZRLs and an
/// EOB; 1,736 bits in all, 217 bytes), and the rest of the last 64-bit word written.
const MAX_BLOCK_BYTES: usize = 217 + 8;

/// Appends bits to the entropy-coded segment, most significant first.
///
/// Bytes go to a fixed stage first and reach the output vector a few blocks at a time, so that a
/// block's coder works on memory it owns with its bit buffer in registers. The stage holds the bytes
/// unstuffed; each 0xFF gets its 0x00 on the way out, where a vector search finds the few there are
/// (checking every staged word for one took a sixth of the coder's instructions).
pub(super) struct BitWriter<'a> {
    out: &'a mut Vec<u8>,
    /// The newest bits at the bottom; bits above the `pending` ones are stale and are shifted out
    /// before they are written.
    acc: u64,
    /// See [`Bits::pending`].
    pending: u32,
    stage: Box<[u8; STAGE + 8]>,
    /// Bytes used in `stage`.
    staged: usize,
    /// Whether [`Self::block`]'s vector path may use AVX-512 F and BW ([`Self::block_avx512`]).
    avx512: bool,
    /// Whether it may use AVX-512 VBMI2 as well ([`Self::block_packed`]).
    vbmi2: bool,
}

/// A [`BitWriter`]'s state while it codes a block: the bit buffer and the stage, as locals (so that
/// they stay in registers).
struct Bits<'s> {
    acc: u64,
    /// Bits in `acc` not yet staged (the newest at the bottom): at most 7 between codes.
    pending: u32,
    stage: &'s mut [u8; STAGE + 8],
    staged: usize,
}

impl Bits<'_> {
    /// The bit buffer and the stage's length, for [`BitWriter::keep`].
    #[inline(always)]
    fn state(&self) -> (u64, u32, usize) {
        (self.acc, self.pending, self.staged)
    }

    /// Appends the low `n` bits of `bits` (`n` ≤ 56; higher bits of `bits` must be zero) and stages
    /// the whole bytes.
    #[inline(always)]
    fn put(&mut self, bits: u32, n: u32) {
        self.add(bits, n);
        self.flush();
    }

    /// Appends the low `n` bits of `bits` without staging them: at most 63 may be pending after.
    #[inline(always)]
    fn add(&mut self, bits: u32, n: u32) {
        self.acc = (self.acc << n) | u64::from(bits);
        self.pending += n;
    }

    /// Stages the whole pending bytes, leaving at most 7 bits pending. Branch-free: the coder stages
    /// after every second code, always, where a branch on a full buffer (where a code's bits end
    /// depends on the image) was mispredicted about once every few codes.
    #[inline(always)]
    fn flush(&mut self) {
        // The pending bits at the top of a word (two shifts, so that no bits pending is no shift by 64).
        let top = (self.acc << (63 - self.pending)) << 1;
        // Eight bytes written, the whole ones kept: the rest is overwritten by the next codes.
        // Written at the stage's length masked to the stage, which needs no bounds check (one was a
        // tenth of the loop's branches): a block begins with at most `STAGE - MAX_BLOCK_BYTES` bytes
        // staged (`BitWriter::bits`) and stages at most 217 more, so the mask never changes the
        // index, and `BitWriter::keep` checks that it did not.
        let at = self.staged & (STAGE - 1);
        self.stage[at..at + 8].copy_from_slice(&top.to_be_bytes());
        self.staged += (self.pending / 8) as usize;
        self.pending &= 7;
    }
}

impl<'a> BitWriter<'a> {
    pub(super) fn new(out: &'a mut Vec<u8>) -> BitWriter<'a> {
        BitWriter {
            out,
            acc: 0,
            pending: 0,
            stage: Box::new([0; STAGE + 8]),
            staged: 0,
            #[cfg(target_arch = "x86_64")]
            avx512: crate::simd::avx512bw(),
            #[cfg(not(target_arch = "x86_64"))]
            avx512: false,
            #[cfg(target_arch = "x86_64")]
            vbmi2: crate::simd::avx512vbmi2(),
            #[cfg(not(target_arch = "x86_64"))]
            vbmi2: false,
        }
    }

    /// The bit buffer and the stage as a block's coder uses them, after moving the stage to the
    /// output if a block might not fit in it. [`Self::keep`] stores them back.
    #[inline(always)]
    fn bits(&mut self) -> Bits<'_> {
        if self.staged > STAGE - MAX_BLOCK_BYTES {
            self.drain();
        }
        Bits {
            acc: self.acc,
            pending: self.pending,
            stage: &mut self.stage,
            staged: self.staged,
        }
    }

    /// Stores back what [`Self::bits`] lent.
    #[inline(always)]
    fn keep(&mut self, (acc, pending, staged): (u64, u32, usize)) {
        // The bound `Bits::flush` relies on (a block's bytes are bounded by `MAX_BLOCK_BYTES`).
        assert!(staged < STAGE, "a block overran the entropy coder's stage");
        (self.acc, self.pending, self.staged) = (acc, pending, staged);
    }

    /// Appends the staged bytes to the output, each 0xFF followed by a 0x00.
    fn drain(&mut self) {
        let bytes = &self.stage[..self.staged];
        let mut from = 0;
        for at in memchr::memchr_iter(0xFF, bytes) {
            self.out.extend_from_slice(&bytes[from..=at]);
            self.out.push(0);
            from = at + 1;
        }
        self.out.extend_from_slice(&bytes[from..]);
        self.staged = 0;
    }

    /// Appends the low `n` bits of `bits` (1 ≤ `n` ≤ 32; higher bits of `bits` must be zero).
    #[cfg(test)]
    fn put(&mut self, bits: u32, n: u32) {
        let mut w = self.bits();
        w.put(bits, n);
        let state = w.state();
        self.keep(state);
    }

    /// Pads the last byte with one bits (as libjpeg does) and writes what is left.
    pub(super) fn finish(mut self) {
        let mut w = self.bits();
        let pad = (8 - w.pending % 8) % 8;
        if pad > 0 {
            w.put((1 << pad) - 1, pad);
        }
        let state = w.state();
        self.keep(state);
        self.drain();
    }

    /// Codes one quantized block whose component's previous DC was `*last_dc`, through the
    /// bit-manipulation instructions when `bmi` (the caller checked that the CPU has BMI1, BMI2 and
    /// LZCNT). A call of its own rather than inlined into the scan, where the DCT's vectors and the
    /// scan's state left the coder's loop too few registers.
    #[inline(always)]
    pub(super) fn block(
        &mut self,
        block: &Block,
        last_dc: &mut i32,
        dc: &HuffmanCodes,
        ac: &AcCodes,
        bmi: bool,
    ) {
        #[cfg(target_arch = "x86_64")]
        if bmi {
            if self.vbmi2 {
                // SAFETY: the caller checked BMI1, BMI2 and LZCNT, `new` AVX-512 F, BW and VBMI2.
                unsafe { self.block_packed(block, last_dc, dc, ac) };
                return;
            }
            if self.avx512 {
                // SAFETY: the caller checked BMI1, BMI2 and LZCNT, `new` AVX-512 F and BW.
                unsafe { self.block_avx512(block, last_dc, dc, ac) };
                return;
            }
            // SAFETY: the caller checked the CPU's extensions.
            unsafe { self.block_bmi(block, last_dc, dc, ac) };
            return;
        }
        let _ = bmi;
        self.block_portable(block, last_dc, dc, ac);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "bmi1,bmi2,lzcnt")]
    #[inline(never)]
    fn block_bmi(&mut self, block: &Block, last_dc: &mut i32, dc: &HuffmanCodes, ac: &AcCodes) {
        self.code_block::<false>(&block.coef, block.nonzero, last_dc, dc, ac);
    }

    /// [`Self::block_avx512`] with the loop's table indices made for the whole block in vector
    /// registers: the nonzero AC coefficients (zigzag order) and their positions packed to the bottom
    /// by VBMI2's compress, each one's zero run as its position less the one before less one, and
    /// `run << 12 | value & 0xFFF` stored for the loop, which then only looks up and appends. A block
    /// with a run of sixteen zeros or more (ZRLs, rare at the qualities shards use) goes the way of
    /// [`Self::block_avx512`]. The same table entries in the same order, so the same bits.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512bw,avx512vbmi2,bmi1,bmi2,lzcnt,popcnt")]
    #[inline(never)]
    fn block_packed(&mut self, block: &Block, last_dc: &mut i32, dc: &HuffmanCodes, ac: &AcCodes) {
        use std::arch::x86_64::*;
        let nonzero = block.nonzero & !1;
        let (low_mask, high_mask) = (nonzero as u32, (nonzero >> 32) as u32);
        let (low_count, high_count) = (low_mask.count_ones(), high_mask.count_ones());
        let count = (low_count + high_count) as usize;
        // The low half's indices at 0.., the high half's right after them (each store 32 lanes).
        let mut indices = [0u16; 96];
        // SAFETY: 64 i16 are two 512-bit vectors (`block.coef`, `ZIGZAG_U16`, `POSITIONS_U16`); 32
        // lanes from `low_count` ≤ 31 fit in `indices`.
        let short_runs = unsafe {
            let low = _mm512_loadu_si512(block.coef.as_ptr().cast());
            let high = _mm512_loadu_si512(block.coef.as_ptr().add(32).cast());
            let up = _mm512_loadu_si512(SHIFT_UP_U16.as_ptr().cast());
            let (ones, fifteen, low12) = (
                _mm512_set1_epi16(1),
                _mm512_set1_epi16(15),
                _mm512_set1_epi16(0xFFF),
            );
            // The position before the high half's first nonzero one: the low half's last (or the DC).
            let before_high = if low_mask == 0 {
                0
            } else {
                31 - low_mask.leading_zeros()
            };
            let mut long = 0u32;
            for (half, mask, used, before, at) in [
                (0, low_mask, low_count, 0, 0),
                (1, high_mask, high_count, before_high, low_count as usize),
            ] {
                let order = _mm512_loadu_si512(ZIGZAG_U16.as_ptr().add(32 * half).cast());
                let positions = _mm512_loadu_si512(POSITIONS_U16.as_ptr().add(32 * half).cast());
                let values =
                    _mm512_maskz_compress_epi16(mask, _mm512_permutex2var_epi16(low, order, high));
                let positions = _mm512_maskz_compress_epi16(mask, positions);
                let previous = _mm512_mask_permutexvar_epi16(
                    _mm512_set1_epi16(before as i16),
                    !1,
                    up,
                    positions,
                );
                let run = _mm512_sub_epi16(_mm512_sub_epi16(positions, previous), ones);
                // The lanes holding this half's `used` coefficients (up to all 32).
                let lanes = ((1u64 << used) - 1) as u32;
                long |= _mm512_cmpgt_epu16_mask(run, fifteen) & lanes;
                let index = _mm512_or_si512(
                    _mm512_slli_epi16::<12>(run),
                    _mm512_and_si512(values, low12),
                );
                _mm512_storeu_si512(indices.as_mut_ptr().add(at).cast(), index);
            }
            long == 0
        };
        if !short_runs {
            // (This function's features include those of `block_avx512`.)
            self.block_avx512(block, last_dc, dc, ac);
            return;
        }
        let mut w = self.bits();
        put_dc(&mut w, block.coef[0], last_dc, dc);
        // Staged after every second code, as in `code_block`.
        let mut pairs = indices[..count].chunks_exact(2);
        for pair in &mut pairs {
            let [bits, n] = ac.coded[usize::from(pair[0])];
            w.add(bits, n);
            let [bits, n] = ac.coded[usize::from(pair[1])];
            w.add(bits, n);
            w.flush();
        }
        if let [last] = pairs.remainder() {
            let [bits, n] = ac.coded[usize::from(*last)];
            w.add(bits, n);
        }
        // An EOB unless the last coefficient (zigzag 63) is nonzero.
        if nonzero >> 63 == 0 {
            w.add(ac.codes.code[0], ac.codes.len[0]);
        }
        w.flush();
        let state = w.state();
        self.keep(state);
    }

    /// [`Self::block_bmi`] with the coefficients put in zigzag order first by two AVX-512 word
    /// permutes, so that the coder's loop reads each coefficient straight from its position: one
    /// dependent load less a coefficient (the encode 1.11× faster on an AMD Zen 5, docs/performance.md).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512bw,bmi1,bmi2,lzcnt")]
    #[inline(never)]
    fn block_avx512(&mut self, block: &Block, last_dc: &mut i32, dc: &HuffmanCodes, ac: &AcCodes) {
        use std::arch::x86_64::*;
        let mut zigzag = [0i16; 64];
        // SAFETY: 64 i16 are two 512-bit vectors, in `block.coef`, `ZIGZAG_U16` and `zigzag` alike.
        unsafe {
            let low = _mm512_loadu_si512(block.coef.as_ptr().cast());
            let high = _mm512_loadu_si512(block.coef.as_ptr().add(32).cast());
            for half in 0..2 {
                let from = _mm512_loadu_si512(ZIGZAG_U16.as_ptr().add(32 * half).cast());
                let values = _mm512_permutex2var_epi16(low, from, high);
                _mm512_storeu_si512(zigzag.as_mut_ptr().add(32 * half).cast(), values);
            }
        }
        self.code_block::<true>(&zigzag, block.nonzero, last_dc, dc, ac);
    }

    #[inline(never)]
    fn block_portable(
        &mut self,
        block: &Block,
        last_dc: &mut i32,
        dc: &HuffmanCodes,
        ac: &AcCodes,
    ) {
        self.code_block::<false>(&block.coef, block.nonzero, last_dc, dc, ac);
    }

    /// Codes the block of coefficients `coef` (in zigzag order when `ZIGZAG`, else natural) with the
    /// mask `nonzero` of its nonzero ones (bit k: zigzag position k).
    #[inline(always)]
    fn code_block<const ZIGZAG: bool>(
        &mut self,
        coef: &[i16; 64],
        nonzero: u64,
        last_dc: &mut i32,
        dc: &HuffmanCodes,
        ac: &AcCodes,
    ) {
        let mut w = self.bits();
        put_dc(&mut w, coef[0], last_dc, dc);

        // The nonzero AC coefficients in zigzag order, each after its run of zeros.
        let mut nonzero = nonzero & !1;
        let mut prev = 0u32;
        // Staged after every second code: two codes (at most 27 bits each) and 7 pending bits fit.
        while nonzero != 0 {
            ac_code::<ZIGZAG>(&mut w, coef, &mut nonzero, &mut prev, ac);
            if nonzero == 0 {
                break;
            }
            ac_code::<ZIGZAG>(&mut w, coef, &mut nonzero, &mut prev, ac);
            w.flush();
        }
        if prev != 63 {
            w.add(ac.codes.code[0], ac.codes.len[0]);
        }
        w.flush();
        let state = w.state();
        self.keep(state);
    }
}

/// Stages the code and magnitude bits of the DC coefficient `value`'s difference from its component's
/// previous one, `*last_dc`, which becomes `value`.
#[inline(always)]
fn put_dc(w: &mut Bits<'_>, value: i16, last_dc: &mut i32, dc: &HuffmanCodes) {
    let diff = i32::from(value) - *last_dc;
    *last_dc = i32::from(value);
    let (size, bits) = magnitude(diff);
    w.put(dc.prefix[size as usize] | bits, dc.span[size as usize]);
}

/// Adds the code and magnitude bits of the next nonzero AC coefficient in `nonzero` (and clears its
/// bit), after the run of zeros since `prev`; a run of sixteen or more stages first, then its ZRLs.
/// `coef` is in zigzag order when `ZIGZAG`, else in natural order.
#[inline(always)]
fn ac_code<const ZIGZAG: bool>(
    w: &mut Bits<'_>,
    coef: &[i16; 64],
    nonzero: &mut u64,
    prev: &mut u32,
    ac: &AcCodes,
) {
    let k = nonzero.trailing_zeros();
    *nonzero &= *nonzero - 1;
    let mut run = k - *prev - 1;
    *prev = k;
    if run >= 16 {
        w.flush();
        let state = w.state();
        (w.acc, w.pending, w.staged) = zero_runs(w.stage, state, run, ac);
        run &= 15;
    }
    let v = if ZIGZAG {
        coef[k as usize & 63]
    } else {
        coef[usize::from(ZIGZAG_U8[k as usize & 63])]
    };
    // Run-major: the entries of small coefficients after short runs, most of those coded, lie together.
    let at = ((run as usize) << 12 | usize::from(v as u16 & 0xFFF)) & 0xFFFF;
    let [bits, n] = ac.coded[at];
    w.add(bits, n);
}

/// Writes a ZRL (sixteen zeros) for each whole sixteen of a run of `run` zeros, to the bit buffer and
/// stage of `state` (a [`Bits::state`]); returns the new state. Rare at the qualities shards use, so
/// kept out of the coder's loop, and given the state by value so that the loop keeps it in registers.
#[cold]
#[inline(never)]
fn zero_runs(
    stage: &mut [u8; STAGE + 8],
    (acc, pending, staged): (u64, u32, usize),
    run: u32,
    ac: &AcCodes,
) -> (u64, u32, usize) {
    let mut w = Bits {
        acc,
        pending,
        stage,
        staged,
    };
    for _ in 0..run >> 4 {
        w.put(ac.codes.code[0xF0], ac.codes.len[0xF0]);
    }
    w.state()
}

/// 0..64 as 16-bit lanes: the zigzag positions, for [`BitWriter::block_packed`].
const POSITIONS_U16: [u16; 64] = {
    let mut t = [0u16; 64];
    let mut i = 0;
    while i < 64 {
        t[i] = i as u16;
        i += 1;
    }
    t
};

/// Lane i takes lane i − 1 (lane 0 is replaced), for [`BitWriter::block_packed`]'s previous positions.
const SHIFT_UP_U16: [u16; 32] = {
    let mut t = [0u16; 32];
    let mut i = 1;
    while i < 32 {
        t[i] = (i - 1) as u16;
        i += 1;
    }
    t
};

/// The zigzag order as 16-bit lanes, for [`BitWriter::block_avx512`]'s permutes.
const ZIGZAG_U16: [u16; 64] = {
    let mut t = [0u16; 64];
    let mut i = 0;
    while i < 64 {
        t[i] = ZIGZAG[i] as u16;
        i += 1;
    }
    t
};

/// The zigzag order as bytes (a smaller table for the coder's loop).
const ZIGZAG_U8: [u8; 64] = {
    let mut t = [0u8; 64];
    let mut i = 0;
    while i < 64 {
        t[i] = ZIGZAG[i] as u8;
        i += 1;
    }
    t
};

/// The size category of `v` (bits of its magnitude) and the bits that follow its code: `v` itself if
/// positive, `v - 1` in that many bits if negative (the DC differences, and [`AcCodes`]' table).
#[inline(always)]
const fn magnitude(v: i32) -> (u32, u32) {
    let size = 32 - v.unsigned_abs().leading_zeros();
    let bits = if v < 0 { v - 1 } else { v } as u32;
    (size, bits & ((1u32 << size) - 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Blocks of every shape the coder's paths treat apart: no AC coefficient, all 63, only the last
    /// (no EOB), only the high half, runs of 15, 16, 31, 32 and 47 zeros (ZRLs), the largest values,
    /// and random masks and values.
    fn blocks() -> Vec<Block> {
        let mut shapes: Vec<[i16; 64]> = Vec::new();
        let mut zz = [0i16; 64];
        zz[0] = 5;
        shapes.push(zz);
        // Odd, so never zero.
        shapes.push(std::array::from_fn(|k| ((k as i16 % 7) - 3) | 1));
        let mut only_last = [0i16; 64];
        only_last[63] = -1023;
        shapes.push(only_last);
        let mut high = [0i16; 64];
        (32..64).for_each(|k| high[k] = if k % 2 == 0 { 1023 } else { -2 });
        shapes.push(high);
        for run in [15usize, 16, 31, 32, 47] {
            let mut z = [0i16; 64];
            z[1] = 3;
            z[2 + run.min(61)] = -7;
            shapes.push(z);
        }
        // xorshift64
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for _ in 0..4000 {
            let mut z = [0i16; 64];
            let density = next() % 64;
            for (k, v) in z.iter_mut().enumerate() {
                let r = next();
                if k == 0 || r % 64 < density {
                    *v = ((r >> 20) % 2047) as i16 - 1023;
                }
            }
            shapes.push(z);
        }
        shapes
            .into_iter()
            .map(|zz| {
                let mut block = Block {
                    nonzero: 0,
                    ..Block::default()
                };
                for (k, &v) in zz.iter().enumerate() {
                    block.coef[ZIGZAG[k]] = v;
                    block.nonzero |= u64::from(v != 0) << k;
                }
                block
            })
            .collect()
    }

    /// Every path the CPU has codes every block of [`blocks`] to the portable path's bytes.
    #[test]
    fn every_coder_path_writes_the_portable_paths_bytes() {
        let (dc, ac) = (
            HuffmanCodes::new(&super::super::tables::DC_LUMA),
            AcCodes::new(&super::super::tables::AC_LUMA),
        );
        let code = |path: &dyn Fn(&mut BitWriter, &Block, &mut i32)| {
            let mut out = Vec::new();
            let mut w = BitWriter::new(&mut out);
            let mut last = 0;
            for block in &blocks() {
                path(&mut w, block, &mut last);
            }
            w.finish();
            out
        };
        let portable = code(&|w, b, last| w.block_portable(b, last, &dc, &ac));
        assert!(portable.len() > 100_000);
        #[cfg(target_arch = "x86_64")]
        {
            let has = |f: &str| {
                std::arch::is_x86_feature_detected!("bmi2")
                    && match f {
                        "bmi" => true,
                        "avx512" => crate::simd::avx512bw(),
                        _ => crate::simd::avx512vbmi2(),
                    }
            };
            if has("bmi") {
                // SAFETY (each call): the CPU has the path's extensions (checked here).
                let bmi = code(&|w, b, last| unsafe { w.block_bmi(b, last, &dc, &ac) });
                assert!(bmi == portable, "the BMI path");
            }
            if has("avx512") {
                let avx512 = code(&|w, b, last| unsafe { w.block_avx512(b, last, &dc, &ac) });
                assert!(avx512 == portable, "the AVX-512 path");
            }
            if has("vbmi2") {
                let packed = code(&|w, b, last| unsafe { w.block_packed(b, last, &dc, &ac) });
                assert!(packed == portable, "the AVX-512 VBMI2 path");
            }
        }
    }

    #[test]
    fn the_canonical_codes_of_the_dc_luma_table_are_the_standards() {
        let t = HuffmanCodes::new(&super::super::tables::DC_LUMA);
        // Table K.3: category 0 is "00", 1–5 are "010".."110", 6 is "1110", 11 is "111111110".
        assert_eq!((t.code[0], t.len[0]), (0b00, 2));
        assert_eq!((t.code[1], t.len[1]), (0b010, 3));
        assert_eq!((t.code[5], t.len[5]), (0b110, 3));
        assert_eq!((t.code[6], t.len[6]), (0b1110, 4));
        assert_eq!((t.code[11], t.len[11]), (0b1_1111_1110, 9));
    }

    #[test]
    fn every_run_and_ac_value_is_its_symbols_code_then_its_magnitude_bits() {
        let spec = &super::super::tables::AC_LUMA;
        let (t, codes) = (AcCodes::new(spec), HuffmanCodes::new(spec));
        // Every value an AC coefficient of 8-bit samples can take (at most 10 bits), after every run.
        for v in (-1023i32..=1023).filter(|&v| v != 0) {
            for run in 0..16u32 {
                let (size, bits) = magnitude(v);
                let sym = (run << 4 | size) as usize;
                assert!(codes.len[sym] > 0, "the table codes run {run}, size {size}");
                let want = [codes.code[sym] << size | bits, codes.len[sym] + size];
                let at = (run as usize) << 12 | usize::from(v as u16 & 0xFFF);
                assert_eq!(t.coded[at], want, "v = {v}, run = {run}");
            }
        }
        // Table K.5: run 0, size 1 is "00" (then the magnitude bit 1: "001", three bits); run 15,
        // size 10 is the last 16-bit code.
        assert_eq!(t.coded[1], [0b001, 3]);
        assert_eq!(
            t.coded[15 << 12 | usize::from(-1023i16 as u16 & 0xFFF)],
            [0xFFFE << 10, 26]
        );
    }

    #[test]
    fn magnitudes_follow_the_standard() {
        assert_eq!(magnitude(0), (0, 0));
        assert_eq!(magnitude(1), (1, 1));
        assert_eq!(magnitude(-1), (1, 0));
        assert_eq!(magnitude(-3), (2, 0b00));
        assert_eq!(magnitude(5), (3, 0b101));
        assert_eq!(magnitude(-5), (3, 0b010));
        assert_eq!(magnitude(-2047), (11, 0));
    }

    #[test]
    fn bits_are_written_most_significant_first_with_ff_stuffed_and_one_padding() {
        let mut out = Vec::new();
        let mut w = BitWriter::new(&mut out);
        w.put(0b101, 3);
        w.put(0xFFFF, 16); // crosses bytes: 101 11111 | 11111111 | 111 → 0xBF 0xFF 0xE0|pad
        for _ in 0..20 {
            w.put(0x1234567, 28); // crosses the 64-bit word boundary several times
        }
        w.finish();
        // The same stream bit by bit.
        let mut bits: Vec<bool> = Vec::new();
        let mut push = |v: u32, n: u32| (0..n).rev().for_each(|i| bits.push(v >> i & 1 == 1));
        push(0b101, 3);
        push(0xFFFF, 16);
        for _ in 0..20 {
            push(0x1234567, 28);
        }
        while !bits.len().is_multiple_of(8) {
            bits.push(true);
        }
        let mut want = Vec::new();
        for byte in bits.chunks(8) {
            let b = byte.iter().fold(0u8, |a, &x| a << 1 | u8::from(x));
            want.push(b);
            if b == 0xFF {
                want.push(0);
            }
        }
        assert_eq!(out, want);
    }
}

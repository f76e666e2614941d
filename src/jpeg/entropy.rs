//! Baseline Huffman coding of quantized blocks into the entropy-coded segment: a 64-bit bit buffer,
//! zero runs found from a bit mask of the nonzero coefficients, and 0xFF bytes stuffed with 0x00.

use super::fdct::Block;
use super::tables::{HuffmanSpec, ZIGZAG};

/// A Huffman table as the encoder uses it: each symbol's code and its length.
pub(super) struct HuffmanCodes {
    code: [u32; 256],
    len: [u32; 256],
}

impl HuffmanCodes {
    /// The canonical codes of `spec` (T.81 Annex C: codes of each length count up from the previous
    /// length's last code, shifted left by one).
    pub(super) fn new(spec: &HuffmanSpec) -> HuffmanCodes {
        let mut t = HuffmanCodes {
            code: [0; 256],
            len: [0; 256],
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
        t
    }
}

/// Appends bits to the entropy-coded segment, most significant first.
pub(super) struct BitWriter<'a> {
    out: &'a mut Vec<u8>,
    /// The newest bits at the bottom; bits above the `64 - free` valid ones are stale and are shifted
    /// out before they are written.
    acc: u64,
    free: u32,
}

impl<'a> BitWriter<'a> {
    pub(super) fn new(out: &'a mut Vec<u8>) -> BitWriter<'a> {
        BitWriter {
            out,
            acc: 0,
            free: 64,
        }
    }

    /// Appends the low `n` bits of `bits` (`n` ≤ 32; higher bits of `bits` must be zero).
    #[inline(always)]
    fn put(&mut self, bits: u32, n: u32) {
        let bits = u64::from(bits);
        if n < self.free {
            self.acc = (self.acc << n) | bits;
            self.free -= n;
        } else {
            let rest = n - self.free;
            let word = (self.acc << self.free) | (bits >> rest);
            self.flush_word(word);
            self.acc = bits;
            self.free = 64 - rest;
        }
    }

    /// Writes 64 bits, stuffing a zero byte after each 0xFF.
    #[inline(always)]
    fn flush_word(&mut self, word: u64) {
        let bytes = word.to_be_bytes();
        // A byte of `word` is 0xFF exactly where a byte of `!word` is zero.
        let inv = !word;
        let has_ff = inv.wrapping_sub(0x0101_0101_0101_0101) & !inv & 0x8080_8080_8080_8080 != 0;
        if has_ff {
            bytes.into_iter().for_each(|b| self.push_stuffed(b));
        } else {
            self.out.extend_from_slice(&bytes);
        }
    }

    /// Pads the last byte with one bits (as libjpeg does) and writes what is left.
    #[inline(always)]
    pub(super) fn finish(mut self) {
        let used = 64 - self.free;
        let pad = (8 - used % 8) % 8;
        if pad > 0 {
            self.put((1 << pad) - 1, pad);
        }
        let used = 64 - self.free;
        for i in 0..used / 8 {
            self.push_stuffed((self.acc >> (used - 8 - 8 * i)) as u8);
        }
    }

    /// Writes one byte of the segment, and a zero after it if it is 0xFF.
    #[inline(always)]
    fn push_stuffed(&mut self, b: u8) {
        self.out.push(b);
        if b == 0xFF {
            self.out.push(0);
        }
    }

    /// Codes one quantized block whose component's previous DC was `*last_dc`.
    #[inline(always)]
    pub(super) fn block(
        &mut self,
        block: &Block,
        last_dc: &mut i32,
        dc: &HuffmanCodes,
        ac: &HuffmanCodes,
    ) {
        let coef = &block.coef;
        let diff = i32::from(coef[0]) - *last_dc;
        *last_dc = i32::from(coef[0]);
        let (size, value) = magnitude(diff);
        self.put(
            (dc.code[size as usize] << size) | value,
            dc.len[size as usize] + size,
        );

        // The nonzero AC coefficients in zigzag order, each after its run of zeros.
        let mut nonzero = block.nonzero & !1;
        let mut prev = 0u32;
        while nonzero != 0 {
            let k = nonzero.trailing_zeros();
            nonzero &= nonzero - 1;
            let mut run = k - prev - 1;
            while run >= 16 {
                self.put(ac.code[0xF0], ac.len[0xF0]);
                run -= 16;
            }
            let (size, value) = magnitude(i32::from(coef[ZIGZAG[k as usize & 63]]));
            let sym = ((run << 4) | size) as usize;
            self.put((ac.code[sym] << size) | value, ac.len[sym] + size);
            prev = k;
        }
        if prev != 63 {
            self.put(ac.code[0], ac.len[0]);
        }
    }
}

/// The size category of `v` (bits of its magnitude) and the bits that follow its code: `v` itself if
/// positive, `v - 1` in that many bits if negative.
#[inline(always)]
fn magnitude(v: i32) -> (u32, u32) {
    let size = 32 - v.unsigned_abs().leading_zeros();
    let bits = if v < 0 { v - 1 } else { v } as u32;
    (size, bits & ((1u32 << size) - 1))
}

#[cfg(test)]
mod tests {
    use super::*;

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

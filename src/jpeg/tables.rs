//! The constant tables of a baseline JPEG: the zigzag order (and a per-row lookup of it for bit masks),
//! the example quantization tables and the
//! example Huffman tables of the JPEG standard (ITU-T T.81, Annex K), and the IJG quality scaling that
//! libjpeg (and so OpenCV and Pillow) applies to them.

/// `ZIGZAG[i]` is the natural (row-major) index of the `i`-th coefficient in zigzag order.
pub(super) const ZIGZAG: [usize; 64] = [
    0, 1, 8, 16, 9, 2, 3, 10, 17, 24, 32, 25, 18, 11, 4, 5, 12, 19, 26, 33, 40, 48, 41, 34, 27, 20,
    13, 6, 7, 14, 21, 28, 35, 42, 49, 56, 57, 50, 43, 36, 29, 22, 15, 23, 30, 37, 44, 51, 58, 59,
    52, 45, 38, 31, 39, 46, 53, 60, 61, 54, 47, 55, 62, 63,
];

/// `ZIGZAG_BITS[r][b]`: the zigzag-order bits of the coefficients of row `r` (natural indices
/// `8r..8r+8`) whose bits are set in `b`.
pub(super) static ZIGZAG_BITS: [[u64; 256]; 8] = zigzag_bits();

const fn zigzag_bits() -> [[u64; 256]; 8] {
    let mut position = [0u32; 64]; // zigzag position of each natural index
    let mut i = 0;
    while i < 64 {
        position[ZIGZAG[i]] = i as u32;
        i += 1;
    }
    let mut t = [[0u64; 256]; 8];
    let mut row = 0;
    while row < 8 {
        let mut b = 0;
        while b < 256 {
            let mut bits = 0u64;
            let mut col = 0;
            while col < 8 {
                if b >> col & 1 == 1 {
                    bits |= 1 << position[row * 8 + col];
                }
                col += 1;
            }
            t[row][b] = bits;
            b += 1;
        }
        row += 1;
    }
    t
}

/// The standard's luminance quantization table (Table K.1), natural order, for quality 50.
const LUMA_QUANT: [u16; 64] = [
    16, 11, 10, 16, 24, 40, 51, 61, //
    12, 12, 14, 19, 26, 58, 60, 55, //
    14, 13, 16, 24, 40, 57, 69, 56, //
    14, 17, 22, 29, 51, 87, 80, 62, //
    18, 22, 37, 56, 68, 109, 103, 77, //
    24, 35, 55, 64, 81, 104, 113, 92, //
    49, 64, 78, 87, 103, 121, 120, 101, //
    72, 92, 95, 98, 112, 100, 103, 99,
];

/// The standard's chrominance quantization table (Table K.2), natural order, for quality 50.
const CHROMA_QUANT: [u16; 64] = [
    17, 18, 24, 47, 99, 99, 99, 99, //
    18, 21, 26, 66, 99, 99, 99, 99, //
    24, 26, 56, 99, 99, 99, 99, 99, //
    47, 66, 99, 99, 99, 99, 99, 99, //
    99, 99, 99, 99, 99, 99, 99, 99, //
    99, 99, 99, 99, 99, 99, 99, 99, //
    99, 99, 99, 99, 99, 99, 99, 99, //
    99, 99, 99, 99, 99, 99, 99, 99,
];

/// The quantization tables (luminance, chrominance), natural order, for `quality` 1–100, scaled as
/// libjpeg's `jpeg_set_quality` does with baseline limits: below 50 the factor is 5000/quality percent,
/// from 50 up 200 − 2·quality percent; each entry rounds to nearest and is clamped to 1–255.
pub(super) fn quant_tables(quality: u8) -> [[u16; 64]; 2] {
    let q = u32::from(quality.clamp(1, 100));
    let scale = if q < 50 { 5000 / q } else { 200 - 2 * q };
    let scaled =
        |base: &[u16; 64]| base.map(|b| ((u32::from(b) * scale + 50) / 100).clamp(1, 255) as u16);
    [scaled(&LUMA_QUANT), scaled(&CHROMA_QUANT)]
}

/// A Huffman table as the DHT marker carries it: how many codes of each length 1–16, then the symbols
/// in code order.
pub(super) struct HuffmanSpec {
    /// Number of codes of length 1..=16.
    pub bits: [u8; 16],
    /// The symbols, shortest codes first.
    pub values: &'static [u8],
}

/// Table K.3: luminance DC differences.
pub(super) const DC_LUMA: HuffmanSpec = HuffmanSpec {
    bits: [0, 1, 5, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0],
    values: &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11],
};

/// Table K.4: chrominance DC differences.
pub(super) const DC_CHROMA: HuffmanSpec = HuffmanSpec {
    bits: [0, 3, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0],
    values: &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11],
};

/// Table K.5: luminance AC run/size symbols.
pub(super) const AC_LUMA: HuffmanSpec = HuffmanSpec {
    bits: [0, 2, 1, 3, 3, 2, 4, 3, 5, 5, 4, 4, 0, 0, 1, 0x7d],
    values: &[
        0x01, 0x02, 0x03, 0x00, 0x04, 0x11, 0x05, 0x12, 0x21, 0x31, 0x41, 0x06, 0x13, 0x51, 0x61,
        0x07, 0x22, 0x71, 0x14, 0x32, 0x81, 0x91, 0xa1, 0x08, 0x23, 0x42, 0xb1, 0xc1, 0x15, 0x52,
        0xd1, 0xf0, 0x24, 0x33, 0x62, 0x72, 0x82, 0x09, 0x0a, 0x16, 0x17, 0x18, 0x19, 0x1a, 0x25,
        0x26, 0x27, 0x28, 0x29, 0x2a, 0x34, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44, 0x45,
        0x46, 0x47, 0x48, 0x49, 0x4a, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63, 0x64,
        0x65, 0x66, 0x67, 0x68, 0x69, 0x6a, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7a, 0x83,
        0x84, 0x85, 0x86, 0x87, 0x88, 0x89, 0x8a, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99,
        0x9a, 0xa2, 0xa3, 0xa4, 0xa5, 0xa6, 0xa7, 0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4, 0xb5, 0xb6,
        0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3, 0xc4, 0xc5, 0xc6, 0xc7, 0xc8, 0xc9, 0xca, 0xd2, 0xd3,
        0xd4, 0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda, 0xe1, 0xe2, 0xe3, 0xe4, 0xe5, 0xe6, 0xe7, 0xe8,
        0xe9, 0xea, 0xf1, 0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8, 0xf9, 0xfa,
    ],
};

/// Table K.6: chrominance AC run/size symbols.
pub(super) const AC_CHROMA: HuffmanSpec = HuffmanSpec {
    bits: [0, 2, 1, 2, 4, 4, 3, 4, 7, 5, 4, 4, 0, 1, 2, 0x77],
    values: &[
        0x00, 0x01, 0x02, 0x03, 0x11, 0x04, 0x05, 0x21, 0x31, 0x06, 0x12, 0x41, 0x51, 0x07, 0x61,
        0x71, 0x13, 0x22, 0x32, 0x81, 0x08, 0x14, 0x42, 0x91, 0xa1, 0xb1, 0xc1, 0x09, 0x23, 0x33,
        0x52, 0xf0, 0x15, 0x62, 0x72, 0xd1, 0x0a, 0x16, 0x24, 0x34, 0xe1, 0x25, 0xf1, 0x17, 0x18,
        0x19, 0x1a, 0x26, 0x27, 0x28, 0x29, 0x2a, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44,
        0x45, 0x46, 0x47, 0x48, 0x49, 0x4a, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63,
        0x64, 0x65, 0x66, 0x67, 0x68, 0x69, 0x6a, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7a,
        0x82, 0x83, 0x84, 0x85, 0x86, 0x87, 0x88, 0x89, 0x8a, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97,
        0x98, 0x99, 0x9a, 0xa2, 0xa3, 0xa4, 0xa5, 0xa6, 0xa7, 0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4,
        0xb5, 0xb6, 0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3, 0xc4, 0xc5, 0xc6, 0xc7, 0xc8, 0xc9, 0xca,
        0xd2, 0xd3, 0xd4, 0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda, 0xe2, 0xe3, 0xe4, 0xe5, 0xe6, 0xe7,
        0xe8, 0xe9, 0xea, 0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8, 0xf9, 0xfa,
    ],
};

/// libjpeg's accurate integer DCT ("islow", forward and inverse): its constants' fraction bits, the
/// extra bits kept between its passes and its constants, `FIX(x)` = round(x · 2^13).
pub(super) const CONST_BITS: i32 = 13;
pub(super) const PASS1_BITS: i32 = 2;
pub(super) const F0_298: i32 = 2446; // FIX(0.298631336)
pub(super) const F0_390: i32 = 3196; // FIX(0.390180644)
pub(super) const F0_541: i32 = 4433; // FIX(0.541196100)
pub(super) const F0_765: i32 = 6270; // FIX(0.765366865)
pub(super) const F0_899: i32 = 7373; // FIX(0.899976223)
pub(super) const F1_175: i32 = 9633; // FIX(1.175875602)
pub(super) const F1_501: i32 = 12299; // FIX(1.501321110)
pub(super) const F1_847: i32 = 15137; // FIX(1.847759065)
pub(super) const F1_961: i32 = 16069; // FIX(1.961570560)
pub(super) const F2_053: i32 = 16819; // FIX(2.053119869)
pub(super) const F2_562: i32 = 20995; // FIX(2.562915447)
pub(super) const F3_072: i32 = 25172; // FIX(3.072711026)

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_zigzag_order_visits_every_coefficient_once_along_antidiagonals() {
        let mut seen = [false; 64];
        for (i, &n) in ZIGZAG.iter().enumerate() {
            assert!(!seen[n]);
            seen[n] = true;
            if i > 0 {
                let (r, c) = (n / 8, n % 8);
                let (pr, pc) = (ZIGZAG[i - 1] / 8, ZIGZAG[i - 1] % 8);
                // Consecutive entries are neighbours (a step along an antidiagonal or along an edge).
                assert!(r.abs_diff(pr) <= 1 && c.abs_diff(pc) <= 1, "{i}");
                assert!(r + c == pr + pc || r + c == pr + pc + 1, "{i}");
            }
        }
    }

    #[test]
    fn the_huffman_tables_hold_as_many_symbols_as_their_counts_say() {
        for (spec, n) in [
            (&DC_LUMA, 12),
            (&DC_CHROMA, 12),
            (&AC_LUMA, 162),
            (&AC_CHROMA, 162),
        ] {
            let total: usize = spec.bits.iter().map(|&b| usize::from(b)).sum();
            assert_eq!(total, n);
            assert_eq!(spec.values.len(), n);
        }
    }

    #[test]
    fn quality_scaling_follows_libjpeg() {
        // Quality 50 is the standard's tables; 95 is a factor of 10 %; 100 is all ones.
        assert_eq!(quant_tables(50)[0], LUMA_QUANT);
        let q95 = quant_tables(95);
        assert_eq!(&q95[0][..8], &[2, 1, 1, 2, 2, 4, 5, 6]);
        assert_eq!(q95[1][63], 10);
        assert!(quant_tables(100).iter().flatten().all(|&v| v == 1));
        // Below 50 the factor is 5000/q percent, clamped to 255 at quality 1.
        assert_eq!(quant_tables(10)[0][0], 80);
        assert_eq!(quant_tables(1)[1][63], 255);
    }
}

//! coldforge's own baseline JPEG encoder, the default build's (crates only, nothing to install): 4:2:0,
//! libjpeg's accurate integer DCT, the standard's example tables scaled by the IJG quality, so that for
//! the same RGB image and quality it writes the bytes libjpeg-turbo writes through Pillow (a test
//! compares them). Its vector paths compute the portable path's integers, so the bytes do not depend on
//! the CPU (`COLDFORGE_PORTABLE=1` forces the portable path; a test compares them too).
//!
//! Its decoder ([`decode_rgb`]) is libjpeg-turbo's in the same way: the pixels libjpeg-turbo gives at
//! its defaults (PIL's, OpenCV's, torchvision's) for the same bytes.

mod decode;
mod entropy;
mod fdct;
mod planes;
mod tables;

use crate::{Error, Result};
use entropy::{AcCodes, BitWriter, HuffmanCodes};
use fdct::{Block, Quantizer};
use std::sync::OnceLock;
use tables::{HuffmanSpec, ZIGZAG};

pub use decode::{Decoded, Failure, decode_rgb};

/// What [`crate::image_io::jpeg_encoder_name`] records for this encoder: its name, the version of the
/// format it writes (bump it whenever any byte it writes changes), its chroma layout.
pub const NAME: &str = "coldforge-jpeg 1 (libjpeg islow, standard tables), 4:2:0";

/// The standard Huffman tables as codes: DC luma, AC luma, DC chroma, AC chroma.
fn huffman() -> &'static (HuffmanCodes, AcCodes, HuffmanCodes, AcCodes) {
    static CODES: OnceLock<(HuffmanCodes, AcCodes, HuffmanCodes, AcCodes)> = OnceLock::new();
    CODES.get_or_init(|| {
        (
            HuffmanCodes::new(&tables::DC_LUMA),
            AcCodes::new(&tables::AC_LUMA),
            HuffmanCodes::new(&tables::DC_CHROMA),
            AcCodes::new(&tables::AC_CHROMA),
        )
    })
}

/// Encodes `rgb` (`width`×`height` pixels, 3 bytes each, rows packed) as a baseline JFIF JPEG at
/// `quality` (1–100; values outside are clamped, as libjpeg does).
///
/// # Errors
/// A side of zero or over 65,535 pixels, or a buffer of another length.
pub fn encode_rgb(rgb: &[u8], width: usize, height: usize, quality: u8) -> Result<Vec<u8>> {
    encode_rgb_rolled(rgb, width, height, quality, 0)
}

/// [`encode_rgb`] of `rgb` turned by `roll` columns (`numpy.roll(image, roll, axis=1)`: column x of
/// the encoded image is column (x − roll) mod width of `rgb`), without making the turned copy: the
/// bytes of `encode_rgb(turned)`.
///
/// # Errors
/// As [`encode_rgb`], and a `roll` of the width or more.
pub fn encode_rgb_rolled(
    rgb: &[u8],
    width: usize,
    height: usize,
    quality: u8,
    roll: usize,
) -> Result<Vec<u8>> {
    if width == 0 || height == 0 || width > 65_535 || height > 65_535 {
        return Err(Error::invalid(format!(
            "cannot encode a {width}×{height} image as JPEG: each side must be 1 to 65535 pixels"
        )));
    }
    if rgb.len() != width * height * 3 {
        return Err(Error::invalid(format!(
            "JPEG encoding: {} bytes given for a {width}×{height} RGB image ({} expected)",
            rgb.len(),
            width * height * 3
        )));
    }
    if roll >= width {
        return Err(Error::invalid(format!(
            "JPEG encoding: a turn of {roll} columns on a {width}-column image (at most {})",
            width - 1
        )));
    }
    #[cfg(target_arch = "x86_64")]
    let vector = crate::simd::avx2_bmi2();
    #[cfg(not(target_arch = "x86_64"))]
    let vector = false;
    Ok(encode(rgb, width, height, quality, roll, vector))
}

/// The whole file, through the vector path (`vector`: the caller checked that the CPU has AVX2, BMI1,
/// BMI2 and LZCNT) or the portable one. The sizes are checked by [`encode_rgb`].
fn encode(
    rgb: &[u8],
    width: usize,
    height: usize,
    quality: u8,
    roll: usize,
    vector: bool,
) -> Vec<u8> {
    let Tables { steps, quant } = Tables::of(quality);
    let mut out = Vec::with_capacity(width * height / 2 + 1024);
    write_headers(&mut out, width as u16, height as u16, steps);
    #[cfg(target_arch = "x86_64")]
    if vector {
        // SAFETY: the caller checked the CPU's extensions.
        unsafe { planes_and_scan_avx2(&mut out, (rgb, roll), width, height, quant) };
    } else {
        planes_and_scan(&mut out, (rgb, roll), width, height, quant, false);
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = vector;
        planes_and_scan(&mut out, (rgb, roll), width, height, quant, false);
    }
    out.extend_from_slice(&[0xFF, 0xD9]);
    out
}

/// A quality's quantization tables (luma, chroma; natural order) and their quantizers.
struct Tables {
    steps: [[u16; 64]; 2],
    quant: [Quantizer; 2],
}

impl Tables {
    /// The tables of `quality` (clamped to 1–100 as [`tables::quant_tables`] does), made the first time a
    /// quality is asked for and kept: making the quantizers took 0.65 % of a shard sample's time.
    fn of(quality: u8) -> &'static Tables {
        static MADE: [std::sync::OnceLock<Tables>; 101] =
            [const { std::sync::OnceLock::new() }; 101];
        let quality = quality.clamp(1, 100);
        MADE[usize::from(quality)].get_or_init(|| {
            let steps = tables::quant_tables(quality);
            let quant = [Quantizer::new(&steps[0]), Quantizer::new(&steps[1])];
            Tables { steps, quant }
        })
    }
}

/// [`planes_and_scan`] compiled for AVX2 and the bit-manipulation extensions beside it (the same
/// integer operations, chosen by the compiler from more instructions), with the DCT's AVX2 path.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,bmi1,bmi2,lzcnt")]
fn planes_and_scan_avx2(
    out: &mut Vec<u8>,
    rgb: (&[u8], usize),
    width: usize,
    height: usize,
    quant: &[Quantizer; 2],
) {
    planes_and_scan(out, rgb, width, height, quant, true);
}

/// The planes of `rgb` turned by `roll` columns, then the entropy-coded segment into `out`.
#[inline(always)]
fn planes_and_scan(
    out: &mut Vec<u8>,
    (rgb, roll): (&[u8], usize),
    width: usize,
    height: usize,
    quant: &[Quantizer; 2],
    avx2: bool,
) {
    thread_local! {
        // The planes' buffers, reused image after image.
        static PLANES: std::cell::RefCell<planes::Planes> = std::cell::RefCell::default();
    }
    // Taken out and put back rather than used in a closure: a closure would not be compiled with
    // the caller's target features.
    let mut planes = PLANES.take();
    planes.fill(rgb, roll, width, height, avx2);
    scan(out, &planes, width, height, quant, avx2);
    PLANES.set(planes);
}

/// SOI, JFIF APP0, the two DQTs, SOF0, the four DHTs and SOS, in libjpeg's order.
fn write_headers(out: &mut Vec<u8>, width: u16, height: u16, steps: &[[u16; 64]; 2]) {
    out.extend_from_slice(&[0xFF, 0xD8]);
    // JFIF 1.01, no density unit, 1:1, no thumbnail.
    out.extend_from_slice(&[
        0xFF, 0xE0, 0, 16, b'J', b'F', b'I', b'F', 0, 1, 1, 0, 0, 1, 0, 1, 0, 0,
    ]);
    for (id, table) in steps.iter().enumerate() {
        out.extend_from_slice(&[0xFF, 0xDB, 0, 67, id as u8]);
        out.extend(ZIGZAG.iter().map(|&n| table[n] as u8));
    }
    let [wh, wl] = width.to_be_bytes();
    let [hh, hl] = height.to_be_bytes();
    out.extend_from_slice(&[0xFF, 0xC0, 0, 17, 8, hh, hl, wh, wl, 3]);
    out.extend_from_slice(&[1, 0x22, 0, 2, 0x11, 1, 3, 0x11, 1]);
    let dht = |out: &mut Vec<u8>, class_id: u8, spec: &HuffmanSpec| {
        let len = 2 + 1 + 16 + spec.values.len();
        out.extend_from_slice(&[0xFF, 0xC4, (len >> 8) as u8, len as u8, class_id]);
        out.extend_from_slice(&spec.bits);
        out.extend_from_slice(spec.values);
    };
    dht(out, 0x00, &tables::DC_LUMA);
    dht(out, 0x10, &tables::AC_LUMA);
    dht(out, 0x01, &tables::DC_CHROMA);
    dht(out, 0x11, &tables::AC_CHROMA);
    out.extend_from_slice(&[0xFF, 0xDA, 0, 12, 3, 1, 0x00, 2, 0x11, 3, 0x11, 0, 63, 0]);
}

/// The entropy-coded segment: MCUs of four Y blocks then one Cb and one Cr, left to right, top to
/// bottom. A Y block wholly outside the image (the width or height in blocks is odd) is libjpeg's
/// dummy block: all zero but for the DC, which repeats the block before it in the MCU.
#[inline(always)]
fn scan(
    out: &mut Vec<u8>,
    p: &planes::Planes,
    width: usize,
    height: usize,
    quant: &[Quantizer; 2],
    avx2: bool,
) {
    let (dc_y, ac_y, dc_c, ac_c) = huffman();
    let (y_blocks_x, y_blocks_y) = (width.div_ceil(8), height.div_ceil(8));
    let (mcus_x, mcus_y) = (width.div_ceil(16), height.div_ceil(16));
    let c_stride = p.y_stride / 2;
    let mut w = BitWriter::new(out);
    let mut last = [0i32; 3];
    let mut y = [Block::default(); 4];
    let mut c = [Block::default(); 2];
    for my in 0..mcus_y {
        for mx in 0..mcus_x {
            // Both blocks of each row of the MCU, a pair at a time (a block outside the image is
            // transformed from its padding, then replaced below).
            let y_rows = |i: usize| -> [&[u8; 8]; 8] {
                let at = (my * 2 + i / 2) * 8 * p.y_stride + (mx * 2 + i % 2) * 8;
                rows(&p.y, at, p.y_stride)
            };
            let [y0, y1, y2, y3] = &mut y;
            fdct::transform_pair(y_rows(0), y_rows(1), &quant[0], avx2, y0, y1);
            fdct::transform_pair(y_rows(2), y_rows(3), &quant[0], avx2, y2, y3);
            // Dummy blocks (libjpeg's order): a right one takes its left neighbour's DC; a bottom row
            // takes the DC of the row above's last block.
            let (right, bottom) = (mx * 2 + 1 >= y_blocks_x, my * 2 + 1 >= y_blocks_y);
            if right {
                dummy(&mut y, 1, 0);
            }
            if bottom {
                dummy(&mut y, 2, 1);
                dummy(&mut y, 3, 1);
            } else if right {
                dummy(&mut y, 3, 2);
            }
            for block in &y {
                w.block(block, &mut last[0], dc_y, ac_y, avx2);
            }
            let c_at = my * 8 * c_stride + mx * 8;
            let (cb_rows, cr_rows) = (rows(&p.cb, c_at, c_stride), rows(&p.cr, c_at, c_stride));
            let [cb, cr] = &mut c;
            fdct::transform_pair(cb_rows, cr_rows, &quant[1], avx2, cb, cr);
            w.block(cb, &mut last[1], dc_c, ac_c, avx2);
            w.block(cr, &mut last[2], dc_c, ac_c, avx2);
        }
    }
    w.finish();
}

/// The eight rows of the block at `at` of a plane `stride` bytes wide. (An array written out rather
/// than `array::from_fn`, which the compiler left as a call in the scan.)
#[inline(always)]
fn rows(plane: &[u8], at: usize, stride: usize) -> [&[u8; 8]; 8] {
    let block = &plane[at..at + 7 * stride + 8];
    let row = |k: usize| -> &[u8; 8] {
        block[k * stride..k * stride + 8]
            .try_into()
            .expect("eight bytes")
    };
    [
        row(0),
        row(1),
        row(2),
        row(3),
        row(4),
        row(5),
        row(6),
        row(7),
    ]
}

/// Makes `y[i]` a dummy block whose DC is `y[from]`'s.
#[inline(always)]
fn dummy(y: &mut [Block; 4], i: usize, from: usize) {
    y[i] = Block::dc_only(y[from].coef[0]);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise_image(w: usize, h: usize, seed: u64) -> Vec<u8> {
        let mut state = seed | 1;
        (0..w * h * 3)
            .map(|i| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                // Smooth areas and noisy ones, so long zero runs and large values both occur.
                if (i / 3 / w) % 16 < 8 {
                    (i % 251) as u8
                } else {
                    (state >> 32) as u8
                }
            })
            .collect()
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_vector_path_writes_the_portable_paths_bytes() {
        // The features the vector path is compiled with (`avx2,bmi1,bmi2,lzcnt`), all of them.
        if !(std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("bmi1")
            && std::arch::is_x86_feature_detected!("bmi2")
            && std::arch::is_x86_feature_detected!("lzcnt"))
        {
            return;
        }
        for (i, &(w, h)) in [
            (512, 128),
            (1, 1),
            (7, 3),
            (8, 8),
            (15, 17),
            (33, 2),
            (100, 37),
            (31, 64),
        ]
        .iter()
        .enumerate()
        {
            let rgb = noise_image(w, h, i as u64 + 3);
            for q in [1, 50, 95, 100] {
                assert_eq!(
                    encode(&rgb, w, h, q, 0, true),
                    encode(&rgb, w, h, q, 0, false),
                    "{w}×{h} q{q}"
                );
            }
        }
    }

    #[test]
    fn a_turned_encode_writes_the_bytes_of_the_turned_image() {
        for (i, &(w, h)) in [(512, 128), (1, 1), (7, 3), (33, 2), (100, 37)]
            .iter()
            .enumerate()
        {
            let rgb = noise_image(w, h, i as u64 + 11);
            for roll in [0, 1, w / 3, w / 2 + 1, w - 1] {
                let roll = roll.min(w - 1);
                // The turned copy, row by row: its first `roll` pixels are the row's last ones.
                let turned: Vec<u8> = rgb
                    .chunks_exact(w * 3)
                    .flat_map(|row| [&row[(w - roll) * 3..], &row[..(w - roll) * 3]].concat())
                    .collect();
                for vector in [false, true] {
                    #[cfg(target_arch = "x86_64")]
                    if vector && !crate::simd::avx2_bmi2() {
                        continue;
                    }
                    #[cfg(not(target_arch = "x86_64"))]
                    if vector {
                        continue;
                    }
                    assert_eq!(
                        encode(&rgb, w, h, 95, roll, vector),
                        encode(&turned, w, h, 95, 0, vector),
                        "{w}×{h} turned {roll}, vector {vector}"
                    );
                }
            }
        }
        let e = encode_rgb_rolled(&[0; 12], 2, 2, 95, 2)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("turn of 2 columns") && e.contains("at most 1"),
            "{e}"
        );
    }

    #[test]
    fn a_decoder_reads_back_the_image_within_the_qualitys_error() {
        let (w, h) = (64, 40);
        // A smooth image: q95 keeps it within a few levels everywhere.
        let rgb: Vec<u8> = (0..w * h)
            .flat_map(|i| {
                let (x, y) = (i % w, i / w);
                [(x * 4) as u8, (y * 6) as u8, ((x + y) * 2) as u8]
            })
            .collect();
        let jpeg = encode_rgb(&rgb, w, h, 95).unwrap();
        let back = image::load_from_memory_with_format(&jpeg, image::ImageFormat::Jpeg)
            .unwrap()
            .to_rgb8();
        assert_eq!(back.dimensions(), (w as u32, h as u32));
        let worst = back
            .as_raw()
            .iter()
            .zip(&rgb)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        assert!(worst <= 12, "largest error {worst}");
        let mse: f64 = back
            .as_raw()
            .iter()
            .zip(&rgb)
            .map(|(a, b)| f64::from(a.abs_diff(*b)).powi(2))
            .sum::<f64>()
            / rgb.len() as f64;
        assert!(
            10.0 * (255.0f64.powi(2) / mse).log10() > 40.0,
            "PSNR too low (MSE {mse})"
        );
    }

    #[test]
    fn bad_sizes_are_refused_naming_them() {
        let e = encode_rgb(&[], 0, 5, 95).unwrap_err().to_string();
        assert!(e.contains("0×5") && e.contains("1 to 65535"), "{e}");
        let e = encode_rgb(&[0; 10], 2, 2, 95).unwrap_err().to_string();
        assert!(e.contains("10 bytes") && e.contains("12 expected"), "{e}");
        let e = encode_rgb(&[], 70_000, 1, 95).unwrap_err().to_string();
        assert!(e.contains("70000×1"), "{e}");
    }
}

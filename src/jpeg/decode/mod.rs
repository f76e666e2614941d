//! coldforge's JPEG decoder, which gives libjpeg-turbo's pixels at its defaults (what PIL, OpenCV and
//! torchvision decode in deployment), so that a model sees in training what it sees when used: the
//! accurate integer IDCT, the triangle ("fancy") chroma upsampling and the YCbCr → RGB conversion of
//! libjpeg, integer for integer (tests compare with PIL on shard samples and with libjpeg-turbo
//! itself in the `turbojpeg` build).
//!
//! It reads what shards hold and what cameras write: sequential Huffman JPEG (baseline or extended),
//! 8-bit, grey or YCbCr in one interleaved scan, chroma at full resolution or halved across, down or
//! both. Any other kind (progressive, arithmetic-coded, 12-bit, CMYK, several scans) is
//! [`Failure::Unsupported`], for the caller to decode another way.

mod color;
mod huffman;
mod idct;

use super::tables::ZIGZAG;
use color::{Plane, Sampling};
use huffman::{Bits, Table};

/// Why bytes were not decoded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Failure {
    /// A valid kind of JPEG this decoder does not read (named in the message).
    Unsupported(String),
    /// Bytes that are not a whole, valid JPEG (the message says what is wrong).
    Damaged(String),
}

impl Failure {
    fn damaged(message: impl Into<String>) -> Failure {
        Failure::Damaged(message.into())
    }
    fn unsupported(message: impl Into<String>) -> Failure {
        Failure::Unsupported(message.into())
    }
}

/// A decoded image: `width` × `height` RGB pixels, 3 bytes each, rows packed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Decoded {
    /// Pixels a row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// The pixels.
    pub rgb: Vec<u8>,
}

/// Decodes a JPEG file's bytes to RGB (a grey image's value in all three channels), through AVX2
/// where the CPU has it (the same pixels: `COLDFORGE_PORTABLE=1` forces the portable path).
///
/// # Errors
/// [`Failure::Unsupported`] for a kind of JPEG this decoder does not read, [`Failure::Damaged`] for
/// bytes that are not a whole, valid JPEG.
pub fn decode_rgb(bytes: &[u8]) -> Result<Decoded, Failure> {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::avx2() {
        // SAFETY: the CPU has AVX2.
        return unsafe { decode_avx2(bytes) };
    }
    decode(bytes, false)
}

/// [`decode`] compiled for AVX2 (the same integer operations, chosen from more instructions), with the
/// IDCT's AVX2 path.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn decode_avx2(bytes: &[u8]) -> Result<Decoded, Failure> {
    decode(bytes, true)
}

/// One component of the frame.
#[derive(Clone, Copy)]
struct Component {
    id: u8,
    h: usize,
    v: usize,
    quant: usize,
}

/// The frame header: the image's size and its components.
struct Frame {
    width: usize,
    height: usize,
    components: Vec<Component>,
}

/// What the headers before the scan set up.
#[derive(Default)]
struct Headers {
    quant: [Option<[u16; 64]>; 4],
    dc: [Option<Table>; 4],
    ac: [Option<Table>; 4],
    restart_interval: usize,
    frame: Option<Frame>,
    adobe_transform: Option<u8>,
}

/// The bytes of a file, read front to back.
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn u8(&mut self) -> Result<u8, Failure> {
        let b = *self
            .bytes
            .get(self.pos)
            .ok_or_else(|| Failure::damaged("the file ends inside its headers"))?;
        self.pos += 1;
        Ok(b)
    }

    fn u16(&mut self) -> Result<u16, Failure> {
        Ok(u16::from(self.u8()?) << 8 | u16::from(self.u8()?))
    }

    /// A marker segment's contents (after its length).
    fn segment(&mut self) -> Result<&'a [u8], Failure> {
        let length = usize::from(self.u16()?);
        if length < 2 || self.pos + length - 2 > self.bytes.len() {
            return Err(Failure::damaged(
                "a marker segment runs past the end of the file",
            ));
        }
        let body = &self.bytes[self.pos..self.pos + length - 2];
        self.pos += length - 2;
        Ok(body)
    }

    /// The next marker's code, past any stray bytes and 0xFF fill before it (as libjpeg allows).
    fn marker(&mut self) -> Result<u8, Failure> {
        loop {
            if self.u8()? != 0xFF {
                continue;
            }
            let mut code = self.u8()?;
            while code == 0xFF {
                code = self.u8()?;
            }
            if code != 0 {
                return Ok(code);
            }
        }
    }
}

/// The whole decode, from the bytes to RGB.
#[inline(always)]
fn decode(bytes: &[u8], avx2: bool) -> Result<Decoded, Failure> {
    let mut reader = Reader { bytes, pos: 0 };
    if bytes.get(..2) != Some(&[0xFF, 0xD8]) {
        return Err(Failure::damaged(
            "not a JPEG file (no start-of-image marker)",
        ));
    }
    reader.pos = 2;
    let mut headers = Headers::default();
    loop {
        let code = reader.marker()?;
        match code {
            0xC0 | 0xC1 => headers.frame = Some(frame(reader.segment()?)?),
            0xC2 | 0xC6 | 0xCA | 0xCE => {
                return Err(Failure::unsupported("a progressive JPEG"));
            }
            0xC3 | 0xC5 | 0xC7 | 0xCB | 0xCD | 0xCF => {
                return Err(Failure::unsupported("a lossless or hierarchical JPEG"));
            }
            0xC9 | 0xCC => return Err(Failure::unsupported("an arithmetic-coded JPEG")),
            0xC4 => huffman_tables(reader.segment()?, &mut headers)?,
            0xDB => quant_tables(reader.segment()?, &mut headers)?,
            0xDD => {
                let body = reader.segment()?;
                let [hi, lo, ..] = *body else {
                    return Err(Failure::damaged("a restart-interval segment is too short"));
                };
                headers.restart_interval = usize::from(u16::from_be_bytes([hi, lo]));
            }
            0xEE => {
                let body = reader.segment()?;
                if body.len() >= 12 && body.starts_with(b"Adobe") {
                    headers.adobe_transform = Some(body[11]);
                }
            }
            0xDA => {
                let body = reader.segment()?;
                return scan(body, &bytes[reader.pos..], &headers, avx2);
            }
            0xD9 => return Err(Failure::damaged("the file ends before any image data")),
            0xD0..=0xD8 => {
                return Err(Failure::damaged(format!(
                    "a stray marker 0xFF{code:02X} in the headers"
                )));
            }
            // APPn, COM and any other segment: skipped.
            _ => {
                reader.segment()?;
            }
        }
    }
}

/// A SOF0/SOF1 segment.
fn frame(body: &[u8]) -> Result<Frame, Failure> {
    let [precision, h1, h0, w1, w0, count, ref rest @ ..] = *body else {
        return Err(Failure::damaged("a frame header is too short"));
    };
    if precision != 8 {
        return Err(Failure::unsupported(format!("a {precision}-bit JPEG")));
    }
    let (height, width) = (
        usize::from(u16::from_be_bytes([h1, h0])),
        usize::from(u16::from_be_bytes([w1, w0])),
    );
    if height == 0 {
        return Err(Failure::unsupported(
            "a JPEG whose height is given after its data (DNL)",
        ));
    }
    if width == 0 {
        return Err(Failure::damaged("a frame of width 0"));
    }
    if !matches!(count, 1 | 3) {
        return Err(Failure::unsupported(format!(
            "a JPEG of {count} components"
        )));
    }
    if rest.len() < 3 * usize::from(count) {
        return Err(Failure::damaged(
            "a frame header is too short for its components",
        ));
    }
    let components = rest
        .chunks_exact(3)
        .take(usize::from(count))
        .map(|c| {
            let (h, v) = (usize::from(c[1] >> 4), usize::from(c[1] & 15));
            if !(1..=4).contains(&h) || !(1..=4).contains(&v) || c[2] > 3 {
                return Err(Failure::damaged(
                    "a frame component's sampling or table is out of range",
                ));
            }
            Ok(Component {
                id: c[0],
                h,
                v,
                quant: usize::from(c[2]),
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Frame {
        width,
        height,
        components,
    })
}

/// A DQT segment's tables, kept in natural order.
fn quant_tables(mut body: &[u8], headers: &mut Headers) -> Result<(), Failure> {
    while let [pq_tq, ref rest @ ..] = *body {
        let (wide, id) = (pq_tq >> 4, usize::from(pq_tq & 15));
        let size = if wide == 0 { 64 } else { 128 };
        if wide > 1 || id > 3 || rest.len() < size {
            return Err(Failure::damaged("a quantization table is malformed"));
        }
        let mut table = [0u16; 64];
        for (i, &natural) in ZIGZAG.iter().enumerate() {
            table[natural] = if wide == 0 {
                u16::from(rest[i])
            } else {
                u16::from_be_bytes([rest[2 * i], rest[2 * i + 1]])
            };
        }
        headers.quant[id] = Some(table);
        body = &rest[size..];
    }
    Ok(())
}

/// A DHT segment's tables.
fn huffman_tables(mut body: &[u8], headers: &mut Headers) -> Result<(), Failure> {
    while let [tc_th, ref rest @ ..] = *body {
        let (class, id) = (tc_th >> 4, usize::from(tc_th & 15));
        if class > 1 || id > 3 || rest.len() < 16 {
            return Err(Failure::damaged("a Huffman table is malformed"));
        }
        let counts: [u8; 16] = rest[..16].try_into().unwrap();
        let total: usize = counts.iter().map(|&c| usize::from(c)).sum();
        if total > 256 || rest.len() < 16 + total {
            return Err(Failure::damaged("a Huffman table is malformed"));
        }
        let table = Table::new(&counts, &rest[16..16 + total], class == 0)?;
        if class == 0 {
            headers.dc[id] = Some(table);
        } else {
            headers.ac[id] = Some(table);
        }
        body = &rest[16 + total..];
    }
    Ok(())
}

/// A component as the scan decodes it: its tables, its plane and its DC predictor.
struct ScanComponent<'h> {
    h: usize,
    v: usize,
    steps: &'h [u16; 64],
    dc: &'h Table,
    ac: &'h Table,
    plane: Vec<u8>,
    stride: usize,
    /// Its samples across and down before padding (`⌈size · factor / largest factor⌉`).
    width: usize,
    height: usize,
    predictor: i32,
}

/// The scan whose header is `body` and whose entropy-coded data starts `data`, then the conversion.
#[inline(always)]
fn scan(body: &[u8], data: &[u8], headers: &Headers, avx2: bool) -> Result<Decoded, Failure> {
    let frame = headers
        .frame
        .as_ref()
        .ok_or_else(|| Failure::damaged("a scan before the frame header"))?;
    let count = usize::from(
        *body
            .first()
            .ok_or_else(|| Failure::damaged("an empty scan header"))?,
    );
    if count != frame.components.len() {
        return Err(Failure::unsupported(
            "a JPEG of several scans (one component each)",
        ));
    }
    if body.len() < 1 + 2 * count + 3 {
        return Err(Failure::damaged("a scan header is too short"));
    }
    if frame.components.len() == 3 && matches!(headers.adobe_transform, Some(t) if t != 1) {
        return Err(Failure::unsupported("an RGB-coded (Adobe) JPEG"));
    }
    let ids: Vec<u8> = frame.components.iter().map(|c| c.id).collect();
    if ids == b"RGB" && headers.adobe_transform.is_none() {
        return Err(Failure::unsupported("an RGB-coded JPEG"));
    }
    // A grey image's one block is its own MCU whatever its factors say.
    let single = count == 1;
    let h_max = if single {
        1
    } else {
        frame.components.iter().map(|c| c.h).max().unwrap()
    };
    let v_max = if single {
        1
    } else {
        frame.components.iter().map(|c| c.v).max().unwrap()
    };
    let (mcus_x, mcus_y) = (
        frame.width.div_ceil(8 * h_max),
        frame.height.div_ceil(8 * v_max),
    );
    let mut components = Vec::with_capacity(count);
    for (i, selector) in body[1..1 + 2 * count].chunks_exact(2).enumerate() {
        let component = frame.components[i];
        if selector[0] != component.id {
            return Err(Failure::unsupported(
                "a scan whose components are in another order",
            ));
        }
        let (h, v) = if single {
            (1, 1)
        } else {
            (component.h, component.v)
        };
        let missing = |what: &str| {
            Failure::damaged(format!(
                "a component uses a {what} table that is not defined"
            ))
        };
        let (dc_id, ac_id) = (usize::from(selector[1] >> 4), usize::from(selector[1] & 15));
        let steps = headers.quant[component.quant]
            .as_ref()
            .ok_or_else(|| missing("quantization"))?;
        let dc = headers
            .dc
            .get(dc_id)
            .and_then(Option::as_ref)
            .ok_or_else(|| missing("DC Huffman"))?;
        let ac = headers
            .ac
            .get(ac_id)
            .and_then(Option::as_ref)
            .ok_or_else(|| missing("AC Huffman"))?;
        let stride = mcus_x * h * 8;
        components.push(ScanComponent {
            h,
            v,
            steps,
            dc,
            ac,
            plane: vec![0; stride * mcus_y * v * 8],
            stride,
            width: (frame.width * h).div_ceil(h_max),
            height: (frame.height * v).div_ceil(v_max),
            predictor: 0,
        });
    }
    let sampling = chroma_sampling(&components)?;
    entropy_data(
        data,
        &mut components,
        (mcus_x, mcus_y),
        headers.restart_interval,
        avx2,
    )?;

    let (width, height) = (frame.width, frame.height);
    let mut rgb = vec![0u8; width * height * 3];
    if let [luma] = &components[..] {
        let luma = plane(luma);
        for (y, out) in rgb.chunks_exact_mut(width * 3).enumerate() {
            for (px, &g) in out.chunks_exact_mut(3).zip(&luma.data[y * luma.stride..]) {
                px.fill(g);
            }
        }
    } else {
        let chroma = [plane(&components[1]), plane(&components[2])];
        color::ycbcr_to_rgb(
            &plane(&components[0]),
            [&chroma[0], &chroma[1]],
            sampling,
            width,
            height,
            &mut rgb,
        );
    }
    Ok(Decoded { width, height, rgb })
}

/// A component's decoded plane.
fn plane<'a>(c: &'a ScanComponent) -> Plane<'a> {
    Plane {
        data: &c.plane,
        stride: c.stride,
        width: c.width,
        height: c.height,
    }
}

/// The chroma's sampling against luma, for the layouts read here: chroma at one block an MCU, luma at
/// 1 or 2 across and down.
fn chroma_sampling(components: &[ScanComponent]) -> Result<Sampling, Failure> {
    let [luma, cb, cr] = components else {
        return Ok(Sampling { h: 1, v: 1 });
    };
    if (cb.h, cb.v, cr.h, cr.v) != (1, 1, 1, 1) || luma.h > 2 || luma.v > 2 {
        return Err(Failure::unsupported(format!(
            "chroma sampled {}×{} / {}×{} / {}×{} (read here: 4:4:4, 4:2:2, 4:4:0, 4:2:0)",
            luma.h, luma.v, cb.h, cb.v, cr.h, cr.v
        )));
    }
    Ok(Sampling {
        h: luma.h,
        v: luma.v,
    })
}

/// The entropy-coded segment: every MCU's blocks decoded and transformed into the planes.
#[inline(always)]
fn entropy_data(
    data: &[u8],
    components: &mut [ScanComponent],
    (mcus_x, mcus_y): (usize, usize),
    restart_interval: usize,
    avx2: bool,
) -> Result<(), Failure> {
    let mut bits = Bits::new(data);
    let mut coef = [0i16; 64];
    let mut next_restart = 0u8;
    for mcu in 0..mcus_x * mcus_y {
        if restart_interval > 0 && mcu > 0 && mcu % restart_interval == 0 {
            if bits.overran() {
                return Err(truncated());
            }
            bits.restart(next_restart)?;
            next_restart = (next_restart + 1) % 8;
            for c in components.iter_mut() {
                c.predictor = 0;
            }
        }
        let (mx, my) = (mcu % mcus_x, mcu / mcus_x);
        for c in components.iter_mut() {
            for by in 0..c.v {
                for bx in 0..c.h {
                    coef.fill(0);
                    let any_ac = bits.block(&mut coef, &mut c.predictor, c.dc, c.ac)?;
                    let (x, y) = ((mx * c.h + bx) * 8, (my * c.v + by) * 8);
                    let out = &mut c.plane[y * c.stride + x..];
                    if any_ac {
                        idct::block(&coef, c.steps, out, c.stride, avx2);
                    } else {
                        idct::dc_only(coef[0], c.steps[0], out, c.stride);
                    }
                }
            }
        }
    }
    if bits.overran() {
        return Err(truncated());
    }
    Ok(())
}

fn truncated() -> Failure {
    Failure::damaged("the image data ends before its last block (a truncated file)")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A test image with edges, gradients and noise, `w` × `h`.
    fn picture(w: usize, h: usize, seed: u64) -> Vec<u8> {
        let mut state = seed | 1;
        let mut rgb = Vec::with_capacity(w * h * 3);
        for y in 0..h {
            for x in 0..w {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let noise = (state % 24) as usize;
                let edge = if (x / 7 + y / 5) % 2 == 0 { 60 } else { 0 };
                rgb.push(((x * 255 / w.max(1)) / 2 + edge + noise).min(255) as u8);
                rgb.push(((y * 255 / h.max(1)) / 2 + noise * 2).min(255) as u8);
                rgb.push((((x + y) * 3) % 200 + noise) as u8);
            }
        }
        rgb
    }

    #[test]
    fn files_decode_as_another_decoder_reads_them_within_its_rounding() {
        // zune-jpeg (through the image crate) rounds its IDCT and upsampling otherwise, by a few levels
        // (and upsamples chroma rows of two samples or fewer otherwise: the PIL test covers those).
        for (w, h) in [(9, 17), (16, 16), (33, 7), (128, 64)] {
            let rgb = picture(w, h, (w * h) as u64);
            for quality in [50, 95] {
                let jpeg = crate::jpeg::encode_rgb(&rgb, w, h, quality).unwrap();
                let ours = decode_rgb(&jpeg).unwrap();
                assert_eq!((ours.width, ours.height), (w, h));
                let other = image::load_from_memory_with_format(&jpeg, image::ImageFormat::Jpeg)
                    .unwrap()
                    .to_rgb8();
                let diffs: Vec<i32> = ours
                    .rgb
                    .iter()
                    .zip(other.as_raw())
                    .map(|(&a, &b)| (i32::from(a) - i32::from(b)).abs())
                    .collect();
                let mean = diffs.iter().sum::<i32>() as f64 / diffs.len() as f64;
                let max = diffs.iter().max().unwrap();
                assert!(
                    mean < 0.5 && *max <= 4,
                    "{w}×{h} at {quality}: mean {mean}, max {max}"
                );
            }
        }
    }

    #[test]
    fn the_avx2_path_gives_the_portable_pixels() {
        let rgb = picture(77, 45, 3);
        let jpeg = crate::jpeg::encode_rgb(&rgb, 77, 45, 90).unwrap();
        let portable = decode(&jpeg, false).unwrap();
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: checked just above.
            assert_eq!(unsafe { decode_avx2(&jpeg) }.unwrap(), portable);
        }
        assert_eq!(decode_rgb(&jpeg).unwrap(), portable);
    }

    #[test]
    fn a_truncated_file_is_damaged_not_padded() {
        let rgb = picture(64, 32, 5);
        let jpeg = crate::jpeg::encode_rgb(&rgb, 64, 32, 95).unwrap();
        for cut in [3, 40, jpeg.len() / 2, jpeg.len() - 200] {
            assert!(
                matches!(decode_rgb(&jpeg[..cut]), Err(Failure::Damaged(_))),
                "cut at {cut}"
            );
        }
        assert!(matches!(decode_rgb(b"GIF89a"), Err(Failure::Damaged(_))));
    }

    #[test]
    fn other_kinds_are_unsupported_not_misread() {
        let rgb = picture(16, 16, 7);
        let mut jpeg = crate::jpeg::encode_rgb(&rgb, 16, 16, 95).unwrap();
        let sof = jpeg.windows(2).position(|w| w == [0xFF, 0xC0]).unwrap();
        jpeg[sof + 1] = 0xC2;
        assert!(matches!(decode_rgb(&jpeg), Err(Failure::Unsupported(_))));
    }

    /// libjpeg-turbo's own decode (the system library) of its own files in every layout read here,
    /// and of coldforge's: the same pixels.
    #[test]
    #[cfg(feature = "turbojpeg")]
    fn the_pixels_are_libjpeg_turbos() {
        use turbojpeg::{Image, PixelFormat, Subsamp};
        let layouts = [
            Subsamp::None,
            Subsamp::Sub2x1,
            Subsamp::Sub1x2,
            Subsamp::Sub2x2,
            Subsamp::Gray,
        ];
        let mut checked = 0;
        for (i, (w, h)) in [
            (1, 1),
            (2, 5),
            (3, 3),
            (8, 8),
            (17, 9),
            (64, 48),
            (128, 512),
            (301, 7),
        ]
        .into_iter()
        .enumerate()
        {
            let rgb = picture(w, h, 11 + i as u64);
            let source = Image {
                pixels: &rgb[..],
                width: w,
                pitch: w * 3,
                height: h,
                format: PixelFormat::RGB,
            };
            let mut files = vec![crate::jpeg::encode_rgb(&rgb, w, h, 90).unwrap()];
            for layout in layouts {
                for quality in [30, 75, 98] {
                    files.push(
                        turbojpeg::compress(source, quality, layout)
                            .unwrap()
                            .to_vec(),
                    );
                }
            }
            for jpeg in files {
                let theirs = turbojpeg::decompress(&jpeg, PixelFormat::RGB).unwrap();
                let ours = decode_rgb(&jpeg).unwrap();
                assert_eq!((ours.width, ours.height), (w, h));
                assert!(
                    ours.rgb == theirs.pixels,
                    "{w}×{h}: pixels differ from libjpeg-turbo's"
                );
                checked += 1;
            }
        }
        assert_eq!(checked, 8 * 16);
    }
}

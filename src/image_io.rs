//! Reading, encoding and saving images: every JPEG coldforge reads is decoded here and every one it
//! writes is encoded here; and the column turn of a panorama (`roll`) that the encoders and the rotate
//! effect share.

use crate::{Error, Result};
use image::RgbImage;
use std::path::Path;

/// Decodes a JPEG's bytes to RGB with libjpeg-turbo's pixels ([`crate::jpeg::decode_rgb`]: what PIL,
/// OpenCV and torchvision give for the same bytes). The kinds that decoder does not read (progressive,
/// arithmetic-coded, CMYK, 12-bit) go through the image crate, whose pixels may differ from
/// libjpeg-turbo's by a few levels; no shard sample is of those kinds.
///
/// # Errors
/// Bytes that are not a whole, valid JPEG, with what is wrong.
pub fn decode_jpeg(bytes: &[u8]) -> std::result::Result<RgbImage, crate::error::Reason> {
    match crate::jpeg::decode_rgb(bytes) {
        Ok(d) => Ok(RgbImage::from_raw(d.width as u32, d.height as u32, d.rgb)
            .expect("the decoder gives width × height × 3 bytes")),
        Err(crate::jpeg::Failure::Damaged(reason)) => Err(reason.into()),
        Err(crate::jpeg::Failure::Unsupported(_)) => {
            image::load_from_memory_with_format(bytes, image::ImageFormat::Jpeg)
                .map(|i| i.to_rgb8())
                .map_err(|e| e.to_string().into())
        }
    }
}

/// Reads an image file as RGB, its format told by its contents: JPEG through [`decode_jpeg`], the
/// others (PNG, …) through the image crate.
///
/// # Errors
/// A file that cannot be read or decoded, with the reason (the caller names the file).
pub fn open_rgb(path: &Path) -> std::result::Result<RgbImage, crate::error::Reason> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read: {e}"))?;
    decode_image(&bytes)
}

/// Decodes an image file's bytes as RGB, as [`open_rgb`] does.
///
/// # Errors
/// Bytes that do not decode, with the reason.
pub fn decode_image(bytes: &[u8]) -> std::result::Result<RgbImage, crate::error::Reason> {
    let decoded = if bytes.starts_with(&[0xFF, 0xD8]) {
        decode_jpeg(bytes)
    } else {
        image::load_from_memory(bytes)
            .map(|i| i.to_rgb8())
            .map_err(|e| e.to_string().into())
    };
    decoded.map_err(|e| format!("cannot decode: {e}").into())
}

/// Encodes an RGB image as a baseline JPEG (4:2:0, like COLD's camera) with the jpeg-encoder crate,
/// whatever the build's features: the synthetic building's frames are the same bytes on every build, and
/// the same bytes as before shards got their own encoder ([`crate::jpeg`]), so every figure recorded on
/// the synthetic building still reproduces.
///
/// # Errors
/// If the encoder fails (it does not on valid dimensions).
pub fn encode_jpeg_portable(img: &RgbImage, quality: u8) -> Result<Vec<u8>> {
    let mut buf = Vec::with_capacity(64 * 1024);
    let mut enc = jpeg_encoder::Encoder::new(&mut buf, quality);
    enc.set_sampling_factor(jpeg_encoder::SamplingFactor::F_2_2);
    let (w, h) = img.dimensions();
    let (w, h) = (u16::try_from(w), u16::try_from(h));
    let (Ok(w), Ok(h)) = (w, h) else {
        return Err(Error::invalid(
            "image too large for JPEG (over 65535 pixels a side)",
        ));
    };
    enc.encode(img.as_raw(), w, h, jpeg_encoder::ColorType::Rgb)
        .map_err(|e| Error::invalid(format!("JPEG encoding failed: {e}")))?;
    Ok(buf)
}

/// The JPEG encoder of [`encode_jpeg`] in this build, with the version that decides its bytes;
/// recorded in every dataset (another encoder, or another version of one, writes other bytes).
#[cfg(not(feature = "turbojpeg"))]
pub fn jpeg_encoder_name() -> &'static str {
    crate::jpeg::NAME
}

/// The JPEG encoder of [`encode_jpeg`] in this build, with the exact versions that decide its bytes;
/// recorded in every dataset (another encoder, or another version of one, writes other bytes). The
/// system library's version is the one the build found (build.rs, `pkg-config --modversion
/// libturbojpeg`); the crate version is Cargo.lock's (a test checks that they agree).
#[cfg(feature = "turbojpeg")]
pub fn jpeg_encoder_name() -> &'static str {
    concat!(
        "libjpeg-turbo ",
        env!("COLDFORGE_LIBJPEG_TURBO_VERSION"),
        " (turbojpeg 0.5.4), 4:2:0"
    )
}

/// Encodes a baseline JPEG (4:2:0) with the build's fastest encoder: libjpeg-turbo with the `turbojpeg`
/// feature, else coldforge's own ([`crate::jpeg`]).
///
/// # Errors
/// An image over 65,535 pixels a side.
#[cfg(not(feature = "turbojpeg"))]
pub fn encode_jpeg(img: &RgbImage, quality: u8) -> Result<Vec<u8>> {
    let (w, h) = img.dimensions();
    crate::jpeg::encode_rgb(img.as_raw(), w as usize, h as usize, quality)
}

/// [`encode_jpeg`] of `img` turned by `roll` columns (`numpy.roll(img, roll, axis=1)`, `roll` below
/// the width): coldforge's encoder reads the columns in their new order, so no turned copy is made.
///
/// # Errors
/// As [`encode_jpeg`].
#[cfg(not(feature = "turbojpeg"))]
pub fn encode_jpeg_rolled(img: &RgbImage, roll: u32, quality: u8) -> Result<Vec<u8>> {
    let (w, h) = img.dimensions();
    crate::jpeg::encode_rgb_rolled(img.as_raw(), w as usize, h as usize, quality, roll as usize)
}

/// [`encode_jpeg`] of `img` turned by `roll` columns (`numpy.roll(img, roll, axis=1)`): the turned
/// copy, encoded.
///
/// # Errors
/// As [`encode_jpeg`].
#[cfg(feature = "turbojpeg")]
pub fn encode_jpeg_rolled(img: &RgbImage, roll: u32, quality: u8) -> Result<Vec<u8>> {
    encode_jpeg(&rolled(img, roll), quality)
}

/// Encodes a baseline JPEG (4:2:0) with the build's fastest encoder: libjpeg-turbo with the `turbojpeg`
/// feature, else the portable one.
///
/// # Errors
/// An encoder failure.
#[cfg(feature = "turbojpeg")]
pub fn encode_jpeg(img: &RgbImage, quality: u8) -> Result<Vec<u8>> {
    use std::cell::RefCell;
    thread_local! {
        // One compressor per thread: creating one per image costs more than some encodes.
        static COMPRESSOR: RefCell<Option<turbojpeg::Compressor>> = const { RefCell::new(None) };
    }
    let err = |e: turbojpeg::Error| Error::invalid(format!("libjpeg-turbo: {e}"));
    COMPRESSOR.with(|cell| {
        let mut slot = cell.borrow_mut();
        if slot.is_none() {
            *slot = Some(turbojpeg::Compressor::new().map_err(err)?);
        }
        let c = slot.as_mut().expect("set just above");
        c.set_quality(i32::from(quality));
        c.set_subsamp(turbojpeg::Subsamp::Sub2x2);
        let (w, h) = (img.width() as usize, img.height() as usize);
        let image = turbojpeg::Image {
            pixels: img.as_raw().as_slice(),
            width: w,
            pitch: w * 3,
            height: h,
            format: turbojpeg::PixelFormat::RGB,
        };
        c.compress_to_vec(image).map_err(err)
    })
}

/// Saves `img` as PNG or JPEG (quality 95) by `path`'s extension (`.png`, `.jpg`, `.jpeg`), atomically
/// (`files::write_atomic`): every picture coldforge writes goes through here.
///
/// # Errors
/// Another extension, an encoder failure, or a write failure.
pub fn save_by_extension(img: &RgbImage, path: &Path) -> Result<()> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    let mut bytes = std::io::Cursor::new(Vec::new());
    let encoded = match ext.as_str() {
        "png" => img.write_to(&mut bytes, image::ImageFormat::Png),
        "jpg" | "jpeg" => img.write_with_encoder(
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, 95),
        ),
        _ => {
            return Err(Error::invalid(format!(
                "{}: give the output a .png, .jpg or .jpeg extension",
                path.display()
            )));
        }
    };
    encoded.map_err(|e| Error::image(path, format!("cannot encode: {e}")))?;
    crate::files::write_atomic(path, bytes.get_ref())
}

/// Turns by `columns` (below the width): `out(x, y) = I((x − columns) mod W, y)`.
#[must_use = "the function does not modify the original image"]
pub fn roll(image: &RgbImage, columns: u32) -> RgbImage {
    let row = image.width() as usize * 3;
    let shift = columns as usize * 3;
    let mut out = Vec::with_capacity(image.as_raw().len());
    // Each row: its last `shift` bytes move to the front (two copies per row, nothing zeroed first).
    for src in image.as_raw().chunks_exact(row) {
        out.extend_from_slice(&src[row - shift..]);
        out.extend_from_slice(&src[..row - shift]);
    }
    RgbImage::from_raw(image.width(), image.height(), out).expect("same size")
}

/// [`roll`], or `image` itself when `columns` is zero (for an encoder given an image and a turn).
pub fn rolled(image: &RgbImage, columns: u32) -> std::borrow::Cow<'_, RgbImage> {
    if columns == 0 {
        std::borrow::Cow::Borrowed(image)
    } else {
        std::borrow::Cow::Owned(roll(image, columns))
    }
}

/// The version of crate `name` in the workspace's Cargo.lock (for tests that check a recorded version).
#[cfg(test)]
pub(crate) fn locked_version(name: &str) -> String {
    let lock = include_str!("../Cargo.lock");
    let at = lock
        .find(&format!("name = \"{name}\"\nversion = \""))
        .unwrap_or_else(|| panic!("{name} is not in Cargo.lock"));
    let rest = &lock[at..];
    let v = &rest[rest.find("version = \"").unwrap() + 11..];
    v[..v.find('"').unwrap()].to_string()
}

#[cfg(test)]
mod tests {
    use super::locked_version as locked;

    #[test]
    fn the_recorded_encoder_versions_are_the_locked_ones() {
        let name = super::jpeg_encoder_name();
        if cfg!(feature = "turbojpeg") {
            assert!(
                name.contains(&format!("(turbojpeg {})", locked("turbojpeg"))),
                "{name}"
            );
        } else {
            assert_eq!(name, crate::jpeg::NAME);
        }
    }
}

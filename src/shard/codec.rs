//! The sample image codecs: JPEG (coldforge's encoder, or libjpeg-turbo with the `turbojpeg` feature),
//! PNG and uint8 NumPy arrays.

use super::*;
use crate::{Error, Result};

/// How sample images are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Codec {
    /// Baseline JPEG (4:2:0) at the index's quality.
    Jpg,
    /// PNG (fast compression).
    Png,
    /// NumPy `.npy`: raw uint8 H × W × 3 (compressed by the shard's zstd).
    Npy,
}

impl Codec {
    /// The member extension.
    pub fn ext(self) -> &'static str {
        match self {
            Codec::Jpg => "jpg",
            Codec::Png => "png",
            Codec::Npy => "npy",
        }
    }

    /// Encodes an image.
    ///
    /// # Errors
    /// An encoder failure.
    pub fn encode(self, img: &image::RgbImage, quality: u8) -> Result<Vec<u8>> {
        match self {
            Codec::Jpg => crate::image_io::encode_jpeg(img, quality),
            Codec::Png => {
                let mut out = Vec::with_capacity(img.as_raw().len() / 2);
                image::codecs::png::PngEncoder::new_with_quality(
                    &mut out,
                    image::codecs::png::CompressionType::Fast,
                    image::codecs::png::FilterType::Adaptive,
                )
                .write_image(
                    img.as_raw(),
                    img.width(),
                    img.height(),
                    image::ExtendedColorType::Rgb8,
                )
                .map_err(|e| Error::invalid(format!("PNG encoding failed: {e}")))?;
                Ok(out)
            }
            Codec::Npy => Ok(npy(img)),
        }
    }

    /// [`Codec::encode`] of `img` turned by `roll` columns (`numpy.roll(img, roll, axis=1)`, `roll`
    /// below the width): the same bytes, and for JPEG in the default build no turned copy.
    ///
    /// # Errors
    /// As [`Codec::encode`].
    pub fn encode_rolled(self, img: &image::RgbImage, roll: u32, quality: u8) -> Result<Vec<u8>> {
        match self {
            Codec::Jpg => crate::image_io::encode_jpeg_rolled(img, roll, quality),
            _ => self.encode(&crate::augment::geometric::rolled(img, roll), quality),
        }
    }

    /// Decodes an image of this codec.
    ///
    /// # Errors
    /// Bytes that are not a valid image of the codec.
    pub fn decode(
        self,
        bytes: &[u8],
    ) -> std::result::Result<image::RgbImage, crate::error::Reason> {
        match self {
            Codec::Jpg => crate::image_io::decode_jpeg(bytes),
            Codec::Png => image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
                .map(|i| i.to_rgb8())
                .map_err(|e| e.to_string().into()),
            Codec::Npy => from_npy(bytes),
        }
    }
}

/// A `.npy` (format 1.0) of an RGB image: uint8, shape (H, W, 3), C order.
pub fn npy(img: &image::RgbImage) -> Vec<u8> {
    let mut header = format!(
        "{{'descr': '|u1', 'fortran_order': False, 'shape': ({}, {}, 3), }}",
        img.height(),
        img.width()
    );
    // Pad with spaces so that magic + length + header + newline is a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + img.as_raw().len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(img.as_raw());
    out
}

pub(super) fn from_npy(bytes: &[u8]) -> std::result::Result<image::RgbImage, crate::error::Reason> {
    if bytes.len() < 10 || &bytes[..8] != b"\x93NUMPY\x01\x00" {
        return Err("not a .npy 1.0 file".into());
    }
    let hlen = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
    let header = std::str::from_utf8(bytes.get(10..10 + hlen).ok_or("truncated .npy header")?)
        .map_err(|_| "bad .npy header")?;
    let shape = header
        .split("'shape': (")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .ok_or("no shape in the .npy header")?;
    let dims: Vec<u32> = shape
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().parse().map_err(|_| "bad shape"))
        .collect::<std::result::Result<_, _>>()?;
    let [h, w, 3] = dims[..] else {
        return Err(format!("shape ({shape}) is not (H, W, 3)").into());
    };
    if !header.contains("'|u1'") {
        return Err("dtype is not uint8".into());
    }
    let data = &bytes[10 + hlen..];
    image::RgbImage::from_raw(w, h, data.to_vec())
        .ok_or_else(|| format!("{} data bytes for shape ({h}, {w}, 3)", data.len()).into())
}

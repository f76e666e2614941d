//! coldforge's JPEG encoder against libjpeg-turbo (through Pillow, tests/jpeg_pillow.py): the same RGB
//! image and quality must give the same file, byte for byte, at every size (odd widths and heights make
//! libjpeg's edge padding and dummy blocks) and quality.

use crate::util::*;
use std::path::Path;

/// A deterministic test picture: gradients, hard edges and noise, so every coefficient range occurs.
fn picture(w: usize, h: usize, seed: u64) -> Vec<u8> {
    let mut state = seed | 1;
    let mut noise = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as u8
    };
    let mut rgb = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            let edge = if (x / 5 + y / 3) % 2 == 0 { 200 } else { 30 };
            let n = noise();
            rgb.push(((x * 255) / w.max(1)) as u8 ^ (n & 0x0F));
            rgb.push(if x < w / 3 { edge } else { n });
            rgb.push(((y * 255) / h.max(1)) as u8);
        }
    }
    rgb
}

#[test]
fn the_encoder_writes_libjpeg_turbos_bytes_at_every_size_and_quality() {
    let Some(python) = python() else { return };
    let wd = Workdir::new();
    let cases: Vec<(usize, usize, u8)> = vec![
        (512, 128, 95),
        (1, 1, 95),
        (3, 5, 95),
        (17, 9, 95),
        (33, 31, 90),
        (24, 40, 75),
        (250, 13, 50),
        (64, 48, 100),
        (31, 17, 10),
        (9, 23, 1),
    ];
    let mut ours = Vec::new();
    for (i, &(w, h, q)) in cases.iter().enumerate() {
        let rgb = picture(w, h, 7 + i as u64);
        std::fs::write(wd.path().join(format!("{w}_{h}_{q}.rgb")), &rgb).unwrap();
        ours.push(coldforge::jpeg::encode_rgb(&rgb, w, h, q).unwrap());
    }
    let said = run_python(&python, "tests/jpeg_pillow.py", &[wd.path()]);
    for (&(w, h, q), mine) in cases.iter().zip(&ours) {
        let theirs = std::fs::read(wd.path().join(format!("{w}_{h}_{q}.jpg"))).unwrap();
        let first = mine.iter().zip(&theirs).position(|(a, b)| a != b);
        assert!(
            first.is_none() && mine.len() == theirs.len(),
            "{w}×{h} q{q}: coldforge {} bytes, Pillow {} bytes ({}), first difference at byte {:?}",
            mine.len(),
            theirs.len(),
            said.trim(),
            first
        );
    }
}

#[test]
fn the_decoder_gives_libjpeg_turbos_pixels_for_every_kind_pillow_writes() {
    let Some(python) = python() else { return };
    let wd = Workdir::new();
    let sizes = [
        (1, 1),
        (2, 7),
        (3, 3),
        (17, 9),
        (64, 48),
        (128, 512),
        (250, 13),
    ];
    for (i, &(w, h)) in sizes.iter().enumerate() {
        let rgb = picture(w, h, 31 + i as u64);
        std::fs::write(wd.path().join(format!("{w}_{h}_{i}.rgb")), &rgb).unwrap();
        let own = coldforge::jpeg::encode_rgb(&rgb, w, h, 95).unwrap();
        std::fs::write(wd.path().join(format!("{w}_{h}_{i}-coldforge.jpg")), own).unwrap();
    }
    let said = run_python(
        &python,
        "tests/jpeg_pillow.py",
        &[Path::new("decode"), wd.path()],
    );
    let mut compared = 0;
    for entry in std::fs::read_dir(wd.path()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "jpg") {
            continue;
        }
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let bytes = std::fs::read(&path).unwrap();
        let theirs = std::fs::read(wd.path().join(format!("{name}.rgb"))).unwrap();
        match coldforge::jpeg::decode_rgb(&bytes) {
            Ok(ours) => {
                assert!(
                    !name.contains("progressive"),
                    "{name}: decoded a progressive file itself"
                );
                let first = ours.rgb.iter().zip(&theirs).position(|(a, b)| a != b);
                assert!(
                    first.is_none() && ours.rgb.len() == theirs.len(),
                    "{name}: pixels differ from Pillow's ({}) first at byte {first:?}",
                    said.trim()
                );
                compared += 1;
            }
            Err(coldforge::jpeg::Failure::Unsupported(_)) if name.contains("progressive") => {
                // Those go through the image crate: within a few levels of libjpeg-turbo, but for
                // chroma rows of two samples or fewer, which it upsamples otherwise.
                let img = coldforge::image_io::decode_jpeg(&bytes).unwrap();
                let diffs: Vec<u8> = img
                    .as_raw()
                    .iter()
                    .zip(&theirs)
                    .map(|(a, b)| a.abs_diff(*b))
                    .collect();
                let mean = diffs.iter().map(|&d| f64::from(d)).sum::<f64>() / diffs.len() as f64;
                let worst = diffs.iter().max().copied().unwrap_or(0);
                assert_eq!(img.len(), theirs.len(), "{name}");
                if img.width() >= 9 && img.height() >= 9 {
                    assert!(
                        mean < 0.5 && worst <= 10,
                        "{name}: {mean} levels off on average, {worst} at most"
                    );
                }
            }
            Err(e) => panic!("{name}: {e:?}"),
        }
    }
    // Per size: 9 qualities and layouts, optimized, restart, grey and coldforge's own.
    assert_eq!(compared, sizes.len() * 13);
}

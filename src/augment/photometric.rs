//! Functions for changing brightness, contrast, histogram and saturation (`shared/spec/effects.md`).

use image::RgbImage;

/// Global brightness: `out = clamp(I + c)` on every channel.
#[must_use = "the function does not modify the original image"]
pub fn brightness(image: &RgbImage, c: i32) -> RgbImage {
    let mut out = image.clone();
    brightness_mut(&mut out, c);
    out
}

/// [`brightness`] in place.
pub fn brightness_mut(image: &mut RgbImage, c: i32) {
    let data: &mut [u8] = image;
    // Saturating byte arithmetic: the compiler turns these loops into packed adds.
    if c >= 0 {
        let c = c.min(255) as u8;
        data.iter_mut().for_each(|v| *v = v.saturating_add(c));
    } else {
        let c = (-c).min(255) as u8;
        data.iter_mut().for_each(|v| *v = v.saturating_sub(c));
    }
}

/// The 256-entry table of `contrast(c)`: `clamp(round(64 + c·(v − 64)))`.
pub fn contrast_lut(c: f64) -> [u8; 256] {
    std::array::from_fn(|v| (64.0 + c * (v as f64 - 64.0)).round().clamp(0.0, 255.0) as u8)
}

/// Contrast about grey level 64: `out = clamp(round(64 + c·(I − 64)))`.
#[must_use = "the function does not modify the original image"]
pub fn contrast(image: &RgbImage, c: f64) -> RgbImage {
    let mut out = image.clone();
    contrast_mut(&mut out, c);
    out
}

/// [`contrast`] in place.
pub fn contrast_mut(image: &mut RgbImage, c: f64) {
    let lut = contrast_lut(c);
    let data: &mut [u8] = image;
    data.iter_mut().for_each(|v| *v = lut[usize::from(*v)]);
}

/// The equalization table of one channel's histogram (as `cv2.equalizeHist`), or `None` for a constant
/// channel, which stays unchanged.
pub fn equalize_lut(hist: &[u64; 256]) -> Option<[u8; 256]> {
    let n: u64 = hist.iter().sum();
    let i0 = hist.iter().position(|&h| h > 0)?;
    let d = n - hist[i0];
    if d == 0 {
        return None;
    }
    let mut lut = [0u8; 256];
    let mut cum = 0u64;
    for v in i0..256 {
        if v > i0 {
            cum += hist[v];
        }
        lut[v] = ((2 * 255 * cum + d) / (2 * d)) as u8;
    }
    Some(lut)
}

/// Histogram equalization of each channel independently.
#[must_use = "the function does not modify the original image"]
pub fn equalize(image: &RgbImage) -> RgbImage {
    let mut out = image.clone();
    equalize_mut(&mut out);
    out
}

/// [`equalize`] in place.
pub fn equalize_mut(image: &mut RgbImage) {
    let mut hist = [[0u64; 256]; 3];
    for px in image.as_raw().chunks_exact(3) {
        for c in 0..3 {
            hist[c][usize::from(px[c])] += 1;
        }
    }
    let luts: [Option<[u8; 256]>; 3] = std::array::from_fn(|c| equalize_lut(&hist[c]));
    let identity: [u8; 256] = std::array::from_fn(|v| v as u8);
    let luts = luts.map(|l| l.unwrap_or(identity));
    let data: &mut [u8] = image;
    for px in data.chunks_exact_mut(3) {
        for c in 0..3 {
            px[c] = luts[c][usize::from(px[c])];
        }
    }
}

/// Scales HSV saturation by `c` in closed form, keeping value (= max) and hue:
/// `S = (M − m)/M`, `S2 = min(1, c·S)`, `k = S2/S`, `out = clamp(round(M − (M − I)·k))`; grey pixels stay.
#[must_use = "the function does not modify the original image"]
pub fn saturation(image: &RgbImage, c: f64) -> RgbImage {
    let mut out = image.clone();
    saturation_mut(&mut out, c);
    out
}

/// [`saturation`] in place.
pub fn saturation_mut(image: &mut RgbImage, c: f64) {
    let data: &mut [u8] = image;
    for px in data.chunks_exact_mut(3) {
        let mx = px[0].max(px[1]).max(px[2]);
        let mn = px[0].min(px[1]).min(px[2]);
        if mx == mn {
            continue;
        }
        let m = f64::from(mx);
        let s = (m - f64::from(mn)) / m;
        let s2 = (c * s).min(1.0);
        let k = s2 / s;
        for v in px.iter_mut() {
            *v = (m - (m - f64::from(*v)) * k).round().clamp(0.0, 255.0) as u8;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(pixels: &[[u8; 3]], w: u32) -> RgbImage {
        RgbImage::from_raw(
            w,
            pixels.len() as u32 / w,
            pixels.iter().flatten().copied().collect(),
        )
        .unwrap()
    }

    #[test]
    fn brightness_saturates_at_both_ends() {
        let i = img(&[[0, 100, 250], [5, 255, 30]], 2);
        assert_eq!(brightness(&i, 10).as_raw(), &[10, 110, 255, 15, 255, 40]);
        assert_eq!(brightness(&i, -40).as_raw(), &[0, 60, 210, 0, 215, 0]);
        assert_eq!(brightness(&i, 1000).as_raw(), &[255; 6]);
    }

    #[test]
    fn contrast_rounds_half_away_from_zero_about_64() {
        let lut = contrast_lut(0.5);
        assert_eq!(lut[64], 64);
        assert_eq!(lut[65], 65, "64.5 rounds up");
        assert_eq!(lut[63], 64, "63.5 rounds up too (half away from zero)");
        assert_eq!(lut[0], 32);
        assert_eq!(contrast_lut(1.5)[255], 255);
        assert_eq!(contrast_lut(1.5)[10], 0, "64 + 1.5·(−54) = −17 clamps to 0");
    }

    #[test]
    fn equalize_matches_hand_computed_values() {
        // Values 10 (×2), 20 (×1), 30 (×1): i0 = 10, D = 2; cum(20) = 1, cum(30) = 2.
        let mut h = [0u64; 256];
        h[10] = 2;
        h[20] = 1;
        h[30] = 1;
        let lut = equalize_lut(&h).unwrap();
        assert_eq!((lut[10], lut[20], lut[30]), (0, 128, 255)); // (510 + 2) div 4 = 128
        h = [0; 256];
        h[7] = 9;
        assert!(
            equalize_lut(&h).is_none(),
            "a constant channel is unchanged"
        );
    }

    #[test]
    fn saturation_keeps_value_and_grey() {
        let i = img(&[[200, 100, 50], [90, 90, 90]], 2);
        let out = saturation(&i, 0.0);
        assert_eq!(out.as_raw(), &[200, 200, 200, 90, 90, 90]);
        let out = saturation(&i, 10.0);
        // S = 0.75 → S2 = 1, k = 4/3: G = 200 − 100·4/3 = 66.7 → 67, B = 200 − 150·4/3 = 0 (hue kept).
        assert_eq!(
            out.get_pixel(0, 0).0,
            [200, 67, 0],
            "fully saturated, value and hue kept"
        );
    }
}

//! Drawing labels on images with an embedded 8 × 8 bitmap font (font8x8, public domain), so contact
//! sheets need no font files.

use image::{Rgb, RgbImage};

/// Draws `text` (ASCII; other characters show as `?`) with its top-left corner at (x, y), each glyph
/// 8 × 8 pixels scaled by `scale`, clipped to the image.
pub fn draw_text(image: &mut RgbImage, x: i64, y: i64, text: &str, colour: Rgb<u8>, scale: u32) {
    let scale = i64::from(scale.max(1));
    for (k, ch) in text.chars().enumerate() {
        let code = if ch.is_ascii() {
            ch as usize
        } else {
            '?' as usize
        };
        let glyph = font8x8::legacy::BASIC_LEGACY[code];
        let gx = x + k as i64 * 8 * scale;
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits >> col & 1 == 0 {
                    continue;
                }
                for dy in 0..scale {
                    for dx in 0..scale {
                        let (px, py) = (gx + col * scale + dx, y + row as i64 * scale + dy);
                        if px >= 0
                            && py >= 0
                            && px < i64::from(image.width())
                            && py < i64::from(image.height())
                        {
                            image.put_pixel(px as u32, py as u32, colour);
                        }
                    }
                }
            }
        }
    }
}

/// Splits `text` into lines of at most `width` characters, breaking after `; ` or `, ` or spaces where it can.
pub fn wrap(text: &str, width: usize) -> Vec<String> {
    let width = width.max(1);
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split_inclusive(' ') {
        if line.len() + word.trim_end().len() > width && !line.is_empty() {
            lines.push(line.trim_end().to_string());
            line.clear();
        }
        let mut w = word;
        while w.trim_end().len() > width {
            let (a, b) = w.split_at(width);
            lines.push(a.to_string());
            w = b;
        }
        line.push_str(w);
    }
    if !line.trim().is_empty() {
        lines.push(line.trim_end().to_string());
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_sets_pixels_within_the_glyph_box_only() {
        let mut img = RgbImage::new(40, 12);
        draw_text(&mut img, 2, 2, "Hi", Rgb([255, 255, 255]), 1);
        let lit: Vec<(u32, u32)> = img
            .enumerate_pixels()
            .filter(|p| p.2.0[0] > 0)
            .map(|p| (p.0, p.1))
            .collect();
        assert!(!lit.is_empty());
        assert!(
            lit.iter()
                .all(|&(x, y)| (2..18).contains(&x) && (2..10).contains(&y))
        );
    }

    #[test]
    fn wraps_at_spaces() {
        assert_eq!(
            wrap("brightness(-50); rotate(115)", 16),
            vec!["brightness(-50);", "rotate(115)"]
        );
        assert_eq!(wrap("abcdefghij", 4), vec!["abcd", "efgh", "ij"]);
    }
}

//! Drawing on images for the contact sheets and plots: labels with an embedded 8 × 8 bitmap font
//! (font8x8, public domain, so no font files), line segments, circles, rectangles and filled polygons.
//! Everything is clipped to the image.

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
                        plot(
                            image,
                            gx + col * scale + dx,
                            y + row as i64 * scale + dy,
                            colour,
                        );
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

/// Sets pixel (x, y) when it lies inside the image.
fn plot(image: &mut RgbImage, x: i64, y: i64, colour: Rgb<u8>) {
    if x >= 0 && y >= 0 && x < i64::from(image.width()) && y < i64::from(image.height()) {
        image.put_pixel(x as u32, y as u32, colour);
    }
}

/// The part of the segment from `a` to `b` within one pixel of the image (Liang–Barsky), or None when
/// none of it is, or an end is not finite.
fn clip(a: (f32, f32), b: (f32, f32), w: u32, h: u32) -> Option<((f64, f64), (f64, f64))> {
    let (x0, y0, x1, y1) = (
        f64::from(a.0),
        f64::from(a.1),
        f64::from(b.0),
        f64::from(b.1),
    );
    if ![x0, y0, x1, y1].iter().all(|v| v.is_finite()) {
        return None;
    }
    let (dx, dy) = (x1 - x0, y1 - y0);
    let (mut t0, mut t1) = (0f64, 1f64);
    let (w, h) = (f64::from(w), f64::from(h));
    for (p, q) in [(-dx, x0 + 1.0), (dx, w - x0), (-dy, y0 + 1.0), (dy, h - y0)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    (t0 <= t1).then_some(((x0 + t0 * dx, y0 + t0 * dy), (x0 + t1 * dx, y0 + t1 * dy)))
}

/// A one-pixel line from `a` to `b` (Bresenham's, between the rounded end points, after clipping to
/// the image), both ends included.
pub fn line(image: &mut RgbImage, a: (f32, f32), b: (f32, f32), colour: Rgb<u8>) {
    let Some((a, b)) = clip(a, b, image.width(), image.height()) else {
        return;
    };
    let round = |v: f64| v.round() as i64;
    let (mut x, mut y, x1, y1) = (round(a.0), round(a.1), round(b.0), round(b.1));
    let (dx, dy) = ((x1 - x).abs(), -(y1 - y).abs());
    let (sx, sy) = ((x1 - x).signum(), (y1 - y).signum());
    let mut err = dx + dy;
    loop {
        plot(image, x, y, colour);
        if x == x1 && y == y1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

/// The outline of the rectangle with top-left corner (x, y) and the given size in pixels.
pub fn hollow_rect(image: &mut RgbImage, (x, y): (i64, i64), (w, h): (u32, u32), colour: Rgb<u8>) {
    if w == 0 || h == 0 {
        return;
    }
    let (x1, y1) = (x + i64::from(w) - 1, y + i64::from(h) - 1);
    for px in x..=x1 {
        plot(image, px, y, colour);
        plot(image, px, y1, colour);
    }
    for py in y..=y1 {
        plot(image, x, py, colour);
        plot(image, x1, py, colour);
    }
}

/// A disc: every pixel within `radius` of `centre` (distance between pixel positions).
pub fn filled_circle(image: &mut RgbImage, centre: (i64, i64), radius: i64, colour: Rgb<u8>) {
    let r2 = radius * radius;
    for dy in -radius..=radius {
        for dx in -radius..=radius {
            if dx * dx + dy * dy <= r2 {
                plot(image, centre.0 + dx, centre.1 + dy, colour);
            }
        }
    }
}

/// A circle's outline (the midpoint algorithm): the pixels nearest the circle of `radius`.
pub fn hollow_circle(image: &mut RgbImage, centre: (i64, i64), radius: i64, colour: Rgb<u8>) {
    let (mut x, mut y, mut err) = (radius, 0i64, 1 - radius);
    while x >= y {
        for (px, py) in [
            (x, y),
            (y, x),
            (-y, x),
            (-x, y),
            (-x, -y),
            (-y, -x),
            (y, -x),
            (x, -y),
        ] {
            plot(image, centre.0 + px, centre.1 + py, colour);
        }
        y += 1;
        if err < 0 {
            err += 2 * y + 1;
        } else {
            x -= 1;
            err += 2 * (y - x) + 1;
        }
    }
}

/// A filled polygon (any simple or self-crossing outline, the even-odd rule; pixel (x, y) stands at the
/// point (x, y)): the pixels inside, and the outline itself.
pub fn filled_polygon(image: &mut RgbImage, points: &[(i64, i64)], colour: Rgb<u8>) {
    if points.is_empty() {
        return;
    }
    let y_min = points.iter().map(|p| p.1).min().unwrap_or(0).max(0);
    let y_max = points
        .iter()
        .map(|p| p.1)
        .max()
        .unwrap_or(0)
        .min(i64::from(image.height()) - 1);
    let edges: Vec<((i64, i64), (i64, i64))> = points
        .iter()
        .zip(points.iter().cycle().skip(1))
        .map(|(&a, &b)| (a, b))
        .collect();
    let last = i64::from(image.width()) - 1;
    let mut crossings = Vec::new();
    for y in y_min..=y_max {
        // Where the row crosses each edge (an edge holds its upper end and not its lower, so that a
        // vertex two edges share is crossed once).
        let yc = y as f64;
        crossings.clear();
        for &((ax, ay), (bx, by)) in &edges {
            let (ay, by) = (ay as f64, by as f64);
            if (ay <= yc) != (by <= yc) {
                let t = (yc - ay) / (by - ay);
                crossings.push(ax as f64 + t * (bx - ax) as f64);
            }
        }
        crossings.sort_by(f64::total_cmp);
        for pair in crossings.chunks_exact(2) {
            let (from, to) = (
                pair[0].ceil().max(0.0) as i64,
                (pair[1].floor() as i64).min(last),
            );
            for x in from..=to {
                plot(image, x, y, colour);
            }
        }
    }
    for &(a, b) in &edges {
        line(
            image,
            (a.0 as f32, a.1 as f32),
            (b.0 as f32, b.1 as f32),
            colour,
        );
    }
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
    #[test]
    fn lines_join_their_end_points_and_clip() {
        let mut img = RgbImage::new(10, 10);
        let white = Rgb([255, 255, 255]);
        line(&mut img, (1.0, 1.0), (8.0, 4.0), white);
        assert_eq!(img.get_pixel(1, 1), &white);
        assert_eq!(img.get_pixel(8, 4), &white);
        // One pixel per column of a shallow line, each within half a pixel of the ideal line.
        for x in 1..=8u32 {
            let ys: Vec<u32> = (0..10).filter(|&y| img.get_pixel(x, y) == &white).collect();
            assert_eq!(ys.len(), 1, "column {x}");
            let ideal = 1.0 + (x as f32 - 1.0) * 3.0 / 7.0;
            assert!((ys[0] as f32 - ideal).abs() <= 0.5, "column {x}: {ys:?}");
        }
        line(&mut img, (-20.0, 5.0), (30.0, 5.0), white); // off both sides: clipped
        assert!((0..10).all(|x| img.get_pixel(x, 5) == &white));
        // Far outside, or not finite (a diverged loss on a plot): clipped or skipped, at once.
        line(&mut img, (0.0, 7.0), (1e30, 7.0), white);
        assert!((0..10).all(|x| img.get_pixel(x, 7) == &white));
        line(&mut img, (0.0, 0.0), (f32::INFINITY, f32::NAN), white);
        line(&mut img, (-5.0, -5.0), (-1e9, -3.0), white);
    }

    #[test]
    fn circles_and_rectangles_cover_the_expected_pixels() {
        let white = Rgb([255, 255, 255]);
        let mut disc = RgbImage::new(11, 11);
        filled_circle(&mut disc, (5, 5), 3, white);
        let lit = disc.pixels().filter(|p| **p == white).count();
        assert_eq!(lit, 29); // lattice points with x² + y² ≤ 9
        let mut ring = RgbImage::new(11, 11);
        hollow_circle(&mut ring, (5, 5), 3, white);
        for (x, y, p) in ring.enumerate_pixels() {
            if *p == white {
                let d = ((x as f32 - 5.0).powi(2) + (y as f32 - 5.0).powi(2)).sqrt();
                assert!((d - 3.0).abs() < 0.8, "({x}, {y}) at {d}");
            }
        }
        assert_eq!(ring.get_pixel(8, 5), &white);
        assert_eq!(ring.get_pixel(5, 5), &Rgb([0, 0, 0]));
        let mut rect = RgbImage::new(8, 8);
        hollow_rect(&mut rect, (1, 2), (4, 3), white);
        let lit: Vec<(u32, u32)> = rect
            .enumerate_pixels()
            .filter(|p| *p.2 == white)
            .map(|p| (p.0, p.1))
            .collect();
        assert_eq!(lit.len(), 10); // the border of a 4 × 3 box
        assert!(
            lit.iter()
                .all(|&(x, y)| (1..5).contains(&x) && (2..5).contains(&y))
        );
    }

    #[test]
    fn a_polygon_fills_its_inside_only() {
        let white = Rgb([255, 255, 255]);
        let mut img = RgbImage::new(12, 12);
        // A right triangle with legs of 8 pixels.
        filled_polygon(&mut img, &[(1, 1), (9, 1), (1, 9)], white);
        assert_eq!(img.get_pixel(2, 2), &white);
        assert_eq!(img.get_pixel(4, 4), &white);
        assert_eq!(img.get_pixel(7, 7), &Rgb([0, 0, 0]));
        assert_eq!(img.get_pixel(10, 10), &Rgb([0, 0, 0]));
        // Every lit pixel is inside or on the triangle x + y ≤ 10 (within the outline's half pixel).
        for (x, y, p) in img.enumerate_pixels() {
            if *p == white {
                assert!(x >= 1 && y >= 1 && x + y <= 10, "({x}, {y})");
            }
        }
        // A square clipped by the image's edge does not panic and fills what is inside.
        let mut img = RgbImage::new(4, 4);
        filled_polygon(&mut img, &[(-5, -5), (2, -5), (2, 2), (-5, 2)], white);
        assert_eq!(img.get_pixel(0, 0), &white);
        assert_eq!(img.get_pixel(3, 3), &Rgb([0, 0, 0]));
    }
}

//! Pictures of a localization run: the building seen from above (rooms and walls from synth.json where
//! there is one, the map poses, every query coloured by its error with a line to the pose it retrieved),
//! and the error CDF per lighting condition.

use super::metrics::QueryResult;
use super::places::Place;
use crate::draw::{draw_text, filled_circle, filled_polygon, hollow_circle, line};
use crate::{Error, Result};
use image::{Rgb, RgbImage};
use serde::Deserialize;
use std::path::Path;

/// The floor plan, as far as a picture needs it.
#[derive(Debug, Clone, Deserialize)]
pub struct Building {
    /// min x, min y, max x, max y (m).
    pub bounds: [f64; 4],
    /// Rooms and their outlines.
    pub rooms: Vec<RoomOutline>,
    /// Wall pieces (door openings already cut out).
    pub walls: Vec<WallPiece>,
}

/// A room's outline.
#[derive(Debug, Clone, Deserialize)]
pub struct RoomOutline {
    /// Its label.
    pub label: String,
    /// Its polygon (m).
    pub polygon: Vec<[f64; 2]>,
}

/// A wall piece.
#[derive(Debug, Clone, Deserialize)]
pub struct WallPiece {
    /// One end (m).
    pub a: [f64; 2],
    /// The other end (m).
    pub b: [f64; 2],
}

#[derive(Deserialize)]
struct SynthFile {
    floor_plan: Building,
}

impl Building {
    /// The floor plan of a synthetic building's synth.json.
    ///
    /// # Errors
    /// An unreadable file, or one without a floor plan.
    pub fn from_synth(path: &Path) -> Result<Building> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let f: SynthFile = serde_json::from_str(&text).map_err(|e| {
            Error::format(
                path,
                Some(e.line() as u64),
                format!("not a synth.json with a floor plan: {e}"),
            )
        })?;
        Ok(f.floor_plan)
    }
}

/// Whether (x, y) lies inside `polygon` (even–odd rule).
fn inside(polygon: &[[f64; 2]], x: f64, y: f64) -> bool {
    let mut inside = false;
    let n = polygon.len();
    for i in 0..n {
        let (a, b) = (polygon[i], polygon[(i + 1) % n]);
        if (a[1] > y) != (b[1] > y) && x < a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]) {
            inside = !inside;
        }
    }
    inside
}

/// Where a room's label goes: the point inside the outline (on a 10 cm grid) nearest the mean of its
/// corners — for a convex room that mean itself, for an L- or U-shaped corridor a point on the corridor.
fn label_point(polygon: &[[f64; 2]]) -> (f64, f64) {
    let n = polygon.len().max(1) as f64;
    let (cx, cy) = polygon
        .iter()
        .fold((0.0, 0.0), |(sx, sy), p| (sx + p[0] / n, sy + p[1] / n));
    if inside(polygon, cx, cy) {
        return (cx, cy);
    }
    let (x0, y0, x1, y1) = polygon.iter().fold(
        (f64::MAX, f64::MAX, f64::MIN, f64::MIN),
        |(a, b, c, d), p| (a.min(p[0]), b.min(p[1]), c.max(p[0]), d.max(p[1])),
    );
    let mut best = (cx, cy, f64::MAX);
    let (nx, ny) = (((x1 - x0) / 0.1) as usize, ((y1 - y0) / 0.1) as usize);
    for i in 0..=nx {
        for j in 0..=ny {
            let (x, y) = (x0 + 0.1 * i as f64, y0 + 0.1 * j as f64);
            let d = (x - cx).hypot(y - cy);
            if d < best.2 && inside(polygon, x, y) {
                best = (x, y, d);
            }
        }
    }
    (best.0, best.1)
}

/// An error colour: green at 0, yellow at half of `scale`, red from `scale` on.
pub fn error_colour(error: f64, scale: f64) -> Rgb<u8> {
    let t = if scale > 0.0 {
        (error / scale).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (r, g) = if t < 0.5 {
        (2.0 * t, 1.0)
    } else {
        (1.0, 2.0 - 2.0 * t)
    };
    Rgb([(40.0 + 200.0 * r) as u8, (40.0 + 160.0 * g) as u8, 40])
}

const ROOM_FILLS: [[u8; 3]; 6] = [
    [236, 240, 248],
    [246, 238, 228],
    [232, 246, 236],
    [246, 234, 242],
    [242, 244, 228],
    [230, 242, 246],
];

/// One query set's results, for the picture.
pub struct Queries<'a> {
    /// The queries.
    pub places: &'a [Place],
    /// Their results.
    pub results: &'a [QueryResult],
}

/// Draws the building, the map poses and each query (coloured by error, a line to its retrieved pose).
pub fn building_map(
    building: Option<&Building>,
    map: &[Place],
    queries: &[Queries<'_>],
    title: &str,
) -> RgbImage {
    let all_points = map
        .iter()
        .chain(queries.iter().flat_map(|q| q.places.iter()))
        .map(|p| (p.x, p.y));
    let [x0, y0, x1, y1] = match building {
        Some(b) => b.bounds,
        None => {
            let (mut b, mut any) = ([f64::MAX, f64::MAX, f64::MIN, f64::MIN], false);
            for (x, y) in all_points {
                b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
                any = true;
            }
            if any {
                [b[0] - 1.0, b[1] - 1.0, b[2] + 1.0, b[3] + 1.0]
            } else {
                [0.0, 0.0, 1.0, 1.0]
            }
        }
    };
    let (margin, top, legend) = (20.0f64, 40.0f64, 40.0f64);
    let plot_w = 1000.0f64;
    let scale = plot_w / (x1 - x0).max(1e-6);
    let plot_h = ((y1 - y0) * scale).clamp(100.0, 1400.0);
    let scale = scale.min(plot_h / (y1 - y0).max(1e-6));
    let (w, h) = (
        (plot_w + 2.0 * margin) as u32,
        (plot_h + top + legend + margin) as u32,
    );
    let mut img = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    // y grows upwards in the building, downwards in the image.
    let px = |x: f64, y: f64| -> (f32, f32) {
        (
            (margin + (x - x0) * scale) as f32,
            (top + plot_h - (y - y0) * scale) as f32,
        )
    };
    let black = Rgb([0, 0, 0]);
    if let Some(b) = building {
        for (k, room) in b.rooms.iter().enumerate() {
            let mut pts: Vec<(i64, i64)> = room
                .polygon
                .iter()
                .map(|p| {
                    let (u, v) = px(p[0], p[1]);
                    (u.round() as i64, v.round() as i64)
                })
                .collect();
            pts.dedup();
            if pts.len() > 1 && pts.first() == pts.last() {
                pts.pop();
            }
            if pts.len() >= 3 {
                filled_polygon(&mut img, &pts, Rgb(ROOM_FILLS[k % ROOM_FILLS.len()]));
            }
        }
        for wall in &b.walls {
            let (a, c) = (px(wall.a[0], wall.a[1]), px(wall.b[0], wall.b[1]));
            for d in [-0.5f32, 0.5] {
                line(&mut img, (a.0 + d, a.1 + d), (c.0 + d, c.1 + d), black);
            }
        }
        for room in &b.rooms {
            let (cx, cy) = label_point(&room.polygon);
            let (u, v) = px(cx, cy);
            let label = &room.label;
            draw_text(
                &mut img,
                u as i64 - 4 * label.len() as i64,
                v as i64 - 4,
                label,
                Rgb([110, 110, 110]),
                1,
            );
        }
    }
    // The error scale: the 95th percentile, at least 1 m.
    let mut errors: Vec<f64> = queries
        .iter()
        .flat_map(|q| q.results.iter().map(|r| r.error_m))
        .collect();
    errors.sort_by(f64::total_cmp);
    let colour_scale = super::metrics::percentile(&errors, 95.0).max(1.0);
    for q in queries {
        for r in q.results {
            let (a, b) = (&q.places[r.query], &map[r.retrieved]);
            if r.error_m > 0.0 {
                line(&mut img, px(a.x, a.y), px(b.x, b.y), Rgb([200, 200, 200]));
            }
        }
    }
    for m in map {
        let (u, v) = px(m.x, m.y);
        hollow_circle(&mut img, (u as i64, v as i64), 3, Rgb([30, 60, 160]));
    }
    for q in queries {
        for r in q.results {
            let p = &q.places[r.query];
            let (u, v) = px(p.x, p.y);
            filled_circle(
                &mut img,
                (u as i64, v as i64),
                2,
                error_colour(r.error_m, colour_scale),
            );
        }
    }
    draw_text(&mut img, margin as i64, 12, title, black, 2);
    // Legend: map poses, then the colour bar.
    let ly = (top + plot_h + 14.0) as i64;
    hollow_circle(&mut img, (margin as i64 + 4, ly + 4), 3, Rgb([30, 60, 160]));
    draw_text(&mut img, margin as i64 + 14, ly, "map pose", black, 1);
    let bar_x = margin as i64 + 120;
    draw_text(&mut img, bar_x, ly, "query error: 0 m", black, 1);
    let bar_start = bar_x + 8 * 17;
    for i in 0..200i64 {
        let c = error_colour(i as f64 / 199.0 * colour_scale, colour_scale);
        for dy in 0..8 {
            img.put_pixel((bar_start + i) as u32, (ly + dy) as u32, c);
        }
    }
    draw_text(
        &mut img,
        bar_start + 206,
        ly,
        &format!("{colour_scale:.2} m and above; grey line: to the retrieved pose"),
        black,
        1,
    );
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_go_inside_l_shaped_rooms() {
        let l = [
            [0.0, 0.0],
            [10.0, 0.0],
            [10.0, 1.0],
            [1.0, 1.0],
            [1.0, 10.0],
            [0.0, 10.0],
        ];
        // The corner mean (3.67, 3.67) is outside the L.
        assert!(!inside(&l, 3.67, 3.67));
        let (x, y) = label_point(&l);
        assert!(inside(&l, x, y), "{x} {y}");
        assert_eq!(
            label_point(&[[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]),
            (1.0, 1.0)
        );
    }

    #[test]
    fn colours_run_from_green_to_red() {
        assert_eq!(error_colour(0.0, 2.0), Rgb([40, 200, 40]));
        assert_eq!(error_colour(1.0, 2.0), Rgb([240, 200, 40]));
        assert_eq!(error_colour(5.0, 2.0), Rgb([240, 40, 40]));
    }

    #[test]
    fn the_map_picture_marks_queries_by_error() {
        let place = |x: f64, y: f64| Place {
            key: format!("k{x}"),
            room: "A".into(),
            x,
            y,
            condition: "cloudy".into(),
        };
        let map = vec![place(0.0, 0.0), place(10.0, 5.0)];
        let test = vec![place(0.0, 0.0), place(9.0, 5.0)];
        let results: Vec<QueryResult> = [(0, 0, 0.0), (1, 0, 10.3)]
            .iter()
            .map(|&(q, r, e)| QueryResult {
                query: q,
                retrieved: r,
                descriptor_distance: 0.0,
                error_m: e,
                same_room: true,
                nearest: r,
                nearest_m: 0.0,
                recall_hit: true,
            })
            .collect();
        let building = Building {
            bounds: [-1.0, -1.0, 11.0, 6.0],
            rooms: vec![RoomOutline {
                label: "A".into(),
                polygon: vec![
                    [-1.0, -1.0],
                    [11.0, -1.0],
                    [11.0, 6.0],
                    [-1.0, 6.0],
                    [-1.0, -1.0],
                ],
            }],
            walls: vec![WallPiece {
                a: [-1.0, -1.0],
                b: [11.0, -1.0],
            }],
        };
        let img = building_map(
            Some(&building),
            &map,
            &[Queries {
                places: &test,
                results: &results,
            }],
            "t",
        );
        // Above the legend (its bar holds every colour).
        let count = |c: Rgb<u8>| {
            img.enumerate_pixels()
                .filter(|&(_, y, &p)| y + 60 < img.height() && p == c)
                .count()
        };
        // The right query sits in red (its error is above the scale), the exact one in green.
        assert!(count(Rgb([240, 40, 40])) > 5);
        assert!(count(Rgb([40, 200, 40])) > 5);
        assert!(count(Rgb(ROOM_FILLS[0])) > 1000);
    }
}

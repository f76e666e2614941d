//! Line charts as PNG (the training loss curve, the localization error CDFs): `draw` draws the
//! lines, the embedded 8 × 8 font the labels, so no font file is needed.

use crate::Result;
use crate::draw::{draw_text, filled_circle, hollow_rect, line};
use image::{Rgb, RgbImage};
use std::path::Path;

/// One series of a chart.
pub struct Series<'a> {
    /// Its name in the legend.
    pub name: &'a str,
    /// Its colour.
    pub colour: Rgb<u8>,
    /// Its points, in x order.
    pub points: Vec<(f64, f64)>,
}

/// A chart's texts.
pub struct Labels<'a> {
    /// Above the chart.
    pub title: &'a str,
    /// Under the x axis.
    pub x: &'a str,
    /// Beside the y axis.
    pub y: &'a str,
}

const W: u32 = 720;
const H: u32 = 420;
const LEFT: f32 = 80.0;
const RIGHT: f32 = 20.0;
const TOP: f32 = 40.0;
const BOTTOM: f32 = 50.0;

/// Short text for an axis value.
fn tick(v: f64) -> String {
    if v != 0.0 && (v.abs() < 0.01 || v.abs() >= 1e5) {
        format!("{v:.2e}")
    } else if v.fract() == 0.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.3}")
    }
}

/// Draws the series on shared axes (the y axis from 0, or from the minimum when values are negative).
pub fn line_chart(series: &[Series<'_>], labels: &Labels<'_>) -> RgbImage {
    let mut img = RgbImage::from_pixel(W, H, Rgb([255, 255, 255]));
    let black = Rgb([0, 0, 0]);
    let grey = Rgb([200, 200, 200]);
    let all: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .collect();
    let (mut x0, mut x1) = all
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (mut y0, mut y1) = all
        .iter()
        .fold((0.0f64, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    if all.is_empty() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    let (pw, ph) = (W as f32 - LEFT - RIGHT, H as f32 - TOP - BOTTOM);
    let px = |x: f64| LEFT + ((x - x0) / (x1 - x0)) as f32 * pw;
    let py = |y: f64| TOP + ph - ((y - y0) / (y1 - y0)) as f32 * ph;
    for i in 0..=4 {
        let f = f64::from(i) / 4.0;
        let (gx, gy) = (px(x0 + f * (x1 - x0)), py(y0 + f * (y1 - y0)));
        line(&mut img, (LEFT, gy), (LEFT + pw, gy), grey);
        line(&mut img, (gx, TOP), (gx, TOP + ph), grey);
        draw_text(
            &mut img,
            4,
            gy as i64 - 4,
            &tick(y0 + f * (y1 - y0)),
            black,
            1,
        );
        let t = tick(x0 + f * (x1 - x0));
        draw_text(
            &mut img,
            gx as i64 - 4 * t.len() as i64,
            (TOP + ph) as i64 + 8,
            &t,
            black,
            1,
        );
    }
    hollow_rect(
        &mut img,
        (LEFT as i64, TOP as i64),
        (pw as u32, ph as u32),
        black,
    );
    draw_text(&mut img, LEFT as i64, 4, labels.title, black, 2);
    draw_text(
        &mut img,
        (LEFT + pw / 2.0) as i64 - 4 * labels.x.len() as i64,
        H as i64 - 18,
        labels.x,
        black,
        1,
    );
    draw_text(&mut img, 4, TOP as i64 - 12, labels.y, black, 1);
    for (k, s) in series.iter().enumerate() {
        for w in s.points.windows(2) {
            line(
                &mut img,
                (px(w[0].0), py(w[0].1)),
                (px(w[1].0), py(w[1].1)),
                s.colour,
            );
        }
        if s.points.len() <= 60 {
            for p in &s.points {
                filled_circle(&mut img, (px(p.0) as i64, py(p.1) as i64), 3, s.colour);
            }
        }
        let ly = TOP as i64 + 10 + 14 * k as i64;
        let lx = (LEFT + pw) as i64 - 8 * s.name.len() as i64 - 30;
        line(
            &mut img,
            (lx as f32, ly as f32 + 4.0),
            (lx as f32 + 20.0, ly as f32 + 4.0),
            s.colour,
        );
        draw_text(&mut img, lx + 24, ly, s.name, black, 1);
    }
    img
}

/// Writes the loss per epoch as a PNG.
///
/// # Errors
/// A write failure.
pub fn loss_curve(losses: &[(usize, f64)], path: &Path) -> Result<()> {
    let series = [Series {
        name: "training loss",
        colour: Rgb([31, 119, 180]),
        points: losses.iter().map(|&(e, l)| (e as f64, l)).collect(),
    }];
    let img = line_chart(
        &series,
        &Labels {
            title: "Contrastive loss per epoch",
            x: "epoch",
            y: "mean loss",
        },
    );
    crate::image_io::save_by_extension(&img, path)
}

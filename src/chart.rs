//! Line charts: drawn by plotters as SVG (report.html holds them inline: text stays text, crisp at any
//! zoom) and rasterized from that same SVG by resvg with the font embedded here (the PNGs of run folders
//! and of `localize`), so a chart looks the same in both and no system font is needed. Every chart has a
//! title, axis labels with units and a legend; an integer axis gets integer ticks.

use crate::{Error, Result};
use image::RgbImage;
use plotters::prelude::*;
use std::path::Path;

/// The font every chart's text is set in (DejaVu Sans; assets/fonts/LICENSE-DejaVu.txt).
const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
/// The family name the SVG asks for and the rasterizer maps to [`FONT`].
const FAMILY: &str = "DejaVu Sans";

/// A chart's size in pixels (the SVG's view box, the PNG's size).
pub const SIZE: (u32, u32) = (720, 400);

/// Distinguishable series colours (the "tab10" palette), used in order.
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// One line of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Its name in the legend.
    pub name: String,
    /// Its points, in x order.
    pub points: Vec<(f64, f64)>,
}

/// A line chart: what it shows and its lines.
#[derive(Debug, Clone)]
pub struct LineChart {
    /// What is plotted (above the chart).
    pub title: String,
    /// The x axis, with its unit.
    pub x_label: String,
    /// The y axis, with its unit.
    pub y_label: String,
    /// Whether x takes whole numbers only (epochs): integer ticks.
    pub integer_x: bool,
    /// The y range (None: from the data, starting at 0 where the data are all positive).
    pub y_range: Option<(f64, f64)>,
    /// The lines.
    pub series: Vec<Series>,
    /// Where the legend goes: the corner the lines leave free.
    pub legend: Corner,
}

/// A corner of the plotting area.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Corner {
    /// Top right (falling curves: losses).
    UpperRight,
    /// Bottom right (rising curves: CDFs).
    LowerRight,
}

impl LineChart {
    /// The chart as an SVG document ([`SIZE`]).
    ///
    /// # Errors
    /// A chart plotters cannot draw (no finite point).
    pub fn svg(&self) -> Result<String> {
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
            self.draw(&root)
                .map_err(|e| Error::invalid(format!("chart \"{}\": {e}", self.title)))?;
            root.present()
                .map_err(|e| Error::invalid(format!("chart \"{}\": {e}", self.title)))?;
        }
        Ok(svg.replace(
            "font-family=\"sans-serif\"",
            &format!("font-family=\"{FAMILY}\""),
        ))
    }

    /// The chart as an RGB image ([`SIZE`]): its SVG rasterized.
    ///
    /// # Errors
    /// As [`LineChart::svg`].
    pub fn png(&self) -> Result<RgbImage> {
        rasterize(&self.svg()?)
    }

    /// The chart inline in an HTML page (its SVG as drawn), with its caption.
    ///
    /// # Errors
    /// As [`LineChart::svg`].
    pub fn html_figure(&self, caption: &str) -> Result<String> {
        Ok(format!(
            "<figure class=\"chart\">{}<figcaption>{}</figcaption></figure>\n",
            self.svg()?,
            crate::report::escape_html(caption)
        ))
    }

    /// Writes the chart as a PNG file.
    ///
    /// # Errors
    /// As [`LineChart::svg`], and a failed write.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        crate::image_io::save_by_extension(&self.png()?, path)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
    ) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let points = || self.series.iter().flat_map(|s| s.points.iter().copied());
        let finite = |v: &f64| v.is_finite();
        let (x0, x1) = bounds(points().map(|p| p.0).filter(finite));
        let (y0, y1) = self.y_range.unwrap_or_else(|| {
            let (lo, hi) = bounds(points().map(|p| p.1).filter(finite));
            (
                if lo >= 0.0 { 0.0 } else { lo },
                hi + 0.05 * (hi - lo).max(1e-9),
            )
        });
        let (x0, x1) = if self.integer_x {
            (x0.floor(), x1.ceil().max(x0.floor() + 1.0))
        } else {
            (x0, x1)
        };
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 18))
            .margin(14)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        let span = (x1 - x0).round() as usize;
        let mut mesh = chart.configure_mesh();
        mesh.x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .light_line_style(WHITE.mix(0.0));
        if self.integer_x {
            // One tick per whole number up to twelve, else whole-number steps.
            let step = span.div_ceil(12).max(1);
            mesh.x_labels(span / step + 1)
                .x_label_formatter(&|v: &f64| format!("{v:.0}"));
        }
        mesh.draw()?;
        for (i, s) in self.series.iter().enumerate() {
            let colour = PALETTE[i % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(
                    s.points
                        .iter()
                        .copied()
                        .filter(|p| p.0.is_finite() && p.1.is_finite()),
                    colour.stroke_width(2),
                ))?
                .label(s.name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(match self.legend {
                Corner::UpperRight => SeriesLabelPosition::UpperRight,
                Corner::LowerRight => SeriesLabelPosition::LowerRight,
            })
            .label_font(("sans-serif", 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .draw()?;
        Ok(())
    }
}

/// The smallest and largest of `values`, (0, 1) when there are none, widened when they are equal.
fn bounds(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() {
        (0.0, 1.0)
    } else if hi - lo < 1e-12 {
        (lo - 0.5, hi + 0.5)
    } else {
        (lo, hi)
    }
}

/// The rasterizer's options: [`FONT`] for every family the charts ask for.
fn options() -> resvg::usvg::Options<'static> {
    let mut options = resvg::usvg::Options {
        font_family: FAMILY.to_string(),
        ..resvg::usvg::Options::default()
    };
    let fonts = options.fontdb_mut();
    fonts.load_font_data(FONT.to_vec());
    fonts.set_sans_serif_family(FAMILY);
    options
}

fn parse(svg: &str) -> Result<resvg::usvg::Tree> {
    resvg::usvg::Tree::from_str(svg, &options())
        .map_err(|e| Error::invalid(format!("an SVG chart that does not parse: {e}")))
}

/// An SVG document rasterized to RGB on white, its text set in [`FONT`].
///
/// # Errors
/// An SVG the rasterizer cannot read.
pub fn rasterize(svg: &str) -> Result<RgbImage> {
    use resvg::tiny_skia;
    let tree = parse(svg)?;
    let size = tree.size().to_int_size();
    let mut pixmap = tiny_skia::Pixmap::new(size.width(), size.height())
        .ok_or_else(|| Error::invalid("an SVG chart of no size"))?;
    pixmap.fill(tiny_skia::Color::WHITE);
    resvg::render(&tree, tiny_skia::Transform::default(), &mut pixmap.as_mut());
    let rgb = pixmap
        .pixels()
        .iter()
        .flat_map(|p| {
            let c = p.demultiply();
            [c.red(), c.green(), c.blue()]
        })
        .collect();
    Ok(RgbImage::from_raw(size.width(), size.height(), rgb).expect("width × height pixels"))
}

/// The texts of an SVG document that reach outside its picture, each with its box, as laid out in
/// [`FONT`] (what the PNG shows; a browser's sans-serif is close): the check that every chart's text
/// fits, which the report's test runs on each of its charts.
///
/// # Errors
/// An SVG the rasterizer cannot read.
pub fn texts_outside(svg: &str) -> Result<Vec<String>> {
    fn walk(group: &resvg::usvg::Group, size: (f32, f32), out: &mut Vec<String>) {
        for node in group.children() {
            match node {
                resvg::usvg::Node::Group(g) => walk(g, size, out),
                resvg::usvg::Node::Text(t) => {
                    let b = t.abs_bounding_box();
                    let slack = 0.5;
                    if b.left() < -slack
                        || b.top() < -slack
                        || b.right() > size.0 + slack
                        || b.bottom() > size.1 + slack
                    {
                        let text: String = t.chunks().iter().map(|c| c.text()).collect();
                        out.push(format!(
                            "\"{}\" spans x {:.1}–{:.1}, y {:.1}–{:.1} of a {}×{} picture",
                            text.trim(),
                            b.left(),
                            b.right(),
                            b.top(),
                            b.bottom(),
                            size.0,
                            size.1
                        ));
                    }
                }
                _ => {}
            }
        }
    }
    let tree = parse(svg)?;
    let mut out = Vec::new();
    walk(
        tree.root(),
        (tree.size().width(), tree.size().height()),
        &mut out,
    );
    Ok(out)
}

/// The training loss per epoch of runs (each (name, (epoch, mean loss) points)), `loss` naming it
/// ("Contrastive", "Cross-entropy").
pub fn loss_chart(runs: &[(String, Vec<(usize, f64)>)], loss: &str) -> LineChart {
    LineChart {
        title: format!("{loss} loss per epoch"),
        x_label: "epoch".to_string(),
        y_label: format!("{} loss (mean over the epoch)", loss.to_lowercase()),
        integer_x: true,
        y_range: None,
        legend: Corner::UpperRight,
        series: runs
            .iter()
            .map(|(name, losses)| Series {
                name: name.clone(),
                points: losses.iter().map(|&(e, l)| (e as f64, l)).collect(),
            })
            .collect(),
    }
}

/// The error CDF of each group (a lighting condition, or a descriptor): x the position error in metres,
/// y the share of the queries with that error or less.
pub fn error_cdf(title: &str, groups: &[(String, Vec<f64>)]) -> LineChart {
    LineChart {
        title: title.to_string(),
        x_label: "position error (m)".to_string(),
        y_label: "share of queries (error ≤ x)".to_string(),
        integer_x: false,
        y_range: Some((0.0, 1.0)),
        legend: Corner::LowerRight,
        series: groups
            .iter()
            .map(|(name, errors)| {
                let mut e: Vec<f64> = errors.iter().copied().filter(|v| v.is_finite()).collect();
                e.sort_by(f64::total_cmp);
                let n = e.len().max(1) as f64;
                let mut points = vec![(0.0, 0.0)];
                for (i, &v) in e.iter().enumerate() {
                    // A step: the share rises at each error.
                    points.push((v, i as f64 / n));
                    points.push((v, (i + 1) as f64 / n));
                }
                Series {
                    name: name.clone(),
                    points,
                }
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chart() -> LineChart {
        loss_chart(
            &[
                ("first run".into(), vec![(1, 0.9), (2, 0.5), (3, 0.4)]),
                ("second run".into(), vec![(1, 0.8), (2, 0.6), (3, 0.3)]),
            ],
            "Contrastive",
        )
    }

    #[test]
    fn a_chart_has_its_title_axes_legend_and_integer_epochs() {
        let svg = chart().svg().unwrap();
        for text in [
            "Contrastive loss per epoch",
            "epoch",
            "contrastive loss",
            "first run",
            "second run",
        ] {
            assert!(svg.contains(text), "{text} missing");
        }
        // Whole epochs only on the x axis.
        assert!(
            !svg.contains(">\n1.5\n<") && svg.contains(">\n2\n<"),
            "{svg}"
        );
        assert!(svg.contains(FAMILY));
    }

    #[test]
    fn text_that_fits_is_found_inside_and_text_that_does_not_outside() {
        assert_eq!(
            texts_outside(&chart().svg().unwrap()).unwrap(),
            Vec::<String>::new()
        );
        let long = LineChart {
            title:
                "a title far too long for any chart of this width to hold on one line, however set"
                    .repeat(2),
            ..chart()
        };
        let outside = texts_outside(&long.svg().unwrap()).unwrap();
        assert_eq!(outside.len(), 1, "{outside:?}");
        assert!(outside[0].contains("a title far too long"));
    }

    #[test]
    fn the_png_is_the_svg_with_its_text_drawn() {
        let img = chart().png().unwrap();
        assert_eq!(img.dimensions(), SIZE);
        // The title's glyphs are dark pixels in the top band, which is white without text.
        let dark = (0..30)
            .flat_map(|y| (0..SIZE.0).map(move |x| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|&c| c < 100))
            .count();
        assert!(dark > 100, "{dark} dark pixels in the title band");
    }
}

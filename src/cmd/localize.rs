//! `coldforge localize`: global localization of test sets against the visual map, for trained models and
//! the paper's HOG and gist baselines side by side.

use crate::cli::args::{DeviceArg, parse_size};
use crate::cli::{GlobalArgs, print_json};
use clap::Args;
use coldforge::localize::metrics::Summary;
use coldforge::localize::run::{self, LocalizeReport, Options};
use coldforge::omni::{Calibration, Filter, FrameUnwrapper};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Global localization: describe every map and test image, take each query's nearest map descriptor
/// (kiddo's k-d tree, exact) and its pose as the estimate, and report the position error (mean, median,
/// 90th percentile), the share retrieved in the right room and Recall@1 %, per test set, per lighting
/// condition, per room and overall. Several models and baselines in one run are reported side by side.
#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  coldforge localize --model runs/vgg16 --descriptor hog,gist --map pano/map.csv \\\n      --test pano/test1_cloudy.csv pano/test2_night.csv pano/test3_sunny.csv --out loc\n  coldforge localize --descriptor hog --calib calib.json --map sets/map.csv --test sets/test1_cloudy.csv --out loc\n\n\
Sets are panorama manifests (`coldforge unwrap --manifest`) or, with --calib, set manifests of omni frames \
(unwrapped in memory). Writes DIR/localize.json, DIR/queries.csv, DIR/building-METHOD.png and \
DIR/cdf-METHOD.png (docs/localize.md)."
)]
pub struct LocalizeArgs {
    /// A trained run folder (`coldforge train --out`); repeat for several.
    #[arg(long, value_name = "RUNDIR")]
    pub model: Vec<PathBuf>,
    /// A baseline descriptor: hog, gist, or cnn (a room classifier given with --model, described by its
    /// penultimate layer: the paper's single-CNN baseline); repeat or separate with commas.
    #[arg(long, value_name = "NAME", value_delimiter = ',')]
    pub descriptor: Vec<String>,
    /// The visual map.
    #[arg(long, value_name = "CSV")]
    pub map: PathBuf,
    /// Test sets (each reported on its own, and together).
    #[arg(long, value_name = "CSV", num_args = 1.., required = true)]
    pub test: Vec<PathBuf>,
    /// A calibration (or synth.json) to unwrap set manifests of omni frames in memory.
    #[arg(long, value_name = "FILE")]
    pub calib: Option<PathBuf>,
    /// Panorama size for --calib.
    #[arg(long, default_value = "128x512", value_name = "HxW", value_parser = crate::cli::args::size_value)]
    pub size: String,
    /// The building's synth.json, for room outlines in the picture (default: a synth.json in a folder above
    /// the map's images, else the poses only).
    #[arg(long, value_name = "FILE")]
    pub building: Option<PathBuf>,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Where the models run (cuda and wgpu need a build with that cargo feature).
    #[arg(long, value_enum, default_value = "cpu")]
    pub device: DeviceArg,
}

/// Runs `localize`.
pub fn run(args: &LocalizeArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let unwrapper = match &args.calib {
        Some(path) => {
            let (h, w) = parse_size(&args.size)?;
            let calib = Calibration::load(path)?.resized(h, w);
            if let Some(warning) = calib.low_confidence_warning(path) {
                eprintln!("warning: {}", crate::cli::phrased(&warning));
            }
            Some(Arc::new(FrameUnwrapper::new(calib, Filter::Bilinear)))
        }
        None => None,
    };
    let options = Options {
        models: args.model.clone(),
        descriptors: args.descriptor.clone(),
        map: args.map.clone(),
        tests: args.test.clone(),
        unwrapper,
        building: args.building.clone(),
        out: args.out.clone(),
        device: args.device.into(),
    };
    let report = run::run(&options, &global.bars())?;
    for warning in &report.warnings {
        eprintln!("warning: {}", crate::cli::phrased(warning));
    }
    if global.json {
        return print_json(&report);
    }
    if !global.quiet {
        print_report(&report, &args.out);
    }
    Ok(())
}

fn print_report(report: &LocalizeReport, out: &Path) {
    let m = |v: f64| format!("{v:.4} m");
    let pct = |v: f64| format!("{:.1} %", 100.0 * v);
    println!(
        "map {}: {} images; Recall@1 % looks at the {} nearest descriptors",
        report.map.name, report.map.images, report.recall_depth
    );
    for method in &report.methods {
        println!(
            "\n{} — {}; {} values per descriptor, map descriptors {}, {:.1} s",
            method.name,
            method.description,
            method.descriptor_size,
            method.map_descriptors,
            method.seconds
        );
        println!("| test set | queries | mean error | median | p90 | right room | Recall@1 % |");
        println!("|---|---|---|---|---|---|---|");
        let line = |name: &str, s: &Summary| {
            println!(
                "| {name} | {} | {} | {} | {} | {} | {} |",
                s.queries,
                m(s.mean_error_m),
                m(s.median_error_m),
                m(s.p90_error_m),
                pct(s.room_share),
                pct(s.recall_at_1pct)
            );
        };
        for t in &method.tests {
            line(&t.name, &t.all);
        }
        line("all", &method.overall);
    }
    // The paper's comparison table: mean error per lighting condition.
    let conditions: Vec<&String> = report
        .methods
        .first()
        .map(|m| m.conditions.keys().collect())
        .unwrap_or_default();
    let title = |c: &str| {
        let mut t = c.to_string();
        if let Some(f) = t.get_mut(..1) {
            f.make_ascii_uppercase();
        }
        format!("{t} Error")
    };
    println!("\nmean position error (the layout of the paper's comparison table)");
    let heads: Vec<String> = conditions.iter().map(|c| title(c)).collect();
    println!("| Descriptor | Global Error | {} |", heads.join(" | "));
    println!("|---|---|{}", "---|".repeat(conditions.len()));
    for method in &report.methods {
        let cells: Vec<String> = conditions
            .iter()
            .map(|c| {
                method
                    .conditions
                    .get(*c)
                    .map_or("—".into(), |s| m(s.mean_error_m))
            })
            .collect();
        println!(
            "| {} | {} | {} |",
            method.name,
            m(method.overall.mean_error_m),
            cells.join(" | ")
        );
    }
    println!("\nper room: mean error / right room");
    let names: Vec<&str> = report.methods.iter().map(|m| m.name.as_str()).collect();
    println!("| room | queries | {} |", names.join(" | "));
    println!("|---|---|{}", "---|".repeat(names.len()));
    if let Some(first) = report.methods.first() {
        for (room, s) in &first.rooms {
            let cells: Vec<String> = report
                .methods
                .iter()
                .map(|mm| {
                    mm.rooms.get(room).map_or("—".into(), |r| {
                        format!("{} / {}", m(r.mean_error_m), pct(r.room_share))
                    })
                })
                .collect();
            println!("| {room} | {} | {} |", s.queries, cells.join(" | "));
        }
    }
    println!(
        "\nwritten: {} · {} · building-*.png · cdf-*.png",
        out.join("localize.json").display(),
        out.join("queries.csv").display()
    );
}

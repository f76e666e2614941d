//! `coldforge localize`: global localization of test sets against the visual map, for trained models and
//! the paper's HOG and gist baselines side by side.

use crate::cli::GlobalArgs;
use anyhow::{Context, bail};
use clap::Args;
use coldforge::localize::describe::{Method, Origin};
use coldforge::localize::knn::MapIndex;
use coldforge::localize::metrics::{self, QueryResult, SetSummary, Summary};
use coldforge::localize::picture::{self, Building, Queries};
use coldforge::localize::places::{Place, PlaceSet, Unwrapping};
use coldforge::omni::calibration::Calibration;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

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
    #[arg(long, default_value = "128x512", value_name = "HxW")]
    pub size: String,
    /// The building's synth.json, for room outlines in the picture (default: a synth.json in a folder above
    /// the map's images, else the poses only).
    #[arg(long, value_name = "FILE")]
    pub building: Option<PathBuf>,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// The columns of queries.csv.
pub const QUERY_COLUMNS: [&str; 17] = [
    "method",
    "test_set",
    "query_key",
    "query_room",
    "condition",
    "query_x",
    "query_y",
    "retrieved_key",
    "retrieved_room",
    "retrieved_x",
    "retrieved_y",
    "error_m",
    "same_room",
    "descriptor_distance",
    "nearest_key",
    "nearest_m",
    "recall_hit",
];

#[derive(Serialize)]
struct SetInfo {
    name: String,
    path: PathBuf,
    images: usize,
    rooms: BTreeMap<String, usize>,
}

#[derive(Serialize)]
struct MethodReport {
    name: String,
    description: String,
    descriptor_size: usize,
    /// "computed" or "cached", for the map.
    map_descriptors: String,
    seconds: f64,
    overall: Summary,
    conditions: BTreeMap<String, Summary>,
    rooms: BTreeMap<String, Summary>,
    tests: Vec<SetSummary>,
}

#[derive(Serialize)]
struct Report {
    format: &'static str,
    map: SetInfo,
    tests: Vec<SetInfo>,
    recall_depth: usize,
    building: Option<PathBuf>,
    methods: Vec<MethodReport>,
}

fn info(set: &PlaceSet) -> SetInfo {
    SetInfo {
        name: set.name.clone(),
        path: set.path.clone(),
        images: set.len(),
        rooms: set
            .room_counts()
            .into_iter()
            .map(|(r, n)| (r.to_string(), n))
            .collect(),
    }
}

/// The synth.json of a synthetic building the map's images live in: searched in the folders above the first
/// map image (a set manifest of omni frames points into the building's tree).
fn find_synth(map: &PlaceSet) -> Option<PathBuf> {
    let first = map.file(0).canonicalize().ok()?;
    first
        .ancestors()
        .skip(1)
        .take(8)
        .map(|d| d.join("synth.json"))
        .find(|p| p.is_file())
}

/// A query's lighting condition as the reports group it ("unknown" when its manifest has none).
fn condition_label(p: &Place) -> &str {
    if p.condition.is_empty() {
        "unknown"
    } else {
        &p.condition
    }
}

/// A method name as a file-name part (`building-PART.png`).
pub fn file_part(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Runs `localize`.
pub fn run(args: &LocalizeArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    if args.model.is_empty() && args.descriptor.is_empty() {
        bail!("nothing to localize with: give --model RUNDIR and/or --descriptor hog,gist");
    }
    let unwrapping = match &args.calib {
        Some(path) => {
            let (h, w) = super::parse_size(&args.size)?;
            Some(Unwrapping::new(&Calibration::load(path)?, h, w))
        }
        None => None,
    };
    let map = PlaceSet::read(&args.map, unwrapping.as_ref())?;
    if map.is_empty() {
        bail!(
            "the map {} has no images: localization needs at least one map image (is it the set you meant?)",
            args.map.display()
        );
    }
    let mut tests = Vec::with_capacity(args.test.len());
    for path in &args.test {
        let set = PlaceSet::read(path, unwrapping.as_ref())?;
        if set.is_empty() {
            bail!("the test set {} has no images", path.display());
        }
        if let Some(other) = tests.iter().find(|t: &&PlaceSet| t.name == set.name) {
            bail!(
                "two test sets are named {} ({} and {}): their rows would mix in the report; rename one",
                set.name,
                other.path.display(),
                path.display()
            );
        }
        metrics::check_rooms(&map.places, &set.places, &path.display().to_string())?;
        tests.push(set);
    }
    let (building_file, building) = match &args.building {
        Some(p) => (Some(p.clone()), Some(Building::from_synth(p)?)),
        // A synth.json found by looking around is used only when it reads as one.
        None => match find_synth(&map).map(|p| (Building::from_synth(&p), p)) {
            Some((Ok(b), p)) => (Some(p), Some(b)),
            _ => (None, None),
        },
    };
    let cnn = args.descriptor.iter().any(|d| d.trim() == "cnn");
    let mut methods = Vec::new();
    for dir in &args.model {
        let m = Method::model(dir)?;
        if m.is_classifier() && !cnn {
            bail!(
                "{} is a room classifier (`coldforge train --objective classify`): add --descriptor cnn to describe with its penultimate layer",
                dir.display()
            );
        }
        methods.push(m);
    }
    if cnn && !methods.iter().any(Method::is_classifier) {
        bail!(
            "--descriptor cnn describes with a room classifier's penultimate layer: give its run folder with --model (train one with `coldforge train --objective classify --arch alexnet`)"
        );
    }
    for name in args
        .descriptor
        .iter()
        .map(|d| d.trim())
        .filter(|d| *d != "cnn")
    {
        methods.push(Method::baseline(name)?);
    }
    for (i, m) in methods.iter().enumerate() {
        if methods[..i].iter().any(|o| o.name() == m.name()) {
            bail!(
                "two methods are named {}: give each model its own run folder name",
                m.name()
            );
        }
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;

    let mut rows: Vec<Vec<String>> = Vec::new();
    let mut reports = Vec::with_capacity(methods.len());
    for method in &methods {
        let started = Instant::now();
        let describe = |set: &PlaceSet| -> anyhow::Result<(Vec<Vec<f32>>, Origin)> {
            let bar = coldforge::progress::bar(
                set.len() as u64,
                &format!("{} {}", method.name(), set.name),
                global.quiet,
            );
            let r = method.describe_cached(set, &|n| bar.inc(n as u64))?;
            bar.finish_and_clear();
            Ok(r)
        };
        let (map_desc, origin) = describe(&map)?;
        let index = MapIndex::new(&map_desc)
            .with_context(|| format!("{}: the map's descriptors", method.name()))?;
        let mut results: Vec<Vec<QueryResult>> = Vec::with_capacity(tests.len());
        for set in &tests {
            let (desc, _) = describe(set)?;
            results.push(
                metrics::localize(&index, &map.places, &set.places, &desc)
                    .with_context(|| format!("{} on {}", method.name(), set.name))?,
            );
        }
        let seconds = started.elapsed().as_secs_f64();
        reports.push(summarise(
            method,
            &tests,
            &results,
            &origin,
            index.dim(),
            seconds,
        ));
        for (set, rs) in tests.iter().zip(&results) {
            for r in rs {
                rows.push(query_row(method.name(), &map, set, r));
            }
        }
        draw(
            method.name(),
            building.as_ref(),
            &map,
            &tests,
            &results,
            &args.out,
        )?;
    }
    coldforge::manifest::write_csv(&args.out.join("queries.csv"), &QUERY_COLUMNS, rows)?;
    let report = Report {
        format: "coldforge-localize/1",
        map: info(&map),
        tests: tests.iter().map(info).collect(),
        recall_depth: metrics::recall_depth(map.len()),
        building: building_file,
        methods: reports,
    };
    coldforge::train::run::write_json(&args.out.join("localize.json"), &report)?;
    if global.json {
        return super::print_json(&report);
    }
    if !global.quiet {
        print_report(&report, &args.out);
    }
    Ok(())
}

fn summarise(
    method: &Method,
    tests: &[PlaceSet],
    results: &[Vec<QueryResult>],
    origin: &Origin,
    dim: usize,
    seconds: f64,
) -> MethodReport {
    let all: Vec<(&QueryResult, &Place)> = tests
        .iter()
        .zip(results)
        .flat_map(|(set, rs)| rs.iter().map(move |r| (r, &set.places[r.query])))
        .collect();
    let mut conditions: BTreeMap<String, Vec<&QueryResult>> = BTreeMap::new();
    let mut rooms: BTreeMap<String, Vec<&QueryResult>> = BTreeMap::new();
    for &(r, p) in &all {
        conditions
            .entry(condition_label(p).to_string())
            .or_default()
            .push(r);
        rooms.entry(p.room.clone()).or_default().push(r);
    }
    MethodReport {
        name: method.name().to_string(),
        description: method.describe_self(),
        descriptor_size: dim,
        map_descriptors: match origin {
            Origin::Cached(_) => "cached".into(),
            Origin::Computed(_) => "computed".into(),
        },
        seconds,
        overall: Summary::of(all.iter().map(|a| a.0)),
        conditions: conditions
            .into_iter()
            .map(|(c, rs)| (c, Summary::of(rs)))
            .collect(),
        rooms: rooms
            .into_iter()
            .map(|(c, rs)| (c, Summary::of(rs)))
            .collect(),
        tests: tests
            .iter()
            .zip(results)
            .map(|(set, rs)| SetSummary::of(&set.name, &set.places, rs))
            .collect(),
    }
}

fn query_row(method: &str, map: &PlaceSet, set: &PlaceSet, r: &QueryResult) -> Vec<String> {
    let (q, m, n) = (
        &set.places[r.query],
        &map.places[r.retrieved],
        &map.places[r.nearest],
    );
    vec![
        method.to_string(),
        set.name.clone(),
        q.key.clone(),
        q.room.clone(),
        q.condition.clone(),
        q.x.to_string(),
        q.y.to_string(),
        m.key.clone(),
        m.room.clone(),
        m.x.to_string(),
        m.y.to_string(),
        r.error_m.to_string(),
        r.same_room.to_string(),
        r.descriptor_distance.to_string(),
        n.key.clone(),
        r.nearest_m.to_string(),
        r.recall_hit.to_string(),
    ]
}

fn draw(
    method: &str,
    building: Option<&Building>,
    map: &PlaceSet,
    tests: &[PlaceSet],
    results: &[Vec<QueryResult>],
    out: &Path,
) -> anyhow::Result<()> {
    let queries: Vec<Queries<'_>> = tests
        .iter()
        .zip(results)
        .map(|(set, rs)| Queries {
            places: &set.places,
            results: rs,
        })
        .collect();
    let names: Vec<&str> = tests.iter().map(|t| t.name.as_str()).collect();
    let title = format!("{method}: {} against {}", names.join(", "), map.name);
    let img = picture::building_map(building, &map.places, &queries, &title);
    let path = out.join(format!("building-{}.png", file_part(method)));
    img.save(&path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    let mut groups: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for (set, rs) in tests.iter().zip(results) {
        for r in rs {
            groups
                .entry(condition_label(&set.places[r.query]).to_string())
                .or_default()
                .push(r.error_m);
        }
    }
    let img = picture::error_cdf(&groups, &format!("{method}: error CDF"));
    let path = out.join(format!("cdf-{}.png", file_part(method)));
    img.save(&path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

fn print_report(report: &Report, out: &Path) {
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

//! The localization pipeline behind `coldforge localize`: read the map and test sets, describe them with
//! every method (trained models and baselines), localize each query, and write `localize.json`,
//! `queries.csv` and the pictures. The report is typed ([`LocalizeReport`]), so that the command prints it and the
//! demo's report reads it by field.

use super::describe::{Method, Origin};
use super::knn::MapIndex;
use super::metrics::{self, QueryResult, SetSummary, Summary};
use super::picture::{self, Building, Queries};
use super::places::{Place, PlaceSet};
use crate::omni::frames::FrameUnwrapper;
use crate::progress::Progress;
use crate::train::backend::Compute;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// The format tag of `localize.json`.
pub use crate::formats::LOCALIZE as FORMAT;

/// What to localize, with what, and where to write.
#[derive(Clone, Default)]
pub struct Options {
    /// Trained run folders (`coldforge train --out`).
    pub models: Vec<PathBuf>,
    /// Baseline descriptors: `hog`, `gist`, `cnn` (a room classifier among `models`).
    pub descriptors: Vec<String>,
    /// The visual map's manifest.
    pub map: PathBuf,
    /// The test sets' manifests.
    pub tests: Vec<PathBuf>,
    /// Unwraps set manifests of omni frames in memory.
    pub unwrapper: Option<Arc<FrameUnwrapper>>,
    /// The building's synth.json, for room outlines (None: searched above the map's images).
    pub building: Option<PathBuf>,
    /// Output folder.
    pub out: PathBuf,
    /// Where the models run.
    pub device: Compute,
}

/// Position errors grouped: (group, (subgroup, errors in metres)), in the order they first appear.
pub type GroupedErrors = Vec<(String, Vec<(String, Vec<f64>)>)>;

/// The position errors of queries.csv by lighting condition, and in each by method (both in the order
/// they first appear): what the charts of every descriptor per condition plot.
///
/// # Errors
/// An unreadable file, or a row without its method, condition or a numeric error (naming the row).
pub fn errors_by_condition(path: &Path) -> Result<GroupedErrors> {
    let mut reader = csv::Reader::from_path(path)
        .map_err(|e| Error::invalid(format!("{}: {e}", path.display())))?;
    let headers = reader
        .headers()
        .map_err(|e| Error::invalid(format!("{}: {e}", path.display())))?
        .clone();
    let column = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| Error::invalid(format!("{}: no `{name}` column", path.display())))
    };
    let (method, condition, error) = (column("method")?, column("condition")?, column("error_m")?);
    let mut out: GroupedErrors = Vec::new();
    for (i, row) in reader.records().enumerate() {
        let row =
            row.map_err(|e| Error::invalid(format!("{} row {}: {e}", path.display(), i + 2)))?;
        let field = |c: usize| row.get(c).unwrap_or("");
        let e: f64 = field(error).parse().map_err(|_| {
            Error::invalid(format!(
                "{} row {}: error_m `{}` is not a number",
                path.display(),
                i + 2,
                field(error)
            ))
        })?;
        let cond = match out.iter().position(|(c, _)| c == field(condition)) {
            Some(k) => k,
            None => {
                out.push((field(condition).to_string(), Vec::new()));
                out.len() - 1
            }
        };
        let methods = &mut out[cond].1;
        match methods.iter_mut().find(|(m, _)| m == field(method)) {
            Some((_, errors)) => errors.push(e),
            None => methods.push((field(method).to_string(), vec![e])),
        }
    }
    Ok(out)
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

/// A map or test set as the report names it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetInfo {
    /// The set's name.
    pub name: String,
    /// Its manifest.
    pub path: PathBuf,
    /// Its images.
    pub images: usize,
    /// Images per room.
    pub rooms: BTreeMap<String, usize>,
}

/// One method's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodReport {
    /// Its name in tables (a model's run folder name, `hog`, `gist`).
    pub name: String,
    /// What it is, in a phrase.
    pub description: String,
    /// Values per descriptor.
    pub descriptor_size: usize,
    /// "computed" or "cached", for the map.
    pub map_descriptors: String,
    /// Seconds it took (describing and localizing).
    pub seconds: f64,
    /// Every query of every test set.
    pub overall: Summary,
    /// Per lighting condition.
    pub conditions: BTreeMap<String, Summary>,
    /// Per room of the query.
    pub rooms: BTreeMap<String, Summary>,
    /// Per test set.
    pub tests: Vec<SetSummary>,
}

/// `localize.json` (`schemas/localize.schema.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LocalizeReport {
    /// [`FORMAT`].
    pub format: String,
    /// The visual map.
    pub map: SetInfo,
    /// The test sets.
    pub tests: Vec<SetInfo>,
    /// How many nearest descriptors Recall@1 % looks at.
    pub recall_depth: usize,
    /// The synth.json whose floor plan the pictures draw, if any.
    pub building: Option<PathBuf>,
    /// Each method's figures, in the order given.
    pub methods: Vec<MethodReport>,
    /// What the sets call for saying ([`overlaps`]): test sets that share images, test images that are
    /// map images. Empty (and absent in the file) when there is nothing to say.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

impl LocalizeReport {
    /// Reads a `localize.json`, checking its format tag.
    ///
    /// # Errors
    /// An unreadable file, not this format.
    pub fn read(path: &Path) -> Result<LocalizeReport> {
        let report: LocalizeReport = crate::files::read_json(path)?;
        crate::formats::check_readable(
            path,
            &report.format,
            FORMAT,
            crate::formats::LOCALIZE_OLDER,
        )?;
        Ok(report)
    }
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

/// The map and the test sets, read and checked against each other.
fn read_sets(opts: &Options) -> Result<(PlaceSet, Vec<PlaceSet>)> {
    let map = PlaceSet::read(&opts.map, opts.unwrapper.as_ref())?;
    if map.is_empty() {
        return Err(Error::invalid(format!(
            "the map {} has no images: localization needs at least one map image (is it the set you meant?)",
            opts.map.display()
        )));
    }
    let mut tests: Vec<PlaceSet> = Vec::with_capacity(opts.tests.len());
    for path in &opts.tests {
        let set = PlaceSet::read(path, opts.unwrapper.as_ref())?;
        if set.is_empty() {
            return Err(Error::invalid(format!(
                "the test set {} has no images",
                path.display()
            )));
        }
        if let Some(other) = tests.iter().find(|t| t.name == set.name) {
            return Err(Error::invalid(format!(
                "two test sets are named {} ({} and {}): their rows would mix in the report; rename one",
                set.name,
                other.path.display(),
                path.display()
            )));
        }
        metrics::check_rooms(&map.places, &set.places, &path.display().to_string())?;
        tests.push(set);
    }
    Ok((map, tests))
}

/// The methods, models first, then the baselines in the order given; names must differ.
fn methods(opts: &Options) -> Result<Vec<Method>> {
    let cnn = opts.descriptors.iter().any(|d| d.trim() == "cnn");
    let mut methods = Vec::new();
    for dir in &opts.models {
        let m = Method::model(dir, opts.device)?;
        if m.is_classifier() && !cnn {
            return Err(Error::invalid(format!(
                "{} is a room classifier (`coldforge train --objective classify`): add ⟨descriptor⟩ cnn to describe with its penultimate layer",
                dir.display()
            )));
        }
        methods.push(m);
    }
    if cnn && !methods.iter().any(Method::is_classifier) {
        return Err(Error::invalid(
            "⟨descriptor⟩ cnn describes with a room classifier's penultimate layer: give its run folder with ⟨model⟩ (train one with `coldforge train --objective classify --arch alexnet`)",
        ));
    }
    for name in opts
        .descriptors
        .iter()
        .map(|d| d.trim())
        .filter(|d| *d != "cnn")
    {
        methods.push(Method::baseline(name)?);
    }
    for (i, m) in methods.iter().enumerate() {
        if methods[..i].iter().any(|o| o.name() == m.name()) {
            return Err(Error::invalid(format!(
                "two methods are named {}: give each model its own run folder name",
                m.name()
            )));
        }
    }
    Ok(methods)
}

/// Runs the localization and writes `localize.json`, `queries.csv`, `building-METHOD.png` and
/// `cdf-METHOD.png` into `opts.out`.
///
/// # Errors
/// Nothing to localize with; a bad or empty set; a test room the map lacks; two sets or methods of one
/// name; an image that cannot be loaded; a write failure.
pub fn run(opts: &Options, progress: &dyn Progress) -> Result<LocalizeReport> {
    if opts.models.is_empty() && opts.descriptors.is_empty() {
        return Err(Error::invalid(
            "nothing to localize with: give ⟨model⟩ RUNDIR and/or ⟨descriptor⟩ hog,gist",
        ));
    }
    let (map, tests) = read_sets(opts)?;
    let warnings = overlaps(&map, &tests);
    let (building_file, building) = match &opts.building {
        Some(p) => (Some(p.clone()), Some(Building::from_synth(p)?)),
        // A synth.json found by looking around is used only when it reads as one.
        None => match find_synth(&map).map(|p| (Building::from_synth(&p), p)) {
            Some((Ok(b), p)) => (Some(p), Some(b)),
            _ => (None, None),
        },
    };
    let methods = methods(opts)?;
    crate::files::create_dir(&opts.out)?;
    remove_stale_pictures(&opts.out, &methods)?;

    let mut rows: Vec<Vec<String>> = Vec::new();
    let mut reports = Vec::with_capacity(methods.len());
    for method in &methods {
        let started = Instant::now();
        let (map_desc, origin) = method.describe_cached(&map, progress)?;
        let index = MapIndex::new(&map_desc)
            .map_err(|e| e.context(format!("{}: the map's descriptors", method.name())))?;
        let mut results: Vec<Vec<QueryResult>> = Vec::with_capacity(tests.len());
        for set in &tests {
            let (desc, _) = method.describe_cached(set, progress)?;
            results.push(
                metrics::localize(&index, &map.places, &set.places, &desc)
                    .map_err(|e| e.context(format!("{} on {}", method.name(), set.name)))?,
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
            &opts.out,
        )?;
    }
    crate::manifest::write_csv(&opts.out.join("queries.csv"), &QUERY_COLUMNS, rows)?;
    let report = LocalizeReport {
        format: FORMAT.into(),
        map: info(&map),
        tests: tests.iter().map(info).collect(),
        recall_depth: metrics::recall_depth(map.len()),
        building: building_file,
        methods: reports,
        warnings,
    };
    crate::files::write_json(&opts.out.join("localize.json"), &report)?;
    Ok(report)
}

/// A rerun into a folder with other methods: the pictures of the methods the last run's localize.json
/// names and this run does not are removed, so the folder's pictures are its report's.
fn remove_stale_pictures(out: &Path, methods: &[Method]) -> Result<()> {
    let Ok(old) = LocalizeReport::read(&out.join("localize.json")) else {
        return Ok(());
    };
    for m in old.methods {
        if methods.iter().any(|now| now.name() == m.name) {
            continue;
        }
        for kind in ["building", "cdf"] {
            let stale = out.join(format!("{kind}-{}.png", file_part(&m.name)));
            if stale.is_file() {
                std::fs::remove_file(&stale).map_err(|e| Error::io(&stale, e))?;
            }
        }
    }
    Ok(())
}

/// What the caller should be told about the sets (printed as warnings): test sets that share images
/// (counted once in the overall, per-condition and per-room figures), and test images that are also
/// map images (they find themselves: not held out).
pub fn overlaps(map: &PlaceSet, tests: &[PlaceSet]) -> Vec<String> {
    use std::collections::HashSet;
    fn keys(s: &PlaceSet) -> HashSet<&str> {
        s.places.iter().map(|p| p.key.as_str()).collect()
    }
    let map_keys = keys(map);
    let mut out = Vec::new();
    for (i, a) in tests.iter().enumerate() {
        let a_keys = keys(a);
        let in_map = a_keys.intersection(&map_keys).count();
        if in_map > 0 {
            out.push(format!(
                "test set {} shares {in_map} of its {} images with the map {}: those queries find themselves (error 0), so it is not a held-out test set",
                a.name,
                a.len(),
                map.name
            ));
        }
        for b in &tests[i + 1..] {
            let shared = a_keys.intersection(&keys(b)).count();
            if shared > 0 {
                out.push(format!(
                    "test sets {} and {} share {shared} images: the overall, per-condition and per-room figures count each once, each set's own row counts them",
                    a.name, b.name
                ));
            }
        }
    }
    out
}

fn summarise(
    method: &Method,
    tests: &[PlaceSet],
    results: &[Vec<QueryResult>],
    origin: &Origin,
    dim: usize,
    seconds: f64,
) -> MethodReport {
    // Each query image once, however many of the test sets hold it (the per-set rows count it in each).
    let mut seen = std::collections::HashSet::new();
    let all: Vec<(&QueryResult, &Place)> = tests
        .iter()
        .zip(results)
        .flat_map(|(set, rs)| rs.iter().map(move |r| (r, &set.places[r.query])))
        .filter(|(_, p)| seen.insert(p.key.as_str()))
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
) -> Result<()> {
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
    crate::image_io::save_by_extension(&img, &path)?;
    let mut groups: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for (set, rs) in tests.iter().zip(results) {
        for r in rs {
            groups
                .entry(condition_label(&set.places[r.query]).to_string())
                .or_default()
                .push(r.error_m);
        }
    }
    let groups: Vec<(String, Vec<f64>)> = groups.into_iter().collect();
    let title = format!("{method}: error CDF per lighting condition");
    crate::chart::error_cdf(&title, &groups)
        .save_png(&out.join(format!("cdf-{}.png", file_part(method))))
}

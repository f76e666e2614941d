//! `coldforge demo`: the whole pipeline at a reduced size — every stage's output exists and validates, the
//! report loads in a real headless browser with every image, the listed commands reproduce the outputs
//! byte for byte, and reruns reuse what is finished.

use crate::util::{Workdir, assert_schema_valid, csv_rows_as_json, tool_or_skip};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

/// The demo at the test's size: the default building (scale 0.1), one short epoch of each network.
const DEMO: [&str; 9] = [
    "demo",
    "--out",
    "d",
    "--epochs",
    "1",
    "--pairs-per-epoch",
    "160",
    "--classifier-epochs",
    "1",
];

fn json(path: &Path) -> Value {
    serde_json::from_slice(
        &std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap()
}

fn validate_csv(path: &Path, schema: &str) -> usize {
    let rows = csv_rows_as_json(path, schema);
    assert!(!rows.is_empty(), "{} has no rows", path.display());
    for row in &rows {
        assert_schema_valid(schema, row);
    }
    rows.len()
}

/// One text of an inline SVG chart: whether it is turned (the y axis label), and its content.
#[derive(Debug)]
struct ChartText {
    rotated: bool,
    text: String,
}

/// An inline SVG chart of the report: its document and its texts, in order.
#[derive(Debug)]
struct Chart {
    svg: String,
    texts: Vec<ChartText>,
}

/// Every inline `<svg>` of a page, with its texts (as plotters writes them: one `<text …>` element a
/// text, its content on the lines inside).
fn charts(html: &str) -> Vec<Chart> {
    html.split("<svg ")
        .skip(1)
        .map(|svg| {
            let svg = &svg[..svg.find("</svg>").expect("a closed svg")];
            let texts = svg
                .split("<text ")
                .skip(1)
                .map(|t| {
                    let tag = &t[..t.find('>').unwrap()];
                    let body = &t[t.find('>').unwrap() + 1..t.find("</text>").unwrap()];
                    ChartText {
                        rotated: tag.contains("rotate("),
                        text: body
                            .trim()
                            .replace("&amp;", "&")
                            .replace("&lt;", "<")
                            .replace("&gt;", ">"),
                    }
                })
                .collect();
            Chart {
                svg: format!("<svg {svg}</svg>"),
                texts,
            }
        })
        .collect()
}

/// Loads the page in headless chromium and returns the text of its page check, or None when no browser is
/// installed (CI sets COLDFORGE_REQUIRE_BROWSER=1, so there a missing browser fails).
fn page_check(page: &Path) -> Option<String> {
    let browser = ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|b| Command::new(b).arg("--version").output().is_ok());
    if !tool_or_skip(
        "browser",
        browser.is_some(),
        "a headless browser for the page check; Debian: apt-get install chromium",
    ) {
        return None;
    }
    let browser = browser.unwrap();
    let url = format!("file://{}", page.canonicalize().unwrap().display());
    let out = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-logging=stderr",
            "--virtual-time-budget=10000",
            "--dump-dom",
            &url,
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{browser} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("Uncaught"), "script errors: {stderr}");
    let dom = String::from_utf8(out.stdout).unwrap();
    let start = dom.rfind("page check: ").expect("the page check ran");
    Some(dom[start..start + dom[start..].find('<').unwrap()].to_string())
}

#[test]
fn the_demo_runs_end_to_end_and_its_commands_reproduce_it() {
    let wd = Workdir::new();
    let out = wd.ok(&DEMO);
    for stage in [
        "synth",
        "ingest",
        "sets",
        "calibrate",
        "unwrap",
        "effects",
        "materialize",
        "pairs",
        "cell simple1-t1-classify-",
        "cell simple1-t1-pose-",
        "cell simple1-t2-places4m-",
        "cell simple1-t2-pose-",
        "cell simple1-cloudy-places4m-",
        "cell simple1-cloudy-pose-",
        "cell simple1-t1-places4m-",
        "localize",
    ] {
        assert_contains!(out, &format!("stage {stage}"));
    }
    // The paper-style tables end the run.
    assert_contains!(out, "| Network | Threshold | Global Test Accuracy |");
    assert_contains!(
        out,
        "| Descriptor | Global Error | Cloudy Error | Night Error | Sunny Error |"
    );
    assert_contains!(out, "| simple1-t1-pose-");
    // It says plainly where the learned descriptor stands against HOG and gist.
    assert_contains!(out, "Siamese: ahead of HOG and gist");
    assert_contains!(out, "not COLD results");

    // Every stage's output exists and validates against its schema.
    let d = wd.join("d");
    assert_schema_valid("synth.schema.json", &json(&d.join("building/synth.json")));
    validate_csv(&d.join("manifests/frames.csv"), "frames.schema.json");
    let sets = json(&d.join("sets/sets.json"));
    assert_schema_valid("sets.schema.json", &sets);
    assert_schema_valid("calibration.schema.json", &json(&d.join("calib.json")));
    for set in ["map", "test1_cloudy", "test2_night", "test3_sunny", "test4"] {
        assert!(d.join(format!("panoramas/{set}/panoramas.csv")).is_file());
    }
    let index = json(&d.join("shards/index.json"));
    assert_schema_valid("index.schema.json", &index);
    let sources = sets["sets"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "training2_source")
        .unwrap()["count"]
        .as_u64()
        .unwrap();
    assert_eq!(
        index["total"].as_u64().unwrap(),
        sources * 12,
        "the small plan's 12 variants"
    );
    validate_csv(&d.join("shards/sources.csv"), "sources.schema.json");
    assert_eq!(
        validate_csv(&d.join("eval-pairs.csv"), "pairs.schema.json"),
        7000
    );
    let experiment = json(&d.join("experiment.json"));
    let cells: Vec<String> = experiment["cells"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap().to_string())
        .collect();
    // Per training set, a place classifier and the Siamese network that starts from it (training set
    // 1's is the place-classifier row); then training set 1's room classifier, the CNN row.
    assert_eq!(cells.len(), 7, "{cells:?}");
    assert_eq!(
        json(&d.join("runs").join(&cells[0]).join("config.json"))["place_cell"],
        4.0
    );
    assert!(json(&d.join("runs").join(&cells[6]).join("config.json"))["place_cell"].is_null());
    let main = d.join("runs").join(&cells[1]);
    let config = json(&main.join("config.json"));
    assert_schema_valid("train-config.schema.json", &config);
    assert_eq!(config["model"]["arch"], "simple1");
    assert!(config["init"].as_str().unwrap().ends_with(&cells[0]));
    assert_schema_valid(
        "train-config.schema.json",
        &json(&d.join("runs").join(&cells[0]).join("config.json")),
    );
    assert_eq!(
        validate_csv(&main.join("metrics.csv"), "metrics.schema.json"),
        1
    );
    assert_schema_valid("eval.schema.json", &json(&main.join("eval.json")));
    assert_schema_valid("experiment.schema.json", &experiment);
    let loc = json(&d.join("localize/localize.json"));
    assert_schema_valid("localize.schema.json", &loc);
    let names: Vec<&str> = loc["methods"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    // Training set 1's place classifier, the three Siamese networks and the room classifier (the CNN
    // row), then the baselines.
    let mut want: Vec<&str> = vec![&cells[0], &cells[1], &cells[3], &cells[5], &cells[6]]
        .into_iter()
        .map(String::as_str)
        .collect();
    want.extend(["hog", "gist"]);
    assert_eq!(names, want);
    let conditions: Vec<&String> = loc["methods"][0]["conditions"]
        .as_object()
        .unwrap()
        .keys()
        .collect();
    assert_eq!(conditions, ["cloudy", "night", "sunny"]);
    validate_csv(&d.join("localize/queries.csv"), "queries.schema.json");

    // The report: every image it names exists, and a real browser shows them all with no script error.
    let html = std::fs::read_to_string(d.join("report.html")).unwrap();
    let images: Vec<&str> = html
        .split("<img src=\"")
        .skip(1)
        .map(|s| &s[..s.find('"').unwrap()])
        .collect();
    // The effects sheet and a building picture per method; the charts are inline SVG.
    assert_eq!(images.len(), 1 + 7, "{images:?}");
    for img in &images {
        assert!(d.join(img).is_file(), "{img}");
    }
    // The loss of every run in one chart per loss, and every descriptor's error CDF per condition: each
    // with its title, axis labels and a legend naming its lines, its text inside the picture.
    let charts = charts(&html);
    assert_eq!(charts.len(), 2 + 3, "{charts:?}");
    let titles: Vec<&str> = charts.iter().map(|c| c.texts[0].text.as_str()).collect();
    assert_eq!(
        titles,
        [
            "Contrastive loss per epoch",
            "Cross-entropy loss per epoch",
            "Position error under cloudy light, every descriptor",
            "Position error under night light, every descriptor",
            "Position error under sunny light, every descriptor",
        ]
    );
    let has = |c: &Chart, t: &str| c.texts.iter().any(|x| x.text == t);
    for (i, chart) in charts.iter().enumerate() {
        // The legend names each line by what it is and what it trained on.
        let (x_axis, lines): (&str, Vec<&str>) = match i {
            0 => (
                "epoch",
                vec![
                    "Siamese, training set 1",
                    "Siamese, training set 2",
                    "Siamese, cloudy images, no augmentation",
                ],
            ),
            1 => (
                "epoch",
                vec![
                    "4 m place classifier, training set 1",
                    "4 m place classifier, training set 2",
                    "4 m place classifier, cloudy images, no augmentation",
                    "room classifier, training set 1",
                ],
            ),
            _ => (
                "position error (m)",
                vec![
                    "4 m place classifier, training set 1",
                    "Siamese, training set 1",
                    "Siamese, training set 2",
                    "Siamese, cloudy images, no augmentation",
                    "room classifier, training set 1",
                    "hog",
                    "gist",
                ],
            ),
        };
        assert!(has(chart, x_axis), "{}: no x axis label", titles[i]);
        assert!(
            chart.texts.iter().any(|t| t.rotated),
            "{}: no y axis label",
            titles[i]
        );
        for line in lines {
            assert!(has(chart, line), "{}: the legend lacks {line}", titles[i]);
        }
        // Every text inside the picture, laid out in the font the PNGs use.
        let outside = coldforge::chart::texts_outside(&chart.svg).unwrap();
        assert!(outside.is_empty(), "{}: {outside:?}", titles[i]);
    }
    assert_contains!(html, "coldforge synth --out d/building");
    if let Some(check) = page_check(&d.join("report.html")) {
        assert_eq!(check, "page check: 8 of 8 images shown; no errors");
    }

    // commands.sh, run by hand in an empty folder, gives the same bytes.
    let by_hand = Workdir::new();
    std::fs::create_dir_all(by_hand.join("d")).unwrap();
    std::fs::copy(
        d.join("sets-definition.json"),
        by_hand.join("d/sets-definition.json"),
    )
    .unwrap();
    let bin_dir = Path::new(env!("CARGO_BIN_EXE_coldforge")).parent().unwrap();
    let path = format!(
        "{}:{}",
        bin_dir.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let status = Command::new("sh")
        .arg(d.join("commands.sh"))
        .current_dir(by_hand.path())
        .env("PATH", path)
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    let model = format!("runs/{}/model.bpk", cells[1]);
    for file in [
        "sets/test4.csv",
        "calib.json",
        "shards/index.json",
        "eval-pairs.csv",
        model.as_str(),
        "localize/queries.csv",
    ] {
        assert!(
            std::fs::read(d.join(file)).unwrap()
                == std::fs::read(by_hand.join("d").join(file)).unwrap(),
            "{file} differs when the commands are run by hand"
        );
    }

    // Rerunning reuses everything; changing a training setting reruns training and what follows only.
    let again = wd.ok(&DEMO);
    assert_eq!(again.matches(": reusing ").count(), 16, "{again}");
    let mut two = DEMO.to_vec();
    two[4] = "2";
    let changed = wd.ok(&two);
    assert_contains!(changed, "stage pairs: reusing");
    assert_contains!(changed, "stage cell simple1-t1-pose-s40-e2-");
    assert_contains!(changed, "stage localize: global");
    let experiment = json(&d.join("experiment.json"));
    let main = d
        .join("runs")
        .join(experiment["cells"][1]["name"].as_str().unwrap());
    assert_eq!(
        validate_csv(&main.join("metrics.csv"), "metrics.schema.json"),
        2
    );
}

#[test]
fn a_too_small_demo_fails_clearly_and_fresh_starts_over() {
    let wd = Workdir::new();
    // A 0.2 % building's training set misses rooms: the room classifier's evaluation refuses the test
    // sets, naming the rooms (the map misses them too: localization would refuse next).
    let small = ["demo", "--out", "d", "--scale", "0.002", "--epochs", "1"];
    let e = wd.fails(&small);
    assert_contains!(
        e,
        "test1_cloudy/panoramas.csv has rooms the classifier was not trained on"
    );
    let again = String::from_utf8_lossy(&wd.run(&small).stdout).to_string();
    assert_contains!(again, "stage synth: reusing");
    assert_contains!(again, "stage pairs: reusing");
    let mut fresh = small.to_vec();
    fresh.push("--fresh");
    let third = String::from_utf8_lossy(&wd.run(&fresh).stdout).to_string();
    assert_contains!(third, "stage synth: rendering");
}

//! `coldforge localize`: the figures agree with an independent recomputation from the per-query CSV, a map
//! queried with itself has no error, a model's descriptors are cached by content and runs repeat exactly
//! whatever the thread count, and bad input fails clearly.

use crate::util::{Workdir, assert_schema_valid, building_with_sets, csv_rows_as_json};
use serde_json::Value;
use std::collections::{BTreeMap, HashMap};

/// key → (room, x, y, condition) of a set manifest.
fn poses(path: &std::path::Path) -> HashMap<String, (String, f64, f64, String)> {
    let mut reader = csv::Reader::from_path(path).unwrap();
    let h = reader.headers().unwrap().clone();
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let (k, r, x, y, c) = (
        col("key"),
        col("room"),
        col("x"),
        col("y"),
        col("condition"),
    );
    reader
        .records()
        .map(|rec| {
            let rec = rec.unwrap();
            (
                rec[k].to_string(),
                (
                    rec[r].to_string(),
                    rec[x].parse().unwrap(),
                    rec[y].parse().unwrap(),
                    rec[c].to_string(),
                ),
            )
        })
        .collect()
}

/// Mean, median, 90th percentile (linear between closest ranks), share of true of two flags.
fn figures(errors: &[f64], room: &[bool], recall: &[bool]) -> [f64; 5] {
    let mut e = errors.to_vec();
    e.sort_by(f64::total_cmp);
    let n = e.len();
    let median = if n % 2 == 1 {
        e[n / 2]
    } else {
        (e[n / 2 - 1] + e[n / 2]) / 2.0
    };
    let h = 0.9 * (n - 1) as f64;
    let p90 = e[h as usize] + (h - h.floor()) * (e[(h as usize + 1).min(n - 1)] - e[h as usize]);
    let share = |v: &[bool]| v.iter().filter(|&&b| b).count() as f64 / n as f64;
    [
        e.iter().sum::<f64>() / n as f64,
        median,
        p90,
        share(room),
        share(recall),
    ]
}

fn reported(summary: &Value) -> [f64; 5] {
    [
        "mean_error_m",
        "median_error_m",
        "p90_error_m",
        "room_share",
        "recall_at_1pct",
    ]
    .map(|f| summary[f].as_f64().unwrap())
}

fn assert_close(a: [f64; 5], b: [f64; 5], what: &str) {
    for (x, y) in a.iter().zip(&b) {
        assert!(
            (x - y).abs() <= 1e-9 * x.abs().max(1.0),
            "{what}: {a:?} vs {b:?}"
        );
    }
}

#[test]
fn figures_agree_with_the_per_query_csv() {
    let wd = Workdir::new();
    building_with_sets(&wd, "200");
    let tests = ["test1_cloudy", "test2_night"];
    let stdout = wd.ok(&[
        "localize",
        "--descriptor",
        "hog,gist",
        "--calib",
        "b/synth.json",
        "--map",
        "s/map.csv",
        "--test",
        "s/test1_cloudy.csv",
        "s/test2_night.csv",
        "--building",
        "b/synth.json",
        "--out",
        "loc",
        "--json",
    ]);
    let report: Value = serde_json::from_str(&stdout).unwrap();
    assert_schema_valid("localize.schema.json", &report);
    let file: Value =
        serde_json::from_slice(&std::fs::read(wd.join("loc/localize.json")).unwrap()).unwrap();
    assert_eq!(file, report);
    let rows = csv_rows_as_json(&wd.join("loc/queries.csv"), "queries.schema.json");
    for row in &rows {
        assert_schema_valid("queries.schema.json", row);
    }

    let map = poses(&wd.join("s/map.csv"));
    let sets: HashMap<&str, _> = tests
        .iter()
        .map(|t| (*t, poses(&wd.join(format!("s/{t}.csv")))))
        .collect();
    let depth = ((map.len() as f64 * 0.01).round() as usize).max(1);
    assert_eq!(report["recall_depth"], depth);
    // (method, test set or condition) → errors, same-room and recall flags.
    type Flags = (Vec<f64>, Vec<bool>, Vec<bool>);
    let mut groups: BTreeMap<(String, String), Flags> = BTreeMap::new();
    for row in &rows {
        let text = |f: &str| row[f].as_str().unwrap().to_string();
        let (method, set) = (text("method"), text("test_set"));
        let (q_room, qx, qy, condition) = &sets[set.as_str()][&text("query_key")];
        let (r_room, rx, ry, _) = &map[&text("retrieved_key")];
        // Errors and rooms from the manifests alone.
        let error = (qx - rx).hypot(qy - ry);
        assert!(
            (error - row["error_m"].as_f64().unwrap()).abs() < 1e-9,
            "{row}"
        );
        assert_eq!(&text("query_room"), q_room);
        assert_eq!(&text("retrieved_room"), r_room);
        assert_eq!(&text("condition"), condition);
        let same_room = q_room == r_room;
        assert_eq!(text("same_room"), same_room.to_string());
        let nearest = map
            .values()
            .map(|(_, x, y, _)| (qx - x).hypot(qy - y))
            .fold(f64::MAX, f64::min);
        assert!((nearest - row["nearest_m"].as_f64().unwrap()).abs() < 1e-9);
        let (_, nx, ny, _) = &map[&text("nearest_key")];
        assert!(((qx - nx).hypot(qy - ny) - nearest).abs() < 1e-9);
        assert!(error >= nearest - 1e-12);
        let hit = text("recall_hit") == "true";
        for key in [set, condition.clone(), "all".into()] {
            let g = groups.entry((method.clone(), key)).or_default();
            g.0.push(error);
            g.1.push(same_room);
            g.2.push(hit);
        }
    }
    let methods = report["methods"].as_array().unwrap();
    assert_eq!(methods.len(), 2);
    for m in methods {
        let name = m["name"].as_str().unwrap().to_string();
        for (i, t) in tests.iter().enumerate() {
            let g = &groups[&(name.clone(), t.to_string())];
            assert_eq!(g.0.len(), sets[t].len(), "every query once");
            let s = &m["tests"][i];
            assert_eq!(s["name"], *t);
            assert_close(figures(&g.0, &g.1, &g.2), reported(&s["all"]), t);
        }
        for condition in ["cloudy", "night"] {
            let g = &groups[&(name.clone(), condition.to_string())];
            assert_close(
                figures(&g.0, &g.1, &g.2),
                reported(&m["conditions"][condition]),
                condition,
            );
        }
        let g = &groups[&(name.clone(), "all".to_string())];
        assert_close(figures(&g.0, &g.1, &g.2), reported(&m["overall"]), "all");
        // Per room: the counts add up to every query.
        let per_room: u64 = m["rooms"]
            .as_object()
            .unwrap()
            .values()
            .map(|s| s["queries"].as_u64().unwrap())
            .sum();
        assert_eq!(per_room as usize, g.0.len());
        for picture in ["building", "cdf"] {
            let img = image::open(wd.join(format!("loc/{picture}-{name}.png"))).unwrap();
            assert!(img.width() >= 700 && img.height() >= 300);
        }
    }
    // The table in the paper's layout: a row per method, a column per condition.
    let text = wd.ok(&[
        "localize",
        "--descriptor",
        "hog",
        "--calib",
        "b/synth.json",
        "--map",
        "s/map.csv",
        "--test",
        "s/test1_cloudy.csv",
        "s/test2_night.csv",
        "--out",
        "loc2",
    ]);
    assert!(
        text.contains("| Descriptor | Global Error | Cloudy Error | Night Error |"),
        "{text}"
    );
    assert!(text.contains("| hog | "), "{text}");
    // Without --building, the synth.json above the map's omni frames is found.
    let second: Value =
        serde_json::from_slice(&std::fs::read(wd.join("loc2/localize.json")).unwrap()).unwrap();
    assert!(
        second["building"]
            .as_str()
            .unwrap()
            .ends_with("b/synth.json"),
        "{}",
        second["building"]
    );
}

#[test]
fn a_map_queried_with_itself_has_no_error_and_bad_input_fails_clearly() {
    let wd = Workdir::new();
    building_with_sets(&wd, "40");
    let base = ["localize", "--calib", "b/synth.json"];
    fn run<'a>(base: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
        let mut args = base.to_vec();
        args.extend_from_slice(extra);
        args
    }
    let report: Value = serde_json::from_str(&wd.ok(&run(
        &base,
        &[
            "--descriptor",
            "hog,gist",
            "--map",
            "s/map.csv",
            "--test",
            "s/map.csv",
            "--out",
            "self",
            "--json",
        ],
    )))
    .unwrap();
    for m in report["methods"].as_array().unwrap() {
        assert_eq!(reported(&m["overall"]), [0.0, 0.0, 0.0, 1.0, 1.0], "{m}");
    }
    for row in csv_rows_as_json(&wd.join("self/queries.csv"), "queries.schema.json") {
        assert_eq!(row["query_key"], row["retrieved_key"]);
        assert_eq!(row["error_m"], 0.0);
    }

    // An empty map.
    let header = std::fs::read_to_string(wd.join("s/map.csv")).unwrap();
    let header = header.lines().next().unwrap();
    std::fs::write(wd.join("s/empty.csv"), format!("{header}\n")).unwrap();
    let e = wd.fails(&run(
        &base,
        &[
            "--descriptor",
            "hog",
            "--map",
            "s/empty.csv",
            "--test",
            "s/map.csv",
            "--out",
            "x",
        ],
    ));
    assert!(e.contains("s/empty.csv has no images"), "{e}");
    // A test set with a room the map lacks: drop one room from the map.
    let mut reader = csv::Reader::from_path(wd.join("s/map.csv")).unwrap();
    let headers = reader.headers().unwrap().clone();
    let room_col = headers.iter().position(|h| h == "room").unwrap();
    let records: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    let dropped = records[0][room_col].to_string();
    let mut writer = csv::Writer::from_path(wd.join("s/partial.csv")).unwrap();
    writer.write_record(&headers).unwrap();
    let mut left = 0;
    for r in &records {
        if r[room_col] != dropped {
            writer.write_record(r).unwrap();
            left += 1;
        }
    }
    writer.flush().unwrap();
    assert!(left > 0);
    let e = wd.fails(&run(
        &base,
        &[
            "--descriptor",
            "hog",
            "--map",
            "s/partial.csv",
            "--test",
            "s/map.csv",
            "--out",
            "x",
        ],
    ));
    assert!(e.contains("has rooms the map does not"), "{e}");
    assert!(e.contains(&format!("{dropped} (")), "{e}");
    // Omni frames without a calibration.
    let e = wd.fails(&[
        "localize",
        "--descriptor",
        "hog",
        "--map",
        "s/map.csv",
        "--test",
        "s/map.csv",
        "--out",
        "x",
    ]);
    assert!(
        e.contains("lists omni frames") && e.contains("--calib"),
        "{e}"
    );
    // A bad field names the file, line and column.
    let text = std::fs::read_to_string(wd.join("s/map.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let x_col = headers.iter().position(|h| h == "x").unwrap();
    let mut fields: Vec<String> = lines[2].split(',').map(String::from).collect();
    fields[x_col] = "east".into();
    lines[2] = fields.join(",");
    std::fs::write(wd.join("s/bad.csv"), lines.join("\n") + "\n").unwrap();
    let e = wd.fails(&run(
        &base,
        &[
            "--descriptor",
            "hog",
            "--map",
            "s/bad.csv",
            "--test",
            "s/map.csv",
            "--out",
            "x",
        ],
    ));
    assert!(e.contains("s/bad.csv:3: column `x`"), "{e}");
    // No method, an unknown one, a folder that is no run: each against the map queried with itself.
    let against_itself = |method: &[&str]| {
        let mut extra = method.to_vec();
        extra.extend_from_slice(&["--map", "s/map.csv", "--test", "s/map.csv", "--out", "x"]);
        wd.fails(&run(&base, &extra))
    };
    let e = against_itself(&[]);
    assert!(e.contains("--model RUNDIR and/or --descriptor"), "{e}");
    let e = against_itself(&["--descriptor", "sift"]);
    assert!(e.contains("unknown descriptor `sift`"), "{e}");
    let e = against_itself(&["--model", "s"]);
    assert!(e.contains("config.json"), "{e}");
}

#[test]
fn model_descriptors_are_cached_by_content_and_runs_repeat_exactly() {
    let wd = Workdir::new();
    building_with_sets(&wd, "40");
    crate::util::training_panoramas(&wd, "16x64");
    wd.ok(&[
        "train",
        "--data",
        "p/panoramas.csv",
        "--arch",
        "simple2",
        "--input",
        "16x64",
        "--pairs-per-epoch",
        "64",
        "--epochs",
        "1",
        "--seed",
        "3",
        "--out",
        "run",
    ]);
    wd.ok(&[
        "unwrap",
        "--manifest",
        "s/map.csv",
        "--calib",
        "b/synth.json",
        "--out",
        "pm",
        "--size",
        "16x64",
    ]);
    let localize = |out: &str, threads: &str| -> Value {
        serde_json::from_str(&wd.ok(&[
            "--threads",
            threads,
            "localize",
            "--model",
            "run",
            "--descriptor",
            "hog",
            "--map",
            "pm/panoramas.csv",
            "--test",
            "pm/panoramas.csv",
            "--out",
            out,
            "--json",
        ]))
        .unwrap()
    };
    let origin = |r: &Value| {
        r["methods"][0]["map_descriptors"]
            .as_str()
            .unwrap()
            .to_string()
    };
    let queries = |out: &str| std::fs::read(wd.join(out).join("queries.csv")).unwrap();
    let first = localize("a", "2");
    assert_eq!(first["methods"][0]["name"], "run");
    assert_eq!(first["methods"][0]["descriptor_size"], 5);
    assert_eq!(origin(&first), "computed");
    // Map and test are one set here: one cache entry.
    assert_eq!(wd.join("run/descriptors").read_dir().unwrap().count(), 1);
    let second = localize("b", "1");
    assert_eq!(origin(&second), "cached");
    assert_eq!(queries("a"), queries("b"));
    // Computed afresh on one thread: the same bytes.
    std::fs::remove_dir_all(wd.join("run/descriptors")).unwrap();
    let third = localize("c", "1");
    assert_eq!(origin(&third), "computed");
    assert_eq!(queries("a"), queries("c"));
    // A changed map image is a new cache entry, never a stale one.
    let files: Vec<_> = std::fs::read_dir(wd.join("pm"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    std::fs::copy(&files[0], &files[1]).unwrap();
    assert_eq!(origin(&localize("d", "2")), "computed");
}

#[test]
fn bench_knn_reports_the_index_against_brute_force_under_its_schema() {
    let wd = Workdir::new();
    let out: Value =
        serde_json::from_str(&wd.ok(&["--json", "bench", "knn", "--queries", "200"])).unwrap();
    assert_schema_valid("bench-knn.schema.json", &out);
    let items = out["items"].as_array().unwrap();
    // The paper's map size and a million descriptors, each for one and six neighbours.
    let maps: Vec<u64> = items.iter().map(|i| i["map"].as_u64().unwrap()).collect();
    assert!(maps.contains(&556) && maps.contains(&1_000_000), "{maps:?}");
    assert!(items.iter().all(|i| i["uses_tree"] == true));
}

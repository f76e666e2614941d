//! `coldforge experiment`: a small grid on the default synthetic building — the tables and their paper
//! column, merged cells, reuse on a rerun, the budget, and clear refusals.

use crate::util::{Workdir, assert_schema_valid};
use serde_json::Value;

const QUICK: [&str; 14] = [
    "experiment",
    "--building",
    "b",
    "--table",
    "comparison,pool",
    "--out",
    "e",
    "--epochs",
    "1",
    "--pairs-per-epoch",
    "32",
    "--classifier-epochs",
    "1",
    "--json",
];

#[test]
fn a_small_grid_writes_the_papers_tables_reuses_its_cells_and_sizes_a_budget() {
    let wd = Workdir::new();
    wd.ok(&["synth", "--out", "b", "--scale", "0.1"]);
    let report: Value = serde_json::from_str(&wd.ok(&QUICK)).unwrap();
    assert_schema_valid("experiment.schema.json", &report);
    let on_disk: Value =
        serde_json::from_slice(&std::fs::read(wd.join("e/experiment.json")).unwrap()).unwrap();
    assert_eq!(on_disk["tables"], report["tables"]);
    assert_eq!(report["synthetic"], true);
    // Three comparison networks, each after the place classifier it starts from (training set 1's is the
    // place classifier's row), the CNN row (a room classifier), plus pool 4 × 16 and its place
    // classifier; the pool table's `none` row is the comparison's cell.
    let cells = report["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 9, "{cells:?}");
    for c in cells {
        let run = wd.join("e/runs").join(c["name"].as_str().unwrap());
        let classifier = c["classifier"].as_bool().unwrap();
        let eval = if classifier {
            "classify-eval.json"
        } else {
            "eval.json"
        };
        assert!(run.join(eval).is_file() && run.join("model.bpk").is_file());
        assert_eq!(c["room"].is_null(), classifier);
        assert_eq!(c["room_accuracy"].is_null(), !classifier);
        let config: Value =
            serde_json::from_slice(&std::fs::read(run.join("config.json")).unwrap()).unwrap();
        if !classifier {
            // It started from a classifier of the list, on the same training set.
            let init = config["init"].as_str().unwrap();
            let from = cells
                .iter()
                .find(|o| init.ends_with(&format!("runs/{}", o["name"].as_str().unwrap())))
                .unwrap_or_else(|| panic!("{init} is not a cell"));
            assert_eq!(from["classifier"], true);
            assert_eq!(from["training"], c["training"]);
            assert!(
                init.contains("-places4m-"),
                "Siamese cells start from place classifiers (--init places, the default): {init}"
            );
            assert!(c["name"].as_str().unwrap().ends_with("-initplaces4m"));
        }
        if classifier {
            let places = c["name"].as_str().unwrap().contains("-places4m-");
            assert_eq!(config["place_cell"].as_f64(), places.then_some(4.0));
        }
        assert_eq!(c["pairs_per_epoch"], 32);
        assert!(
            c["command"]
                .as_str()
                .unwrap()
                .starts_with("coldforge train --out ")
        );
    }
    let comparison = &report["tables"][0];
    assert_eq!(comparison["table"], "comparison");
    let labels: Vec<&str> = comparison["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["label"].as_str().unwrap())
        .collect();
    assert_eq!(
        labels,
        [
            "Siamese",
            "Siamese + augmentation",
            "Siamese, cloudy only (no augmentation)",
            "CNN (room classifier)",
            "CNN (place classifier)",
            "hog",
            "gist"
        ]
    );
    for row in comparison["rows"].as_array().unwrap() {
        let ours = row["ours"].as_array().unwrap();
        assert!(
            ours.iter().all(|v| v.as_f64().is_some_and(|m| m >= 0.0)),
            "{row}"
        );
    }
    // The paper's column: its comparison table (COLD).
    assert_eq!(comparison["rows"][0]["paper"][1], 0.4547);
    assert_eq!(
        comparison["rows"][3]["paper"][0], 0.0509,
        "the paper's AlexNet row"
    );
    assert!(
        comparison["rows"][4]["paper"].is_null(),
        "ours, not the paper's"
    );
    assert_eq!(comparison["rows"][5]["paper"][2], 0.8198);
    assert!(comparison["rows"][2]["paper"].is_null());
    let pool = &report["tables"][1];
    assert_eq!(pool["rows"][0]["method"], comparison["rows"][0]["method"]);
    let tables = std::fs::read_to_string(wd.join("e/tables.md")).unwrap();
    assert_contains!(tables, "## comparison");
    assert_contains!(tables, "no figure here is a COLD result");
    assert_contains!(tables, "coldforge localize --model");
    assert!(wd.join("e/report.html").is_file());

    // A rerun reuses every stage: 6 of preparation, 9 cells, the localization.
    let mut plain = QUICK.to_vec();
    plain.pop();
    let again = wd.ok(&plain);
    assert_eq!(again.matches(": reusing ").count(), 16, "{again}");
    assert_contains!(again, "| Siamese | ");

    // A budget with the epochs and input given keeps them (the cells are reused) and says how it sized.
    let mut budget = QUICK.to_vec();
    budget.extend(["--budget", "30", "--input", "32x128"]);
    let sized: Value = serde_json::from_str(&wd.ok(&budget)).unwrap();
    assert_eq!(sized["sizing"]["epochs"], 1);
    assert_eq!(sized["sizing"]["input"], "32x128");
    assert!(sized["sizing"]["step_seconds"].as_array().unwrap().len() == 2);
    // One that cannot hold an epoch of every cell is refused before anything trains.
    let mut tiny = plain.clone();
    tiny.extend(["--budget", "0.001"]);
    let e = wd.fails(&tiny);
    assert_contains!(e, "give a larger budget");
    // Nor are epochs given that the budget cannot hold.
    let mut over = plain.clone();
    over[8] = "100000";
    over.extend(["--budget", "1"]);
    let e = wd.fails(&over);
    assert_contains!(e, "--epochs 100000 at 32x128");
    assert_contains!(e, "more than --budget 1 min allows");
    let e = wd.fails(&[
        "experiment",
        "--building",
        "b",
        "--table",
        "nope",
        "--out",
        "e",
    ]);
    assert_contains!(e, "known tables are comparison, ratios");
    // A place-classifier start needs squares to classify.
    let mut no_squares = plain.clone();
    no_squares.extend(["--init", "places", "--place-cell", "none"]);
    let e = wd.fails(&no_squares);
    assert_contains!(
        e,
        "--init places starts each Siamese network from a place classifier"
    );
}

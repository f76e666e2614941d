//! `coldforge apply`, `coldforge preview` and `coldforge bench effects`.

use crate::util::{Workdir, assert_schema_valid};
use coldforge::augment::Recipe;
use std::path::Path;

fn photo() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/golden/inputs/photo.png")
}

#[test]
fn apply_writes_the_recipe_result_as_png_or_jpeg() {
    let wd = Workdir::new();
    let input = photo();
    let text = "brightness(-50); light(shape=circle, cx=100, cy=30, size=40, peak=160, sign=-1); rotate(115)";
    let out: serde_json::Value = serde_json::from_str(&wd.ok(&[
        "--json",
        "apply",
        "--recipe",
        text,
        input.to_str().unwrap(),
        "out.png",
    ]))
    .unwrap();
    assert_eq!(out["text"], text);
    assert_schema_valid("recipe.schema.json", &out["recipe"]);
    let want = Recipe::parse(text)
        .unwrap()
        .apply(&image::open(&input).unwrap().to_rgb8());
    assert!(image::open(wd.join("out.png")).unwrap().to_rgb8() == want);
    // The JSON form gives the same image; JPEG output works.
    std::fs::write(wd.join("r.json"), out["recipe"].to_string()).unwrap();
    wd.ok(&[
        "apply",
        "--recipe-json",
        "r.json",
        input.to_str().unwrap(),
        "again.png",
        "-q",
    ]);
    assert!(image::open(wd.join("again.png")).unwrap().to_rgb8() == want);
    wd.ok(&[
        "apply",
        "--recipe",
        "blur",
        input.to_str().unwrap(),
        "out.jpg",
    ]);
    assert_eq!(image::open(wd.join("out.jpg")).unwrap().width(), 256);
}

#[test]
fn apply_errors_point_at_the_problem() {
    let wd = Workdir::new();
    let input = photo();
    // A malformed recipe text is a malformed value: a usage error (exit 2).
    let err = wd.usage_error(&[
        "apply",
        "--recipe",
        "brightness(-50); blurr",
        input.to_str().unwrap(),
        "o.png",
    ]);
    assert_contains!(err, "unknown effect `blurr`");
    assert_contains!(err, "^^^^^");
    assert_contains!(
        wd.usage_error(&[
            "apply",
            "--recipe",
            "light(shape=circle, cx=1, cy=1, size=20, peak=4, sign=1)",
            input.to_str().unwrap(),
            "o.png"
        ]),
        "peak"
    );
    assert_contains!(
        wd.fails(&[
            "apply",
            "--recipe",
            "blur",
            input.to_str().unwrap(),
            "o.tiff"
        ]),
        ".png, .jpg or .jpeg"
    );
    assert_contains!(
        wd.fails(&["apply", "--recipe", "blur", "missing.png", "o.png"]),
        "missing.png"
    );
    std::fs::write(wd.join("bad.json"), r#"[{"effect": "contrast", "c": -1}]"#).unwrap();
    assert_contains!(
        wd.fails(&[
            "apply",
            "--recipe-json",
            "bad.json",
            input.to_str().unwrap(),
            "o.png"
        ]),
        "positive"
    );
}

#[test]
fn preview_draws_every_effect_with_its_label() {
    let wd = Workdir::new();
    let out: serde_json::Value = serde_json::from_str(&wd.ok(&[
        "--json",
        "preview",
        photo().to_str().unwrap(),
        "--out",
        "sheet.png",
        "--seed",
        "3",
    ]))
    .unwrap();
    let tiles: Vec<String> = out["tiles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_str().unwrap().to_string())
        .collect();
    for effect in [
        "brightness",
        "contrast",
        "equalize",
        "sharpen",
        "blur",
        "saturation",
        "rotate",
        "shape=circle",
        "shape=square",
        "shape=trapezoid",
    ] {
        assert!(
            tiles.iter().any(|t| t.contains(effect)),
            "{effect} missing from {tiles:?}"
        );
    }
    assert!(
        tiles.iter().any(|t| t.matches("light(").count() == 3),
        "three circles at once"
    );
    let sheet = image::open(wd.join("sheet.png")).unwrap().to_rgb8();
    assert!(sheet.width() > 3 * 256 && sheet.height() > 8 * 64);
    // The first tile is the original image.
    let original = image::open(photo()).unwrap().to_rgb8();
    assert_eq!(sheet.get_pixel(8 + 10, 8 + 10), original.get_pixel(10, 10));
    // Seeded: the same seed draws the same sheet.
    wd.ok(&[
        "preview",
        photo().to_str().unwrap(),
        "--out",
        "again.png",
        "--seed",
        "3",
    ]);
    assert!(
        std::fs::read(wd.join("sheet.png")).unwrap()
            == std::fs::read(wd.join("again.png")).unwrap()
    );
}

#[test]
fn bench_effects_times_every_effect() {
    let wd = Workdir::new();
    let out: serde_json::Value = serde_json::from_str(&wd.ok(&[
        "--json", "bench", "effects", "--runs", "3", "--export", "fx",
    ]))
    .unwrap();
    let items: Vec<&str> = out["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["item"].as_str().unwrap())
        .collect();
    for name in [
        "equalize",
        "sharpen",
        "blur",
        "saturation(1.7)",
        "rotate(115)",
        "contrast(1.35)",
        "brightness(50)",
    ] {
        assert!(items.contains(&name), "{name}: {items:?}");
    }
    assert!(items.iter().any(|i| i.starts_with("light(shape=trapezoid")));
    // The encode of the same image every run, then of 64 turned copies in turn, each naming the encoder.
    let n = items.len();
    assert!(
        items[n - 2].starts_with("jpeg(q95), the shards' encoder: "),
        "{items:?}"
    );
    assert!(
        items[n - 1].starts_with("jpeg(q95) of 64 turned copies in turn: "),
        "{items:?}"
    );
    assert_schema_valid("bench-effects.schema.json", &out);
    assert_eq!(image::open(wd.join("fx/pano.png")).unwrap().width(), 512);
}

#[test]
fn bench_decode_compares_the_decoders_under_its_schema() {
    let wd = Workdir::new();
    let out: serde_json::Value = serde_json::from_str(&wd.ok(&[
        "--json",
        "bench",
        "decode",
        "--samples",
        "4",
        "--runs",
        "1",
    ]))
    .unwrap();
    assert_schema_valid("bench-decode.schema.json", &out);
    let items = out["items"].as_array().unwrap();
    assert_eq!(items[0]["decoder"], "coldforge");
    assert_eq!(items[0]["identical_samples"], 4);
    assert_eq!(items[0]["max_difference"], 0);
}

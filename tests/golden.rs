//! Golden images: every effect against the independent NumPy reference in fixtures/golden/
//! (regenerate with `python3 fixtures/golden/make_golden.py`).

use coldforge::augment::Recipe;
use std::path::Path;

#[test]
fn every_effect_matches_the_numpy_reference() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/golden");
    let cases: serde_json::Value =
        serde_json::from_slice(&std::fs::read(root.join("cases.json")).unwrap()).unwrap();
    let cases = cases.as_array().unwrap();
    assert!(
        cases.len() >= 60,
        "the golden set has {} cases",
        cases.len()
    );
    let mut failures = Vec::new();
    for case in cases {
        let recipe_text = case["recipe"].as_str().unwrap();
        let recipe = Recipe::parse(recipe_text).unwrap_or_else(|e| panic!("{e}"));
        let input = image::open(root.join(case["input"].as_str().unwrap()))
            .unwrap()
            .to_rgb8();
        let want = image::open(root.join(case["expected"].as_str().unwrap()))
            .unwrap()
            .to_rgb8();
        let tolerance = case["tolerance"].as_i64().unwrap() as i32;
        let got = recipe.apply(&input);
        assert_eq!(got.dimensions(), want.dimensions());
        let mut worst = (0i32, 0u32, 0u32, 0usize);
        for (x, y, p) in got.enumerate_pixels() {
            let q = want.get_pixel(x, y);
            for c in 0..3 {
                let d = (i32::from(p.0[c]) - i32::from(q.0[c])).abs();
                if d > worst.0 {
                    worst = (d, x, y, c);
                }
            }
        }
        if worst.0 > tolerance {
            let (d, x, y, c) = worst;
            // Write what we got and the difference (×16) for a person to look at.
            let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("golden-failures");
            std::fs::create_dir_all(&dir).unwrap();
            let name = Path::new(case["expected"].as_str().unwrap())
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned();
            got.save(dir.join(format!("got-{name}"))).unwrap();
            let diff = image::RgbImage::from_fn(got.width(), got.height(), |x, y| {
                let (p, q) = (got.get_pixel(x, y).0, want.get_pixel(x, y).0);
                image::Rgb(std::array::from_fn(|k| {
                    ((i32::from(p[k]) - i32::from(q[k])).abs() * 16).min(255) as u8
                }))
            });
            diff.save(dir.join(format!("diff-{name}"))).unwrap();
            failures.push(format!(
                "{name}: `{recipe_text}` on {}: worst pixel ({x}, {y}) channel {c}: got {}, want {} (|diff| {d} > {tolerance}); images in {}",
                case["input"].as_str().unwrap(),
                got.get_pixel(x, y).0[c],
                want.get_pixel(x, y).0[c],
                dir.display()
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} golden case(s) failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

//! A contact sheet of every effect (and a few combinations) on one image, labelled with the recipe.

use super::{Effect, Light, Recipe, Shape};
use crate::seed;
use image::{Rgb, RgbImage};
use rand::Rng as _;

/// The recipes of the sheet: each effect with parameters drawn from the paper's ranges, then combinations.
pub fn preview_recipes(width: u32, height: u32, seed_value: u64) -> Vec<Recipe> {
    let mut rng = seed::rng(seed::derive(seed_value, "preview", 0));
    let mut light = |shape: Shape, sign: i32, flipped: bool| {
        Effect::Light(Light {
            shape,
            cx: rng.random_range(0..width as i32),
            cy: rng.random_range(0..height as i32),
            size: rng.random_range(15..=40),
            peak: if rng.random::<bool>() { 160 } else { 100 },
            sign,
            flipped,
        })
    };
    let lights = [
        light(Shape::Circle, 1, false),
        light(Shape::Circle, -1, false),
        light(Shape::Square, 1, false),
        light(Shape::Square, -1, false),
        light(Shape::Trapezoid, 1, false),
        light(Shape::Trapezoid, -1, true),
        light(Shape::Circle, 1, false),
        light(Shape::Circle, 1, false),
        light(Shape::Circle, -1, false),
    ];
    let mut rng = seed::rng(seed::derive(seed_value, "preview", 1));
    let round2 = |v: f64| (v * 100.0).round() / 100.0;
    let c_up = rng.random_range(35..=75);
    let c_down = -rng.random_range(35..=75);
    let lo = round2(rng.random_range(0.5..=0.8));
    let hi = round2(rng.random_range(1.2..=1.5));
    let s_lo = round2(rng.random_range(0.3..=0.7));
    let s_hi = round2(rng.random_range(1.3..=2.0));
    let deg = rng.random_range(10..=350) as f64;
    let one = |e: Effect| Recipe(vec![e]);
    let mut recipes = vec![
        Recipe(Vec::new()),
        one(Effect::Brightness { c: c_up }),
        one(Effect::Brightness { c: c_down }),
        one(Effect::Contrast { c: lo }),
        one(Effect::Contrast { c: hi }),
        one(Effect::Equalize),
        one(Effect::Sharpen),
        one(Effect::Blur),
        one(Effect::Saturation { c: s_lo }),
        one(Effect::Saturation { c: s_hi }),
        one(Effect::Rotate { deg }),
    ];
    recipes.extend(lights[..6].iter().map(|&l| one(l)));
    recipes.extend([
        Recipe(vec![Effect::Brightness { c: c_down }, lights[0]]),
        Recipe(vec![Effect::Brightness { c: c_up }, lights[3]]),
        Recipe(vec![lights[0], lights[2]]),
        Recipe(vec![lights[1], lights[4]]),
        Recipe(vec![lights[6], lights[7], lights[8]]),
        Recipe(vec![
            Effect::Brightness { c: c_down },
            lights[1],
            Effect::Rotate { deg },
        ]),
    ]);
    recipes
}

/// What [`write_sheet`] made: the tiles' recipes and the image's size.
#[derive(Debug, Clone)]
pub struct Sheet {
    /// Each tile's recipe.
    pub recipes: Vec<Recipe>,
    /// The image's width and height.
    pub size: (u32, u32),
}

/// The sheet of the image `input` under `seed`, `columns` tiles a row, written to `out` (`coldforge
/// preview`, the demo's effects stage).
///
/// # Errors
/// An image that cannot be read; an output that cannot be written (or has no image extension).
pub fn write_sheet(
    input: &std::path::Path,
    out: &std::path::Path,
    seed: u64,
    columns: u32,
) -> crate::Result<Sheet> {
    let img = crate::image_io::open_rgb(input).map_err(|e| crate::Error::image(input, e))?;
    let recipes = preview_recipes(img.width(), img.height(), seed);
    crate::image_io::save_by_extension(&contact_sheet(&img, &recipes, columns), out)?;
    Ok(Sheet {
        recipes,
        size: img.dimensions(),
    })
}

/// The sheet: tiles of `columns` per row, each the image after a recipe with its text below.
pub fn contact_sheet(image: &RgbImage, recipes: &[Recipe], columns: u32) -> RgbImage {
    let (w, h) = image.dimensions();
    let pad = 8u32;
    let chars = (w / 8).max(8) as usize;
    let labels: Vec<Vec<String>> = recipes
        .iter()
        .map(|r| {
            let text = if r.0.is_empty() {
                "original".to_string()
            } else {
                r.to_string()
            };
            crate::draw::wrap(&text, chars)
        })
        .collect();
    let label_h = labels.iter().map(Vec::len).max().unwrap_or(1) as u32 * 10 + 4;
    let columns = columns.clamp(1, recipes.len().max(1) as u32);
    let rows = (recipes.len() as u32).div_ceil(columns);
    let (tile_w, tile_h) = (w + pad, h + label_h + pad);
    let mut sheet = RgbImage::from_pixel(
        columns * tile_w + pad,
        rows * tile_h + pad,
        Rgb([24, 24, 28]),
    );
    for (k, (recipe, lines)) in recipes.iter().zip(&labels).enumerate() {
        let (col, row) = (k as u32 % columns, k as u32 / columns);
        let (x0, y0) = (pad + col * tile_w, pad + row * tile_h);
        let tile = recipe.apply(image);
        image::imageops::replace(&mut sheet, &tile, i64::from(x0), i64::from(y0));
        for (n, line) in lines.iter().enumerate() {
            crate::draw::draw_text(
                &mut sheet,
                i64::from(x0),
                i64::from(y0 + h + 3 + n as u32 * 10),
                line,
                Rgb([230, 230, 230]),
                1,
            );
        }
    }
    sheet
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_effect_is_on_the_sheet_and_draws_are_seeded() {
        let recipes = preview_recipes(512, 128, 3);
        let names: std::collections::BTreeSet<&str> = recipes
            .iter()
            .flat_map(|r| r.0.iter().map(Effect::name))
            .collect();
        assert_eq!(names.len(), 8, "{names:?}");
        assert_eq!(recipes, preview_recipes(512, 128, 3));
        assert_ne!(recipes, preview_recipes(512, 128, 4));
        let img = RgbImage::from_pixel(64, 16, Rgb([120, 90, 60]));
        let sheet = contact_sheet(&img, &recipes, 4);
        assert_eq!(sheet.width(), 8 + 4 * 72);
    }
}

//! `coldforge apply`: one recipe on one image.

use crate::cli::GlobalArgs;
use anyhow::Context;
use clap::Args;
use coldforge::augment::Recipe;
use std::path::PathBuf;

/// Apply a recipe of effects, left to right, to one image (PNG or JPEG in; PNG or JPEG out, by the output's
/// extension). The effects are exactly those of docs/effects.md: brightness(C), contrast(C), equalize,
/// sharpen, blur, saturation(C), rotate(DEG) and light(shape=circle|square|trapezoid, cx=X, cy=Y, size=S,
/// peak=A, sign=+1|-1[, flipped=true]).
#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  coldforge apply --recipe 'brightness(-50); light(shape=circle, cx=100, cy=60, size=40, peak=160, sign=-1); rotate(115)' pano.png out.png\n  coldforge apply --recipe-json recipe.json pano.png out.png"
)]
pub struct ApplyArgs {
    /// The recipe, as text.
    #[arg(
        long,
        value_name = "TEXT",
        required_unless_present = "recipe_json",
        conflicts_with = "recipe_json"
    )]
    pub recipe: Option<String>,
    /// The recipe, as a JSON file (schemas/recipe.schema.json).
    #[arg(long, value_name = "FILE")]
    pub recipe_json: Option<PathBuf>,
    /// Input image.
    #[arg(value_name = "IN")]
    pub input: PathBuf,
    /// Output image (.png, .jpg or .jpeg).
    #[arg(value_name = "OUT")]
    pub output: PathBuf,
}

/// Runs `apply`.
pub fn run(args: &ApplyArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let recipe = match (&args.recipe, &args.recipe_json) {
        // A malformed recipe text is a malformed value: a usage error (exit 2).
        (Some(text), _) => Recipe::parse(text).map_err(|e| crate::cli::Exit {
            code: crate::cli::EXIT_USAGE,
            message: e.to_string(),
        })?,
        (None, Some(file)) => {
            let json = std::fs::read_to_string(file)
                .with_context(|| format!("cannot read {}", file.display()))?;
            Recipe::from_json(&json).map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?
        }
        (None, None) => {
            return Err(crate::cli::Exit {
                code: crate::cli::EXIT_USAGE,
                message: "give --recipe TEXT or --recipe-json FILE".into(),
            }
            .into());
        }
    };
    let img = coldforge::image_io::open_rgb(&args.input)
        .map_err(|e| anyhow::anyhow!("cannot read the image {}: {e}", args.input.display()))?;
    let out = recipe.apply(&img);
    coldforge::image_io::save_by_extension(&out, &args.output)?;
    if global.json {
        return crate::cli::print_json(
            &serde_json::json!({ "recipe": recipe, "text": recipe.to_string(), "out": args.output }),
        );
    }
    if !global.quiet {
        println!(
            "{} → {}: {recipe}",
            args.input.display(),
            args.output.display()
        );
    }
    Ok(())
}

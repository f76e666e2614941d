//! `coldforge preview`: a labelled contact sheet of every effect on one image.

use crate::cli::GlobalArgs;
use clap::Args;
use coldforge::augment::preview;
use std::path::PathBuf;

/// Draw a contact sheet: the original and every effect — brightness up and down, contrast low and high,
/// equalize, sharpen, blur, saturation low and high, rotation, the three light shapes as lights and
/// shadows — and a few combinations, with parameters drawn from the paper's ranges by --seed and each
/// tile's recipe written under it, so a person can see the augmentations at a glance.
#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  coldforge preview panoramas/fr-a-seq2-cloudy3-00012.png --out sheet.png --seed 7"
)]
pub struct PreviewArgs {
    /// The image (a panorama).
    #[arg(value_name = "IN")]
    pub input: PathBuf,
    /// The sheet to write (.png or .jpg).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Seed of the drawn parameters.
    #[arg(long, default_value_t = 1, value_name = "S")]
    pub seed: u64,
    /// Tiles per row.
    #[arg(long, default_value_t = 3, value_name = "N")]
    pub columns: u32,
}

/// Runs `preview`.
pub fn run(args: &PreviewArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let sheet = preview::write_sheet(&args.input, &args.out, args.seed, args.columns)?;
    let recipes = &sheet.recipes;
    let (w, h) = sheet.size;
    if global.json {
        return crate::cli::print_json(&serde_json::json!({
            "out": args.out, "seed": args.seed, "tiles": recipes.iter().map(|r| r.to_string()).collect::<Vec<_>>(),
        }));
    }
    if !global.quiet {
        println!(
            "{} tiles ({w}×{h} each) → {}",
            recipes.len(),
            args.out.display()
        );
    }
    Ok(())
}

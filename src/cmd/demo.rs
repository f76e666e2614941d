//! `coldforge demo`: the pipeline, as far as it exists, on a small synthetic building.

use crate::cli::GlobalArgs;
use clap::Args;
use coldforge::synth::{self, SynthOptions};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Run the pipeline on a small embedded synthetic building: synth (2 % of the paper's sequence sizes)
/// → ingest → sets (the paper preset) → calibrate (on seq2_cloudy3) → unwrap (every frame, 128×512) →
/// effects (a contact sheet of every augmentation on one panorama) → materialize (seq2_cloudy3 × the
/// `small` plan, 12 variants, verified). Each stage prints its time; later stages (pairs, train, localize)
/// join as they land.
/// Results are synthetic, not COLD results.
#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  coldforge demo --out demo\n\nRerunning on the same folder reuses finished stages; --fresh starts over."
)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = "coldforge-demo")]
    pub out: PathBuf,
    /// Share of the paper's sequence sizes for the demo building.
    #[arg(long, default_value_t = 0.02, value_name = "F")]
    pub scale: f64,
    /// Seed of the demo building.
    #[arg(long, default_value_t = synth::DEFAULT_SEED, value_name = "S")]
    pub seed: u64,
    /// Start over instead of reusing finished stages.
    #[arg(long)]
    pub fresh: bool,
}

/// A stage is finished when its last output exists (every stage writes that one last, atomically).
fn finished(marker: &Path, fresh: bool) -> bool {
    !fresh && marker.exists()
}

/// Runs `demo`.
pub fn run(args: &DemoArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let say = |msg: String| {
        if !global.quiet {
            println!("{msg}");
        }
    };
    let total = Instant::now();
    // A fresh start invalidates every later stage too.
    let mut fresh = args.fresh;

    let building = args.out.join("building");
    let opts = SynthOptions {
        out: building.clone(),
        scale: args.scale,
        frames: None,
        seed: args.seed,
        mirror: None,
        force: true,
    };
    if finished(&building.join("synth.json"), fresh) {
        say(format!(
            "stage synth: reusing {} (pass --fresh to render it again)",
            building.display()
        ));
    } else {
        say(format!(
            "stage synth: rendering a synthetic COLD building at scale {}",
            args.scale
        ));
        let t = Instant::now();
        let truth = super::synth::write_building(&opts, global)?;
        super::synth::report(&truth, &opts, t.elapsed().as_secs_f64(), global)?;
        say(format!("stage synth: {:.1} s", t.elapsed().as_secs_f64()));
        fresh = true;
    }

    let manifests = args.out.join("manifests");
    let ingest_args = super::ingest::IngestArgs {
        roots: vec![building],
        out: manifests.clone(),
        strict: true,
    };
    if finished(&manifests.join("rooms.csv"), fresh) {
        say(format!("stage ingest: reusing {}", manifests.display()));
    } else {
        say("stage ingest: COLD tree → frames.csv, rooms.csv, rejects.csv".into());
        let t = Instant::now();
        let result = super::ingest::execute(&ingest_args, global)?;
        super::ingest::report(&result, &ingest_args, t.elapsed().as_secs_f64(), global)?;
        say(format!("stage ingest: {:.1} s", t.elapsed().as_secs_f64()));
        fresh = true;
    }

    let sets_dir = args.out.join("sets");
    let sets_args = super::sets::SetsArgs {
        manifests,
        preset: Some("paper".into()),
        definition: None,
        out: sets_dir.clone(),
    };
    if finished(&sets_dir.join("sets.json"), fresh) {
        say(format!("stage sets: reusing {}", sets_dir.display()));
    } else {
        say("stage sets: the paper's training, map and test sets".into());
        let t = Instant::now();
        let summary = super::sets::execute(&sets_args)?;
        super::sets::report(&summary, &sets_args, global)?;
        say(format!("stage sets: {:.1} s", t.elapsed().as_secs_f64()));
        fresh = true;
    }

    let calib = args.out.join("calib.json");
    let seq = args.out.join("building/cold-freiburg/part_a/seq2_cloudy3");
    let calibrate_args = super::calibrate::CalibrateArgs {
        seqdir: seq,
        out: calib.clone(),
        frames: 40,
        size: "128x512".into(),
        theta0: 0.0,
        cx: None,
        cy: None,
        r_inner: None,
        r_outer: None,
        no_masks: false,
        mask_threshold: None,
    };
    if finished(&calib, fresh) {
        say(format!("stage calibrate: reusing {}", calib.display()));
    } else {
        say("stage calibrate: the mirror of seq2_cloudy3".into());
        let t = Instant::now();
        super::calibrate::run(&calibrate_args, global)?;
        let truth = coldforge::omni::Calibration::load(&args.out.join("building/synth.json"))?;
        let got = coldforge::omni::Calibration::load(&calib)?;
        say(format!(
            "stage calibrate: {:.1} s; error against the synthetic truth: centre {:.2} px, radii {:.2} / {:.2} px",
            t.elapsed().as_secs_f64(),
            (got.cx - truth.cx).hypot(got.cy - truth.cy),
            (got.r_inner - truth.r_inner).abs(),
            (got.r_outer - truth.r_outer).abs()
        ));
        fresh = true;
    }

    let panoramas = args.out.join("panoramas");
    let unwrap_args = super::unwrap::UnwrapArgs {
        manifest: Some(args.out.join("manifests/frames.csv")),
        images: Vec::new(),
        calib,
        out: panoramas.clone(),
        size: None,
        filter: super::unwrap::FilterArg::Area,
        apply_masks: false,
        force: fresh,
    };
    if finished(&panoramas.join("panoramas.csv"), fresh) {
        say(format!("stage unwrap: reusing {}", panoramas.display()));
    } else {
        say("stage unwrap: every frame → a 128×512 panorama (area filter)".into());
        let t = Instant::now();
        super::unwrap::run(&unwrap_args, global)?;
        say(format!("stage unwrap: {:.1} s", t.elapsed().as_secs_f64()));
        fresh = true;
    }

    let sheet = args.out.join("effects-sheet.png");
    if finished(&sheet, fresh) {
        say(format!("stage effects: reusing {}", sheet.display()));
    } else {
        let frames = coldforge::manifest::read_frames(&panoramas.join("panoramas.csv"))?;
        let first = frames
            .iter()
            .find(|f| f.seq == "seq2_cloudy3")
            .unwrap_or(&frames[0]);
        let preview_args = super::preview::PreviewArgs {
            input: panoramas.join(format!("{}.png", first.key)),
            out: sheet.clone(),
            seed: args.seed,
            columns: 3,
        };
        say("stage effects: a contact sheet of every augmentation".into());
        let t = Instant::now();
        super::preview::run(&preview_args, global)?;
        say(format!("stage effects: {:.1} s", t.elapsed().as_secs_f64()));
        fresh = true;
    }

    // Training set 2: seq2_cloudy3's panoramas × a reduced plan (`small`, 12 variants; the paper's has 352).
    let shards = args.out.join("shards");
    if finished(&shards.join("index.json"), fresh) {
        say(format!("stage materialize: reusing {}", shards.display()));
    } else {
        say(
            "stage materialize: seq2_cloudy3 panoramas × the `small` plan (12 variants) → shards"
                .into(),
        );
        let t = Instant::now();
        let (frames, extra) =
            coldforge::manifest::read_frames_with(&panoramas.join("panoramas.csv"), &["panorama"])?;
        let keep: Vec<usize> = (0..frames.len())
            .filter(|&i| frames[i].seq == "seq2_cloudy3")
            .collect();
        let rows: Vec<_> = keep.iter().map(|&i| frames[i].clone()).collect();
        let sources = panoramas.join("training2-sources.csv");
        coldforge::manifest::write_frames_extra(&sources, &rows, &["set", "panorama"], |k| {
            vec!["training2".into(), extra[keep[k]][0].clone()]
        })?;
        if shards.exists() {
            std::fs::remove_dir_all(&shards)?;
        }
        let m = super::materialize::MaterializeArgs {
            plan: Some("small".into()),
            set: Some(sources),
            out: shards.clone(),
            calib: None,
            codec: super::materialize::CodecArg::Jpg,
            quality: 95,
            shard_size: 256,
            seed: args.seed,
            name: "train".into(),
            zstd_level: 3,
            worker: None,
            merge: false,
        };
        super::materialize::run(&m, global)?;
        super::verify::run(
            &super::verify::VerifyArgs {
                dir: shards.clone(),
            },
            global,
        )?;
        say(format!(
            "stage materialize: {:.1} s",
            t.elapsed().as_secs_f64()
        ));
    }
    say(format!(
        "demo: {:.1} s in all; outputs in {} (synthetic results, not COLD results)",
        total.elapsed().as_secs_f64(),
        args.out.display()
    ));
    Ok(())
}

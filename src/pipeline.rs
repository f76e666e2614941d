//! The steps a pipeline (the demo, `coldforge experiment`) runs, as typed values: each [`Step`] holds
//! the options of one library call and runs it. The stage runner (`stages`) records and reuses them;
//! the binary writes each as the command line that does the same (commands.sh, the report), so the
//! library neither builds nor parses command lines.

use crate::dataset::write::Request;
use crate::omni::Filter;
use crate::pairs::Task;
use crate::progress::Progress;
use crate::train::setup::TrainOptions;
use crate::{Error, Result};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

/// One step of a pipeline: a library call and its options.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// A synthetic building (`synth::synthesize`), replacing what is in `out`.
    Synth {
        /// The building's folder.
        out: PathBuf,
        /// Share of the paper's sequence sizes.
        scale: f64,
        /// The building's seed.
        seed: u64,
    },
    /// The manifests of a COLD tree (`ingest::ingest_into`), refusing any reject.
    Ingest {
        /// The tree.
        root: PathBuf,
        /// The manifests' folder.
        out: PathBuf,
    },
    /// The sets of a definition file (`sets::write_sets`).
    Sets {
        /// The folder holding frames.csv.
        manifests: PathBuf,
        /// The set definition (JSON).
        definition: PathBuf,
        /// The sets' folder.
        out: PathBuf,
    },
    /// A sequence's mirror calibration (`omni::sequence::calibrate_sequence`), saved to `out`.
    Calibrate {
        /// The sequence folder.
        sequence: PathBuf,
        /// The calibration file.
        out: PathBuf,
        /// Frames averaged.
        frames: usize,
    },
    /// A manifest's frames unwrapped into panoramas (`omni::batch::unwrap_all`).
    Unwrap {
        /// The set or frames manifest.
        manifest: PathBuf,
        /// The calibration file.
        calib: PathBuf,
        /// The panoramas' folder.
        out: PathBuf,
        /// The sampling filter.
        filter: Filter,
    },
    /// A shard folder (`dataset::write::materialize_request`).
    Materialize(Request),
    /// Every shard and sample of a folder checked (`dataset::verify`); a problem fails the step.
    Verify {
        /// The shard folder.
        dir: PathBuf,
    },
    /// One epoch of labelled pairs written as a pair list (`pairs::list::write_pair_list`).
    Pairs {
        /// The images: a set manifest or a shard folder.
        from: PathBuf,
        /// What a label means.
        task: Task,
        /// Share of same-room pairs.
        same: f64,
        /// Pairs.
        count: usize,
        /// The pairs' seed.
        seed: u64,
        /// The pair list.
        out: PathBuf,
    },
    /// A network trained from scratch into the run folder `out` (`train::setup::start`, `run::train`).
    Train {
        /// The run folder.
        out: PathBuf,
        /// What it trains, on what, and how.
        options: Box<TrainOptions>,
    },
    /// A Siamese run's room discrimination on a pair list, into `eval.json` (`evaluate_pairs`).
    EvaluatePairs {
        /// The run folder.
        model: PathBuf,
        /// The pair list.
        pairs: PathBuf,
        /// The pairs' images.
        data: PathBuf,
    },
    /// A classifier run's accuracy per test set, into `classify-eval.json` (`evaluate_classifier`).
    EvaluateClassifier {
        /// The run folder.
        model: PathBuf,
        /// The test sets (panorama manifests).
        data: Vec<PathBuf>,
    },
    /// Global localization of test sets against a map (`localize::run::run`).
    Localize {
        /// Trained run folders.
        models: Vec<PathBuf>,
        /// Baseline descriptors (`hog`, `gist`, `cnn`).
        descriptors: Vec<String>,
        /// The map (a panorama manifest).
        map: PathBuf,
        /// The test sets (panorama manifests).
        tests: Vec<PathBuf>,
        /// The synthetic building's synth.json, for the map picture.
        building: Option<PathBuf>,
        /// The output folder.
        out: PathBuf,
    },
    /// The effects' contact sheet of one image (`augment::preview`).
    Preview {
        /// The image.
        image: PathBuf,
        /// The sheet (PNG).
        out: PathBuf,
        /// The seed of the drawn effects.
        seed: u64,
    },
}

/// The room-discrimination threshold the pipelines evaluate at (`evaluate`'s default).
pub const EVAL_THRESHOLD: f64 = 0.5;
/// Tiles per row of a pipeline's contact sheet (`preview`'s default).
pub const PREVIEW_COLUMNS: u32 = 3;

impl Step {
    /// Runs the step, reporting through `progress`; long steps (materialize, train) stop at their next
    /// safe point once `stop` is set, and the step then fails as interrupted. What the step warns of (as
    /// its command would: a sequence without frames, a calibration of low confidence, a shard written
    /// again, a localization's overlaps) comes back for the caller to show.
    ///
    /// # Errors
    /// The library call's errors; a verify that finds a problem; a stop before the step finished.
    pub fn run(&self, progress: &dyn Progress, stop: &AtomicBool) -> Result<Vec<String>> {
        let mut warnings = Vec::new();
        match self {
            Step::Synth { out, scale, seed } => {
                let options = crate::synth::SynthOptions {
                    out: out.clone(),
                    scale: *scale,
                    frames: None,
                    seed: *seed,
                    mirror: None,
                    force: true,
                };
                crate::synth::synthesize(&options, progress)?;
            }
            Step::Ingest { root, out } => {
                let result =
                    crate::ingest::ingest_into(std::slice::from_ref(root), out, true, progress)?;
                warnings.extend(result.warnings(out));
            }
            Step::Sets {
                manifests,
                definition,
                out,
            } => {
                let definition = crate::sets::Definition::load(definition)?;
                crate::sets::write_sets(&definition, manifests, out)?;
            }
            Step::Calibrate {
                sequence,
                out,
                frames,
            } => {
                let options = crate::omni::sequence::Options::new(sequence.clone(), *frames);
                let result = crate::omni::sequence::calibrate_sequence(&options)?;
                result.calibration.save(out)?;
                warnings.extend(result.notes);
            }
            Step::Unwrap {
                manifest,
                calib,
                out,
                filter,
            } => {
                let calibration = crate::omni::Calibration::load(calib)?;
                warnings.extend(calibration.low_confidence_warning(calib));
                let options = crate::omni::batch::Options {
                    inputs: crate::omni::batch::Inputs::Manifest(manifest.clone()),
                    calib: calibration,
                    calib_path: calib.clone(),
                    filter: *filter,
                    apply_masks: false,
                    force: false,
                    out: out.clone(),
                };
                crate::omni::batch::unwrap_all(&options, progress)?;
            }
            Step::Materialize(request) => {
                let done = crate::dataset::write::materialize_request(request, progress, stop)?;
                warnings.extend(done.warnings);
                if done.report.interrupted {
                    return Err(Error::interrupted(format!(
                        "interrupted: the shards of {} are not all written",
                        request.out.display()
                    )));
                }
            }
            Step::Verify { dir } => {
                let index = crate::dataset::read_index(dir)?;
                let problems = crate::dataset::verify(dir, &index, progress);
                if let Some(first) = problems.first() {
                    return Err(Error::damaged(
                        dir,
                        format!(
                            "{} problem(s) found, the first in {}: {}",
                            problems.len(),
                            first.shard,
                            first.problem
                        ),
                    ));
                }
            }
            Step::Pairs {
                from,
                task,
                same,
                count,
                seed,
                out,
            } => {
                let pool = crate::pairs::Pool::open(from)?;
                let request = crate::pairs::list::PairRequest {
                    task: *task,
                    same: *same,
                    kb: None,
                    count: Some(*count),
                    seed: *seed,
                    allow_self: false,
                };
                let sampler = request.sampler(from, pool, None)?.sampler;
                crate::pairs::list::write_pair_list(&sampler, 1, out, progress)?;
            }
            Step::Train { out, options } => {
                let rundir = crate::train::rundir::RunDir { dir: out.clone() };
                let session = crate::train::setup::start(&rundir, options)?;
                let steps = session
                    .config
                    .pairs_per_epoch
                    .div_ceil(session.config.batch);
                progress.start("train", (session.config.epochs * steps) as u64);
                let ended = crate::train::run::train(
                    &rundir,
                    &session.config,
                    session.images,
                    session.sampler,
                    session.trainer,
                    stop,
                    |_, _, _| progress.advance(1),
                )?;
                progress.finish();
                if let crate::train::run::Ended::Interrupted(s) = ended {
                    return Err(Error::interrupted(format!(
                        "interrupted: {} saved after {} epoch(s) and {} step(s)",
                        out.display(),
                        s.epochs_done,
                        s.steps_done
                    )));
                }
            }
            Step::EvaluatePairs { model, pairs, data } => {
                let rundir = crate::train::rundir::RunDir { dir: model.clone() };
                crate::evaluate::evaluate_pairs(
                    &rundir,
                    pairs,
                    data,
                    EVAL_THRESHOLD,
                    crate::train::backend::Compute::Cpu,
                    progress,
                )?;
            }
            Step::EvaluateClassifier { model, data } => {
                let rundir = crate::train::rundir::RunDir { dir: model.clone() };
                crate::evaluate::evaluate_classifier(
                    &rundir,
                    data,
                    crate::train::backend::Compute::Cpu,
                    progress,
                )?;
            }
            Step::Localize {
                models,
                descriptors,
                map,
                tests,
                building,
                out,
            } => {
                let options = crate::localize::run::Options {
                    models: models.clone(),
                    descriptors: descriptors.clone(),
                    map: map.clone(),
                    tests: tests.clone(),
                    unwrapper: None,
                    building: building.clone(),
                    out: out.clone(),
                    device: crate::train::backend::Compute::Cpu,
                };
                warnings.extend(crate::localize::run::run(&options, progress)?.warnings);
            }
            Step::Preview { image, out, seed } => {
                crate::augment::preview::write_sheet(image, out, *seed, PREVIEW_COLUMNS)?;
            }
        }
        Ok(warnings)
    }
}

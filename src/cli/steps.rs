//! A pipeline's steps (`coldforge::pipeline::Step`) as the command lines that do the same: what the
//! demo and `coldforge experiment` print, record in their stages' record and write to commands.sh and
//! the report. The flags live here, with the binary; the tests parse every line back with clap and
//! check that the command would run the same step.

use coldforge::dataset::write::Request;
use coldforge::omni::Filter;
use coldforge::pipeline::Step;
use coldforge::shard::{Codec, Container};
use coldforge::train::config::Objective;
use coldforge::train::setup::TrainOptions;
use coldforge::train::spec::{pool_text, size_text};
use std::path::Path;

fn p(path: &Path) -> String {
    path.display().to_string()
}

/// Arguments from flag and value pairs (a flag alone when its value is empty).
struct Line(Vec<String>);

impl Line {
    fn new(command: &str) -> Line {
        Line(vec![command.to_string()])
    }
    fn arg(&mut self, value: impl Into<String>) -> &mut Line {
        self.0.push(value.into());
        self
    }
    fn flag(&mut self, flag: &str, value: impl Into<String>) -> &mut Line {
        self.0.push(flag.to_string());
        self.0.push(value.into());
        self
    }
    fn path(&mut self, flag: &str, path: &Path) -> &mut Line {
        self.flag(flag, p(path))
    }
    fn done(&mut self) -> Vec<String> {
        std::mem::take(&mut self.0)
    }
}

/// The command line (its arguments, without the program name) that runs the same as `step`.
pub fn command_line(step: &Step) -> Vec<String> {
    match step {
        Step::Synth { out, scale, seed } => Line::new("synth")
            .path("--out", out)
            .flag("--scale", scale.to_string())
            .flag("--seed", seed.to_string())
            .arg("--force")
            .done(),
        Step::Ingest { root, out } => Line::new("ingest")
            .arg(p(root))
            .path("--out", out)
            .arg("--strict")
            .done(),
        Step::Sets {
            manifests,
            definition,
            out,
        } => Line::new("sets")
            .path("--manifests", manifests)
            .path("--definition", definition)
            .path("--out", out)
            .done(),
        Step::Calibrate {
            sequence,
            out,
            frames,
        } => Line::new("calibrate")
            .arg(p(sequence))
            .path("--out", out)
            .flag("--frames", frames.to_string())
            .done(),
        Step::Unwrap {
            manifest,
            calib,
            out,
            filter,
        } => Line::new("unwrap")
            .path("--manifest", manifest)
            .path("--calib", calib)
            .path("--out", out)
            .flag(
                "--filter",
                match filter {
                    Filter::Bilinear => "bilinear",
                    Filter::Area => "area",
                },
            )
            .done(),
        Step::Materialize(r) => materialize_line(r),
        Step::Verify { dir } => Line::new("verify").arg(p(dir)).done(),
        Step::Pairs {
            from,
            task,
            same,
            count,
            seed,
            out,
        } => Line::new("pairs")
            .path("--from", from)
            .flag("--task", task.as_str())
            .flag("--same", same.to_string())
            .flag("--count", count.to_string())
            .flag("--seed", seed.to_string())
            .path("--out", out)
            .done(),
        Step::Train { out, options } => train_line(out, options),
        Step::EvaluatePairs { model, pairs, data } => Line::new("evaluate")
            .path("--model", model)
            .path("--pairs", pairs)
            .path("--data", data)
            .done(),
        Step::EvaluateClassifier { model, data } => {
            let mut line = Line::new("evaluate");
            line.path("--model", model).arg("--data");
            for d in data {
                line.arg(p(d));
            }
            line.done()
        }
        Step::Localize {
            models,
            descriptors,
            map,
            tests,
            building,
            out,
        } => {
            let mut line = Line::new("localize");
            for m in models {
                line.path("--model", m);
            }
            line.flag("--descriptor", descriptors.join(","))
                .path("--map", map)
                .path("--out", out);
            if let Some(b) = building {
                line.path("--building", b);
            }
            line.arg("--test");
            for t in tests {
                line.arg(p(t));
            }
            line.done()
        }
        Step::Preview { image, out, seed } => Line::new("preview")
            .arg(p(image))
            .path("--out", out)
            .flag("--seed", seed.to_string())
            .done(),
    }
}

fn materialize_line(r: &Request) -> Vec<String> {
    let default = Request::new(&r.plan, r.set.clone(), r.out.clone());
    let mut line = Line::new("materialize");
    line.flag("--plan", &r.plan)
        .path("--set", &r.set)
        .path("--out", &r.out)
        .flag("--seed", r.seed.to_string())
        .flag("--name", &r.name);
    if let Some(calib) = &r.calib {
        line.path("--calib", calib);
    }
    if r.codec != default.codec {
        let codec = match r.codec {
            Codec::Jpg => "jpg",
            Codec::Png => "png",
            Codec::Npy => "npy",
        };
        line.flag("--codec", codec);
    }
    if r.container != default.container {
        let container = match r.container {
            Container::TarZst => "tar.zst",
            Container::Tar => "tar",
        };
        line.flag("--container", container);
    }
    if r.quality != default.quality {
        line.flag("--quality", r.quality.to_string());
    }
    if r.shard_size != default.shard_size {
        line.flag("--shard-size", r.shard_size.to_string());
    }
    if r.zstd_level != default.zstd_level {
        line.flag("--zstd-level", r.zstd_level.to_string());
    }
    if r.worker != default.worker {
        line.flag("--worker", format!("{}/{}", r.worker.0, r.worker.1));
    }
    line.done()
}

/// A train step's line: the settings every cell gives, in the order the experiment has always written
/// them, then any other setting that is not `train`'s default.
fn train_line(out: &Path, o: &TrainOptions) -> Vec<String> {
    let default = TrainOptions::new(o.data.clone());
    let siamese = o.objective == Objective::Siamese;
    let mut line = Line::new("train");
    line.path("--out", out).path("--data", &o.data);
    if !siamese {
        line.flag("--objective", "classify");
    }
    line.flag("--arch", &o.arch)
        .flag("--input", size_text(o.input));
    if siamese {
        line.flag("--task", o.task.as_str())
            .flag("--same", o.same.to_string());
    }
    if let Some(n) = o.pairs_per_epoch {
        line.flag("--pairs-per-epoch", n.to_string());
    }
    if let Some(e) = o.epochs {
        line.flag("--epochs", e.to_string());
    }
    line.flag("--batch", o.batch.to_string())
        .flag("--lr", o.lr.to_string());
    if siamese {
        line.flag("--margin", o.margin.to_string());
    }
    line.flag("--pool", pool_text(o.pool));
    if let Some(head) = &o.head {
        line.flag("--head", head);
    }
    line.flag("--seed", o.seed.to_string());
    match o.imagenet {
        Some(true) => {
            line.arg("--imagenet");
        }
        Some(false) => {
            line.arg("--no-imagenet");
        }
        None => {}
    }
    if let Some(m) = o.place_cell {
        line.flag("--place-cell", m.to_string());
    }
    if let Some(init) = &o.init {
        line.path("--init", init);
    }
    if let Some(plan) = &o.plan {
        line.flag("--plan", plan);
    }
    if o.plan_seed != default.plan_seed {
        line.flag("--plan-seed", o.plan_seed.to_string());
    }
    if let Some(kb) = o.kb {
        line.flag("--kb", kb.to_string());
    }
    if o.lr_schedule != default.lr_schedule {
        line.flag("--lr-schedule", o.lr_schedule.name());
    }
    if o.momentum != default.momentum {
        line.flag("--momentum", o.momentum.to_string());
    }
    if let Some(file) = &o.pretrained {
        line.path("--pretrained", file);
    }
    if o.skip_bad_samples {
        line.arg("--skip-bad-samples");
    }
    if let Some(n) = o.keep_checkpoints {
        line.flag("--keep-checkpoints", n.to_string());
    }
    if let Some(bytes) = o.max_memory {
        line.flag("--max-memory", format!("{bytes}B"));
    }
    if o.device != default.device {
        line.flag("--device", o.device.name());
    }
    line.done()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::{Cli, Command};
    use clap::Parser;
    use coldforge::pairs::Task;
    use std::path::PathBuf;

    fn parse(args: &[String]) -> Command {
        let argv = std::iter::once("coldforge".to_string()).chain(args.iter().cloned());
        Cli::try_parse_from(argv)
            .unwrap_or_else(|e| panic!("{args:?}: {e}"))
            .command
    }

    fn layout() -> coldforge::experiment::Layout {
        coldforge::experiment::Layout {
            out: PathBuf::from("ex out"),
            building: PathBuf::from("b"),
            seed: 7,
        }
    }

    /// Every cell of every table, under the experiment's default recipe and each start.
    fn cells() -> Vec<coldforge::experiment::Cell> {
        let mut all = Vec::new();
        for init in ["places", "rooms", "scratch"] {
            let argv = [
                "coldforge",
                "experiment",
                "--building",
                "b",
                "--table",
                "all",
            ];
            let argv = argv.iter().copied().chain(["--out", "o", "--init", init]);
            let Command::Experiment(args) = Cli::try_parse_from(argv).unwrap().command else {
                unreachable!()
            };
            let recipe = args.recipe.recipe(7).unwrap();
            let epoch = coldforge::experiment::cells::EpochPairs {
                set1_images: 170,
                set2_samples: 672,
            };
            let tables = coldforge::experiment::PaperTable::ALL;
            all.extend(coldforge::experiment::cells::all(
                &tables,
                &recipe,
                &layout(),
                epoch,
            ));
        }
        all
    }

    #[test]
    fn every_cells_train_line_gives_the_same_options() {
        let cells = cells();
        assert!(cells.len() > 20, "{}", cells.len());
        for cell in cells {
            let out = coldforge::experiment::run_dir(&layout(), &cell.name);
            let line = command_line(&Step::Train {
                out: out.clone(),
                options: Box::new(cell.train.clone()),
            });
            let Command::Train(args) = parse(&line) else {
                panic!("{line:?}")
            };
            assert_eq!(args.out, out);
            assert_eq!(
                crate::cmd::train::options(&args).unwrap(),
                cell.train,
                "{line:?}"
            );
        }
    }

    #[test]
    fn a_train_line_carries_every_setting_that_is_not_the_default() {
        let options = TrainOptions {
            plan: Some("small".into()),
            plan_seed: 3,
            kb: Some(18.5),
            lr_schedule: coldforge::train::schedule::LrSchedule::Cosine,
            momentum: 0.5,
            pretrained: Some("w.pth".into()),
            skip_bad_samples: true,
            keep_checkpoints: Some(2),
            max_memory: Some(1_048_576.0),
            imagenet: Some(false),
            pairs_per_epoch: None,
            epochs: None,
            head: None,
            ..TrainOptions::new("p/panoramas.csv".into())
        };
        let line = command_line(&Step::Train {
            out: "run".into(),
            options: Box::new(options.clone()),
        });
        let Command::Train(args) = parse(&line) else {
            panic!("{line:?}")
        };
        assert_eq!(
            crate::cmd::train::options(&args).unwrap(),
            options,
            "{line:?}"
        );
    }

    #[test]
    fn a_materialize_line_gives_the_same_request() {
        let plain = Request::new("small", "p/panoramas.csv".into(), "s h".into());
        let every = Request {
            calib: Some("c.json".into()),
            name: "x".into(),
            seed: 9,
            codec: Codec::Png,
            quality: 80,
            shard_size: 10,
            zstd_level: 5,
            container: Container::Tar,
            worker: (1, 3),
            ..plain.clone()
        };
        for request in [plain, every] {
            let line = command_line(&Step::Materialize(request.clone()));
            let Command::Materialize(args) = parse(&line) else {
                panic!("{line:?}")
            };
            assert_eq!(crate::cmd::materialize::request(&args).unwrap(), request);
        }
    }

    #[test]
    fn every_other_steps_line_parses_to_its_settings() {
        let path = |s: &str| PathBuf::from(s);
        let steps = [
            Step::Synth {
                out: path("b"),
                scale: 0.1,
                seed: 3,
            },
            Step::Ingest {
                root: path("b"),
                out: path("m"),
            },
            Step::Sets {
                manifests: path("m"),
                definition: path("d.json"),
                out: path("s"),
            },
            Step::Calibrate {
                sequence: path("b/seq"),
                out: path("c.json"),
                frames: 40,
            },
            Step::Unwrap {
                manifest: path("s/a.csv"),
                calib: path("c.json"),
                out: path("p"),
                filter: Filter::Area,
            },
            Step::Verify { dir: path("z") },
            Step::Pairs {
                from: path("p.csv"),
                task: Task::Room,
                same: 0.5,
                count: 70,
                seed: 3,
                out: path("e.csv"),
            },
            Step::EvaluatePairs {
                model: path("r"),
                pairs: path("e.csv"),
                data: path("p.csv"),
            },
            Step::EvaluateClassifier {
                model: path("r"),
                data: vec![path("a.csv"), path("b.csv")],
            },
            Step::Localize {
                models: vec![path("r1"), path("r2")],
                descriptors: vec!["cnn".into(), "hog".into()],
                map: path("map.csv"),
                tests: vec![path("t1.csv"), path("t2.csv")],
                building: Some(path("b/synth.json")),
                out: path("loc"),
            },
            Step::Preview {
                image: path("a.png"),
                out: path("sheet.png"),
                seed: 3,
            },
        ];
        for step in &steps {
            let line = command_line(step);
            let same = match (step, parse(&line)) {
                (Step::Synth { out, scale, seed }, Command::Synth(a)) => {
                    (&a.out, a.scale, a.seed, a.force, a.frames) == (out, *scale, *seed, true, None)
                }
                (Step::Ingest { root, out }, Command::Ingest(a)) => {
                    a.roots == [root.clone()] && &a.out == out && a.strict
                }
                (
                    Step::Sets {
                        manifests,
                        definition,
                        out,
                    },
                    Command::Sets(a),
                ) => {
                    (&a.manifests, a.definition.as_ref(), &a.out, &a.preset)
                        == (manifests, Some(definition), out, &None)
                }
                (
                    Step::Calibrate {
                        sequence,
                        out,
                        frames,
                    },
                    Command::Calibrate(a),
                ) => {
                    (&a.seqdir, &a.out, a.frames, a.size.as_str())
                        == (sequence, out, *frames, "128x512")
                }
                (
                    Step::Unwrap {
                        manifest,
                        calib,
                        out,
                        filter,
                    },
                    Command::Unwrap(a),
                ) => {
                    a.manifest.as_ref() == Some(manifest)
                        && (&a.calib, &a.out) == (calib, out)
                        && Filter::from(a.filter) == *filter
                        && (a.size.is_none() && !a.apply_masks && !a.force)
                }
                (Step::Verify { dir }, Command::Verify(a)) => &a.dir == dir,
                (
                    Step::Pairs {
                        from,
                        task,
                        same,
                        count,
                        seed,
                        out,
                    },
                    Command::Pairs(a),
                ) => {
                    (&a.from, Task::from(a.task), a.same, a.count, a.seed, &a.out)
                        == (from, *task, *same, Some(*count), *seed, out)
                        && (a.epochs, a.kb, a.with.is_none(), a.allow_self)
                            == (1, None, true, false)
                }
                (Step::EvaluatePairs { model, pairs, data }, Command::Evaluate(a)) => {
                    (&a.model, a.pairs.as_ref(), &a.data)
                        == (model, Some(pairs), &vec![data.clone()])
                        && a.threshold == coldforge::pipeline::EVAL_THRESHOLD
                }
                (Step::EvaluateClassifier { model, data }, Command::Evaluate(a)) => {
                    (&a.model, &a.pairs, &a.data) == (model, &None, data)
                }
                (
                    Step::Localize {
                        models,
                        descriptors,
                        map,
                        tests,
                        building,
                        out,
                    },
                    Command::Localize(a),
                ) => {
                    (
                        &a.model,
                        &a.descriptor,
                        &a.map,
                        &a.test,
                        &a.building,
                        &a.out,
                    ) == (models, descriptors, map, tests, building, out)
                        && a.calib.is_none()
                }
                (Step::Preview { image, out, seed }, Command::Preview(a)) => {
                    (&a.input, &a.out, a.seed, a.columns)
                        == (image, out, *seed, coldforge::pipeline::PREVIEW_COLUMNS)
                }
                _ => false,
            };
            assert!(same, "{step:?} → {line:?}");
        }
    }
}

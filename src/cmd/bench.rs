//! `coldforge bench`: built-in benchmarks a user can run on their own machine.

use crate::cli::GlobalArgs;
use crate::cli::args::CodecArg;
use anyhow::Context;
use clap::{Args, Subcommand};
use coldforge::bench::{Timing, time};
use coldforge::omni::{Calibration, Filter, UnwrapMap, calibrate, unwrap_into};
use coldforge::synth::{self, camera, path::Pose, plan::FloorPlan, render};
use std::path::PathBuf;

/// Built-in benchmarks. Each reports the median time per item over repeated runs on one thread (the
/// figures docs/performance.md records), as a table or, with --json, per item: median µs and the settings.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// What to benchmark.
    #[command(subcommand)]
    pub what: BenchWhat,
}

/// The benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchWhat {
    /// Unwrapping: JPEG decode of the source, map building, applying the map (bilinear, area), PNG encode.
    #[command(
        after_help = "Examples:\n  coldforge bench unwrap\n  coldforge bench unwrap --image frame.jpeg --calib calib.json --export bench-out\n  python3 bench/unwrap_opencv.py bench-out   # OpenCV's cv2.remap on the same image and map"
    )]
    Unwrap(UnwrapBench),
    /// Every effect on one 128×512 panorama, one thread.
    #[command(
        after_help = "Examples:\n  coldforge bench effects\n  coldforge bench effects --image pano.png --export bench-fx\n  python3 bench/effects_opencv.py bench-fx   # the OpenCV equivalents on the same image"
    )]
    Effects(EffectsBench),
    /// Materialize the paper plan end to end: N sources × 352 variants (977,856 images for the default
    /// 2778), reporting images/s, bytes per image and peak memory.
    #[command(
        after_help = "Examples:\n  coldforge bench materialize                       # the paper's full 2778 × 352\n  coldforge bench materialize --sources 200 --codec png --json"
    )]
    Materialize(MaterializeBench),
    /// Pair sampling: a million pairs (room and pose task) over a pool of the paper's training size, alone
    /// and with their CSV rows formatted (written to nowhere), reporting pairs/s.
    #[command(
        after_help = "Examples:\n  coldforge bench pairs\n  coldforge bench pairs --from sets/training1.csv --count 977856 --json"
    )]
    Pairs(PairsBench),
    /// The training step (forward both branches, contrastive loss, backward, SGD) per architecture and
    /// input size: step time, pairs/s and peak memory, each configuration in a process of its own.
    #[command(
        after_help = "Examples:\n  coldforge bench train                                   # simple1, simple2, alexnet, vgg16 at 128x512 and 32x128\n  coldforge bench train --arch simple2 --input 32x128 --steps 5 --json\n  python3 bench/train_torch.py                            # PyTorch on the CPU, same networks and batch"
    )]
    Train(TrainBench),
    /// Nearest-neighbour queries: kiddo's k-d tree against a brute-force scan, at the paper's map size
    /// (556) and at one million random descriptors.
    #[command(
        after_help = "Examples:\n  coldforge bench knn\n  coldforge bench knn --dim 10 --json"
    )]
    Knn(KnnBench),
}

/// Options of `bench knn`.
#[derive(Debug, Args)]
pub struct KnnBench {
    /// Descriptor size (the paper's default head gives 5).
    #[arg(long, default_value_t = 5, value_name = "D")]
    pub dim: usize,
    /// Queries per measurement (the brute-force scan of a million descriptors gets a hundredth of them).
    #[arg(long, default_value_t = 20_000, value_name = "N")]
    pub queries: usize,
}

/// Options of `bench train`.
#[derive(Debug, Args)]
pub struct TrainBench {
    /// Architectures, comma separated.
    #[arg(
        long,
        default_value = "simple1,simple2,alexnet,vgg16",
        value_name = "ARCHS"
    )]
    pub arch: String,
    /// Input sizes, comma separated.
    #[arg(long, default_value = "128x512,32x128", value_name = "SIZES")]
    pub input: String,
    /// Pairs per step.
    #[arg(long, default_value_t = 16, value_name = "B")]
    pub batch: usize,
    /// Timed steps per configuration (after one untimed).
    #[arg(long, default_value_t = 3, value_name = "N")]
    pub steps: usize,
    /// Run one configuration `ARCH@HxW` in this process (what the benchmark starts for each).
    #[arg(long, hide = true, value_name = "ARCH@HxW")]
    pub one: Option<String>,
}

/// Options of `bench pairs`.
#[derive(Debug, Args)]
pub struct PairsBench {
    /// Pairs per timed run.
    #[arg(long, default_value_t = 1_000_000, value_name = "N")]
    pub count: usize,
    /// A set manifest or shard folder to draw from (default: 8486 images in 9 rooms at random positions,
    /// the size of the paper's training set 1).
    #[arg(long, value_name = "CSV|DIR")]
    pub from: Option<PathBuf>,
    /// Timed runs per item.
    #[arg(long, default_value_t = 5, value_name = "N")]
    pub runs: usize,
}

/// Options of `bench materialize`.
#[derive(Debug, Args)]
pub struct MaterializeBench {
    /// Sources: shifted copies of the panorama (2778 = the paper's seq2_cloudy3).
    #[arg(long, default_value_t = 2778, value_name = "N")]
    pub sources: usize,
    /// The panorama to copy (default: a built-in synthetic 128×512 panorama).
    #[arg(long, value_name = "FILE")]
    pub image: Option<PathBuf>,
    /// Image codec.
    #[arg(long, value_enum, default_value_t = CodecArg::Jpg)]
    pub codec: CodecArg,
    /// JPEG quality.
    #[arg(long, default_value_t = 95, value_name = "Q")]
    pub quality: u8,
    /// zstd level of the sample frames.
    #[arg(long, default_value_t = 3, value_name = "L")]
    pub zstd_level: i32,
    /// Where to write the shards (default: a temporary folder under --out's parent, removed afterwards).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// Options of `bench effects`.
#[derive(Debug, Args)]
pub struct EffectsBench {
    /// A panorama (default: a built-in synthetic 128×512 panorama).
    #[arg(long, value_name = "FILE")]
    pub image: Option<PathBuf>,
    /// Timed runs per effect.
    #[arg(long, default_value_t = 300, value_name = "N")]
    pub runs: usize,
    /// Write the panorama here (pano.png), for bench/effects_opencv.py.
    #[arg(long, value_name = "DIR")]
    pub export: Option<PathBuf>,
}

/// Options of `bench unwrap`.
#[derive(Debug, Args)]
pub struct UnwrapBench {
    /// An omni JPEG to unwrap (default: a built-in synthetic 640×480 frame).
    #[arg(long, value_name = "FILE")]
    pub image: Option<PathBuf>,
    /// Its calibration (default: estimated from the image; for the built-in frame, its true mirror).
    #[arg(long, value_name = "FILE")]
    pub calib: Option<PathBuf>,
    /// Timed runs per item.
    #[arg(long, default_value_t = 300, value_name = "N")]
    pub runs: usize,
    /// Write the source image, the calibration and our bilinear panorama here, for bench/unwrap_opencv.py.
    #[arg(long, value_name = "DIR")]
    pub export: Option<PathBuf>,
}

/// Runs `bench`.
pub fn run(args: &BenchArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    match &args.what {
        BenchWhat::Unwrap(b) => unwrap_bench(b, global),
        BenchWhat::Effects(b) => effects_bench(b, global),
        BenchWhat::Materialize(b) => materialize_bench(b, global),
        BenchWhat::Pairs(b) => pairs_bench(b, global),
        BenchWhat::Train(b) => train_bench(b, global),
        BenchWhat::Knn(b) => knn_bench(b, global),
    }
}

/// A pool the size of the paper's training set 1 (8486 images, 9 rooms), at seeded random positions.
fn builtin_pool() -> anyhow::Result<coldforge::pairs::Pool> {
    use rand::Rng as _;
    let mut rng = coldforge::seed::rng(coldforge::seed::derive(1, "bench-pairs", 0));
    let rooms = coldforge::cold::FREIBURG_A_ROOMS;
    let rows = (0..8486)
        .map(|i| {
            let room = rooms[rng.random_range(0..rooms.len())];
            let (x, y) = (rng.random_range(-10.0..10.0), rng.random_range(-5.0..5.0));
            (format!("bench-{i:05}"), room.to_string(), x, y)
        })
        .collect();
    Ok(coldforge::pairs::Pool::new("built-in pool", rows)?)
}

fn pairs_bench(b: &PairsBench, global: &GlobalArgs) -> anyhow::Result<()> {
    use coldforge::pairs::{PairConfig, PairSampler, Task};
    let pool = match &b.from {
        Some(path) => coldforge::pairs::Pool::open(path)?,
        None => builtin_pool()?,
    };
    let source = b
        .from
        .as_ref()
        .map_or("built-in pool (8486 images, 9 rooms)".to_string(), |p| {
            p.display().to_string()
        });
    let images = pool.len();
    let mut results = Vec::new();
    for task in [Task::Room, Task::Pose] {
        let config = PairConfig {
            task,
            same: 0.5,
            k_b: 2.0 * pool.max_distance().max(1.0),
            count: b.count,
            seed: 1,
            allow_self: false,
        };
        let sampler = PairSampler::new(pool.clone(), None, config)?;
        let mut epoch = 0;
        results.push(time(
            &format!("{} task: sample {} pairs", task.as_str(), b.count),
            b.runs,
            || {
                epoch += 1;
                sampler.epoch(epoch).map(|p| p.label).sum::<f64>()
            },
        ));
        results.push(time(
            &format!(
                "{} task: sample {} pairs and format their CSV rows",
                task.as_str(),
                b.count
            ),
            b.runs,
            || {
                epoch += 1;
                let mut w = csv::Writer::from_writer(std::io::sink());
                for p in sampler.epoch(epoch) {
                    w.write_record(sampler.row(epoch, &p))
                        .expect("a sink takes anything");
                }
            },
        ));
    }
    let per_s = |t: &Timing| b.count as f64 / (t.median_us * 1e-6);
    if global.json {
        let items: Vec<serde_json::Value> = results
            .iter()
            .map(|t| serde_json::json!({ "item": t.item, "median_us": t.median_us, "min_us": t.min_us, "runs": t.runs, "pairs_per_s": per_s(t) }))
            .collect();
        return crate::cli::print_json(&serde_json::json!({
            "bench": "pairs",
            "settings": { "source": source, "images": images, "count": b.count, "same": 0.5, "threads": 1, "runs": b.runs },
            "items": items,
        }));
    }
    println!(
        "bench pairs: {source}, {images} images, {} pairs per run, one thread, {} runs",
        b.count, b.runs
    );
    for t in &results {
        println!(
            "  {:<62} median {:>8.3} s   {:>12.0} pairs/s",
            t.item,
            t.median_us * 1e-6,
            per_s(t)
        );
    }
    Ok(())
}

/// The built-in frame: the synthetic camera in the corridor, cloudy, as JPEG, with its true calibration.
fn builtin_frame() -> anyhow::Result<(Vec<u8>, Calibration)> {
    let (w, h) = synth::IMAGE_SIZE;
    let mirror = camera::Mirror::from_seed(synth::DEFAULT_SEED, w, h);
    let plan = FloorPlan::freiburg_a();
    let scene = render::Scene::new(&plan);
    let geometry = camera::render_geometry();
    let pano = render::render_panorama(
        &scene,
        coldforge::cold::Condition::Cloudy,
        &Pose {
            time_us: 0,
            x: -2.0,
            y: 0.1,
            yaw: 0.2,
        },
        &geometry,
    );
    let img = camera::MirrorWarp::new(&mirror, w, h, geometry.width, geometry.height)
        .apply(&pano, 2.5, 1);
    let calib = Calibration {
        cx: mirror.cx,
        cy: mirror.cy,
        r_inner: mirror.r_inner,
        r_outer: mirror.r_outer,
        height: 128,
        width: 512,
        theta0_deg: 0.0,
        masks: synth::robot_masks(512, 128),
    };
    Ok((
        coldforge::image_io::encode_jpeg_portable(&img, synth::JPEG_QUALITY)?,
        calib,
    ))
}

fn unwrap_bench(b: &UnwrapBench, global: &GlobalArgs) -> anyhow::Result<()> {
    let (jpeg, calib, source) = match &b.image {
        Some(path) => {
            let bytes =
                std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
            let calib = match &b.calib {
                Some(c) => Calibration::load(c)?,
                None => {
                    let grey = image::load_from_memory(&bytes)
                        .with_context(|| format!("cannot decode {}", path.display()))?
                        .to_luma8();
                    calibrate::estimate(&[grey])?.calibration(128, 512)
                }
            };
            (bytes, calib, path.display().to_string())
        }
        None => {
            let (bytes, calib) = builtin_frame()?;
            (
                bytes,
                b.calib
                    .as_ref()
                    .map(|c| Calibration::load(c))
                    .transpose()?
                    .unwrap_or(calib),
                "built-in synthetic frame".to_string(),
            )
        }
    };
    let decode = || {
        image::load_from_memory_with_format(&jpeg, image::ImageFormat::Jpeg).map(|i| i.to_rgb8())
    };
    let src = decode().context("cannot decode the source JPEG")?;
    let (w, h) = src.dimensions();
    let mut results: Vec<Timing> = vec![time("jpeg decode (image crate)", b.runs, decode)];
    let build_runs = (b.runs / 30).max(3);
    results.push(time("map build, bilinear", build_runs, || {
        UnwrapMap::new(&calib, w, h, Filter::Bilinear)
    }));
    results.push(time("map build, area", build_runs, || {
        UnwrapMap::new(&calib, w, h, Filter::Area)
    }));
    let mut out = image::RgbImage::new(calib.width, calib.height);
    let mut taps = Vec::new();
    for (name, filter) in [
        ("unwrap, bilinear", Filter::Bilinear),
        ("unwrap, area", Filter::Area),
    ] {
        let map = UnwrapMap::new(&calib, w, h, filter)?;
        taps.push(map.mean_taps());
        results.push(time(name, b.runs, || unwrap_into(&src, &map, &mut out)));
    }
    let map = UnwrapMap::new(&calib, w, h, Filter::Bilinear)?;
    unwrap_into(&src, &map, &mut out);
    results.push(time("png encode of the panorama", b.runs.min(100), || {
        let mut buf = std::io::Cursor::new(Vec::new());
        out.write_to(&mut buf, image::ImageFormat::Png)
            .map(|_| buf.into_inner().len())
    }));
    if let Some(dir) = &b.export {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        std::fs::write(dir.join("source.jpeg"), &jpeg)?;
        calib.save(&dir.join("calib.json"))?;
        out.save(dir.join("pano_bilinear.png"))?;
    }
    let settings = serde_json::json!({
        "source": source, "source_size": [w, h], "panorama_size": [calib.height, calib.width],
        "threads": 1, "runs": b.runs, "taps_per_pixel": { "bilinear": taps[0], "area": taps[1] },
    });
    if global.json {
        return crate::cli::print_json(
            &serde_json::json!({ "bench": "unwrap", "settings": settings, "items": results }),
        );
    }
    println!(
        "bench unwrap: {source}, {w}×{h} → {}×{}, one thread, {} runs",
        calib.height, calib.width, b.runs
    );
    for t in &results {
        println!(
            "  {:<32} median {:>9.1} µs   min {:>9.1} µs",
            t.item, t.median_us, t.min_us
        );
    }
    println!(
        "  area filter: {:.1} taps per pixel on average (bilinear: {:.1})",
        taps[1], taps[0]
    );
    Ok(())
}

/// The recipes `bench effects` times, one per effect (and the light shapes), with the paper's parameters.
pub const EFFECT_RECIPES: [&str; 11] = [
    "brightness(50)",
    "brightness(-50)",
    "contrast(1.35)",
    "equalize",
    "sharpen",
    "blur",
    "saturation(1.7)",
    "rotate(115)",
    "light(shape=circle, cx=100, cy=60, size=40, peak=160, sign=-1)",
    "light(shape=square, cx=510, cy=30, size=40, peak=100, sign=+1)",
    "light(shape=trapezoid, cx=300, cy=90, size=40, peak=160, sign=+1)",
];

/// The panorama a bench works on: the given file, or a built-in synthetic one (128×512, cloudy, large office).
fn bench_panorama(image: Option<&PathBuf>) -> anyhow::Result<(image::RgbImage, String)> {
    Ok(match image {
        Some(p) => (
            image::open(p)
                .with_context(|| format!("cannot read {}", p.display()))?
                .to_rgb8(),
            p.display().to_string(),
        ),
        None => {
            let plan = FloorPlan::freiburg_a();
            let scene = render::Scene::new(&plan);
            let g = render::PanoramaGeometry::standard(512, 128);
            let pose = Pose {
                time_us: 0,
                x: 5.0,
                y: 2.2,
                yaw: 1.0,
            };
            (
                render::render_panorama(&scene, coldforge::cold::Condition::Cloudy, &pose, &g),
                "built-in synthetic panorama".to_string(),
            )
        }
    })
}

/// Peak resident memory of this process (Linux: VmHWM), in MiB.
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    Some(kb / 1024.0)
}

fn materialize_bench(b: &MaterializeBench, global: &GlobalArgs) -> anyhow::Result<()> {
    use coldforge::dataset::{Config, Settings, Source};
    let (img, source) = bench_panorama(b.image.as_ref())?;
    if b.sources == 0 {
        anyhow::bail!("--sources must be at least 1");
    }
    let w = img.width();
    // Shifted copies: each source a different rotation of the panorama.
    let sources: Vec<Source> = (0..b.sources)
        .map(|k| {
            let key = format!("bench-{k:05}");
            let shifted = coldforge::augment::geometric::rotate(
                &img,
                360.0 * (k % w as usize) as f64 / f64::from(w),
            );
            let frame = coldforge::manifest::FrameRecord {
                key,
                lab: String::new(),
                part: String::new(),
                seq: "seq2_cloudy3".into(),
                condition: coldforge::cold::Condition::Cloudy,
                repeat: 3,
                file: String::new(),
                time_us: k as i64,
                x: k as f64 * 0.01,
                y: 0.0,
                yaw: 0.0,
                room: "CR-A".into(),
                width: w,
                height: img.height(),
            };
            Source {
                frame,
                set: "bench".into(),
                image: shifted,
            }
        })
        .collect();
    let codec = b.codec.into();
    let settings = Settings {
        name: "bench".into(),
        seed: 1,
        codec,
        quality: b.quality,
        shard_size: 4096,
        zstd_level: b.zstd_level,
    };
    let config = Config::new(coldforge::plan::Plan::paper(), &sources, &settings)?;
    let temp = match &b.out {
        Some(_) => None,
        None => Some(
            tempfile::Builder::new()
                .prefix("coldforge-bench-")
                .tempdir_in(".")
                .context("cannot create a temporary folder here")?,
        ),
    };
    let out = b
        .out
        .clone()
        .unwrap_or_else(|| temp.as_ref().expect("made above").path().to_path_buf());
    let bar = global.bars();
    let started = std::time::Instant::now();
    let report = coldforge::dataset::materialize(&out, &config, &sources, (0, 1), &bar)?;
    let seconds = started.elapsed().as_secs_f64();
    let index = coldforge::dataset::read_index(&out)?;
    let bytes: u64 = index.shards.iter().map(|s| s.bytes).sum();
    let rate = report.samples_written as f64 / seconds;
    let per_image = bytes as f64 / config.total() as f64;
    let rss = peak_rss_mib();
    if global.json {
        return crate::cli::print_json(&serde_json::json!({
            "bench": "materialize", "source": source, "sources": b.sources, "variants": config.plan.variants(),
            "images": config.total(), "codec": codec, "quality": b.quality, "encoder": config.encoder, "threads": rayon::current_num_threads(),
            "seconds": seconds, "images_per_second": rate, "bytes_per_image": per_image, "peak_rss_mib": rss,
        }));
    }
    println!(
        "bench materialize: {} sources × {} = {} images ({codec:?}, q{}), {} threads: {seconds:.1} s, {rate:.0} images/s, {per_image:.0} bytes/image, peak RSS {:.0} MiB",
        b.sources,
        config.plan.variants(),
        config.total(),
        b.quality,
        rayon::current_num_threads(),
        rss.unwrap_or(f64::NAN)
    );
    Ok(())
}

fn effects_bench(b: &EffectsBench, global: &GlobalArgs) -> anyhow::Result<()> {
    let (img, source) = bench_panorama(b.image.as_ref())?;
    let mut results = Vec::new();
    let mut work = img.clone();
    for text in EFFECT_RECIPES {
        let recipe = coldforge::augment::Recipe::parse(text)?;
        // In place on a copy refreshed each run, so every run starts from the same image; the copy's cost
        // is timed alone below and is not part of any effect.
        results.push(time(text, b.runs, || {
            work.copy_from_slice(&img);
            recipe.apply_mut(&mut work);
        }));
    }
    let copy = time("(copy of the image, included above)", b.runs, || {
        work.copy_from_slice(&img)
    });
    for t in &mut results {
        t.median_us = (t.median_us - copy.median_us).max(0.0);
        t.min_us = (t.min_us - copy.min_us).max(0.0);
    }
    results.push(copy);
    if let Some(dir) = &b.export {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        img.save(dir.join("pano.png"))?;
    }
    let settings = serde_json::json!({ "source": source, "size": [img.height(), img.width()], "threads": 1, "runs": b.runs, "copy_subtracted": true });
    if global.json {
        return crate::cli::print_json(
            &serde_json::json!({ "bench": "effects", "settings": settings, "items": results }),
        );
    }
    println!(
        "bench effects: {source}, {}×{}, one thread, {} runs (the image copy before each run subtracted)",
        img.height(),
        img.width(),
        b.runs
    );
    for t in &results {
        println!(
            "  {:<66} median {:>8.1} µs   min {:>8.1} µs",
            t.item, t.median_us, t.min_us
        );
    }
    Ok(())
}

/// One training-step configuration, timed in this process.
fn train_one(
    arch: &str,
    input: &str,
    batch: usize,
    steps: usize,
) -> anyhow::Result<serde_json::Value> {
    use coldforge::train::data::{Batch, InputSpec};
    use coldforge::train::model::{Arch, ModelSpec};
    use rand::Rng as _;
    let (h, w) = crate::cli::args::parse_size(input)?;
    let (h, w) = (h as usize, w as usize);
    let spec = ModelSpec {
        arch: Arch::parse(arch)?,
        head: vec![500, 500, 5],
        input: [h, w],
    };
    let mut trainer = coldforge::train::run::Trainer::new(&spec, 0.001, 0.9, 2.0, 1)?;
    let mut rng = coldforge::seed::rng(1);
    let mut pixels = || {
        (0..batch * 3 * h * w)
            .map(|_| rng.random::<f32>())
            .collect::<Vec<f32>>()
    };
    let data = Batch {
        a: pixels(),
        b: pixels(),
        labels: (0..batch).map(|i| (i % 2) as f32).collect(),
        len: batch,
        skipped: Vec::new(),
    };
    let input = InputSpec {
        h,
        w,
        imagenet: false,
        skip_bad: false,
    };
    let t = time(&format!("{arch} {input:?}"), steps, || {
        trainer.step(&data, input)
    });
    Ok(serde_json::json!({
        "arch": arch, "input": [h, w], "batch": batch, "steps": t.runs,
        "step_s": t.median_us * 1e-6, "min_step_s": t.min_us * 1e-6,
        "pairs_per_s": batch as f64 / (t.median_us * 1e-6),
        "peak_rss_mib": peak_rss_mib(),
        "backend": coldforge::train::backend::NAME,
    }))
}

fn train_bench(b: &TrainBench, global: &GlobalArgs) -> anyhow::Result<()> {
    if let Some(one) = &b.one {
        let (arch, input) = one.split_once('@').context("--one ARCH@HxW")?;
        let result = match train_one(arch, input, b.batch, b.steps) {
            Ok(v) => v,
            Err(e) => {
                serde_json::json!({ "arch": arch, "input": input, "error": format!("{e:#}") })
            }
        };
        return crate::cli::print_json(&result);
    }
    let exe = std::env::current_exe().context("cannot find the coldforge executable")?;
    let mut results = Vec::new();
    if !global.json {
        println!(
            "bench train: batch {} pairs (2 × {} images), {} timed steps, backend {}, {} threads",
            b.batch,
            b.batch,
            b.steps,
            coldforge::train::backend::NAME,
            rayon::current_num_threads()
        );
    }
    for input in b.input.split(',') {
        for arch in b.arch.split(',') {
            let out = std::process::Command::new(&exe)
                .args([
                    "--threads",
                    &rayon::current_num_threads().to_string(),
                    "bench",
                    "train",
                ])
                .args(["--one", &format!("{arch}@{input}")])
                .args([
                    "--batch",
                    &b.batch.to_string(),
                    "--steps",
                    &b.steps.to_string(),
                ])
                .output()
                .context("cannot start the benchmark process")?;
            let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|_| {
                serde_json::json!({ "arch": arch, "input": input,
                    "error": format!("the benchmark process failed: {}", String::from_utf8_lossy(&out.stderr).trim()) })
            });
            if !global.json {
                match v.get("error") {
                    Some(e) => println!(
                        "  {arch:<10} {input:<8} skipped: {}",
                        e.as_str().unwrap_or("")
                    ),
                    None => println!(
                        "  {arch:<10} {input:<8} step {:>8.3} s   {:>8.2} pairs/s   peak RSS {:>7.0} MiB",
                        v["step_s"].as_f64().unwrap_or(f64::NAN),
                        v["pairs_per_s"].as_f64().unwrap_or(f64::NAN),
                        v["peak_rss_mib"].as_f64().unwrap_or(f64::NAN)
                    ),
                }
            }
            results.push(v);
        }
    }
    if global.json {
        return crate::cli::print_json(&serde_json::json!({
            "bench": "train",
            "settings": { "batch": b.batch, "steps": b.steps, "backend": coldforge::train::backend::NAME, "threads": rayon::current_num_threads() },
            "items": results,
        }));
    }
    Ok(())
}

fn knn_bench(b: &KnnBench, global: &GlobalArgs) -> anyhow::Result<()> {
    use coldforge::localize::knn::MapIndex;
    use rand::Rng as _;
    use std::time::Instant;
    let mut rng = coldforge::seed::rng(coldforge::seed::derive(1, "bench-knn", 0));
    let mut random = |n: usize| -> Vec<Vec<f32>> {
        (0..n)
            .map(|_| (0..b.dim).map(|_| rng.random::<f32>()).collect())
            .collect()
    };
    let queries = random(b.queries.max(100));
    let mut items = Vec::new();
    for size in [556usize, 1_000_000] {
        let map = random(size);
        let t = Instant::now();
        let tree = MapIndex::new(&map)?;
        let build_s = t.elapsed().as_secs_f64();
        let scan = MapIndex::brute_force(&map)?;
        let per_s = |index: &MapIndex, n: usize, k: usize| -> anyhow::Result<(f64, usize)> {
            let t = Instant::now();
            let mut check = 0usize;
            for q in &queries[..n] {
                check = check.wrapping_add(index.nearest_n(q, k)?[0].index);
            }
            Ok((n as f64 / t.elapsed().as_secs_f64(), check))
        };
        let scan_n = if size > 10_000 {
            (queries.len() / 100).max(10)
        } else {
            queries.len()
        };
        // k = 1 (localization) and 6 = round(1 % of the paper's 556-image map) (Recall@1 %).
        for k in [1usize, 6] {
            let (tree_qps, a) = per_s(&tree, scan_n, k)?;
            let (scan_qps, c) = per_s(&scan, scan_n, k)?;
            anyhow::ensure!(a == c, "the tree and the scan disagree (map {size}, k {k})");
            let (tree_qps, _) = if scan_n < queries.len() {
                per_s(&tree, queries.len(), k)?
            } else {
                (tree_qps, a)
            };
            items.push(serde_json::json!({
                "map": size, "dim": b.dim, "k": k, "uses_tree": tree.uses_tree(), "build_s": build_s,
                "kiddo_queries_per_s": tree_qps, "brute_force_queries_per_s": scan_qps, "speedup": tree_qps / scan_qps,
            }));
        }
    }
    if global.json {
        return crate::cli::print_json(&serde_json::json!({
            "bench": "knn", "settings": { "dim": b.dim, "queries": b.queries, "threads": 1 }, "items": items,
        }));
    }
    println!(
        "bench knn: {}-D random descriptors in [0, 1), one thread, exact results checked equal",
        b.dim
    );
    for i in &items {
        println!(
            "  map {:>9}  k {:>5}  kiddo {:>12.0} queries/s   brute force {:>12.0} queries/s   ({:.1}×; tree built in {:.3} s)",
            i["map"],
            i["k"],
            i["kiddo_queries_per_s"].as_f64().unwrap_or(0.0),
            i["brute_force_queries_per_s"].as_f64().unwrap_or(0.0),
            i["speedup"].as_f64().unwrap_or(0.0),
            i["build_s"].as_f64().unwrap_or(0.0)
        );
    }
    Ok(())
}

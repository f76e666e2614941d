//! `coldforge bench`: built-in benchmarks a user can run on their own machine (`coldforge::bench` measures;
//! this file prints, and starts one process per training configuration).

use crate::cli::args::{CodecArg, ContainerArg, DeviceArg, parse_size};
use crate::cli::{GlobalArgs, print_json};
use anyhow::Context;
use clap::{Args, Subcommand};
use coldforge::bench::{self, Timing, train::Step};
use coldforge::train::backend::Compute;
use std::path::{Path, PathBuf};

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
        after_help = "Examples:\n  coldforge bench materialize                       # the paper's full 2778 × 352\n  coldforge bench materialize --sources 200 --codec png --json\n  coldforge bench materialize --sources 300000 --read-sources --first-shard-only   # one worker of a huge plan"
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
    /// JPEG decoding on one thread, side by side on the same bytes: coldforge's decoder (libjpeg-turbo's
    /// pixels), the image crate's (zune-jpeg) and, in the `turbojpeg` build, libjpeg-turbo itself, each
    /// compared with coldforge's pixel by pixel.
    #[command(
        after_help = "Examples:\n  coldforge bench decode                              # the built-in panorama, turned, at quality 95\n  coldforge bench decode --data shards/ --samples 500 --json\n  python3 bench/jpeg_decode.py                        # against PIL (libjpeg-turbo) on the same bytes"
    )]
    Decode(DecodeBench),
    /// Finding one sample among 100 M: a key table of that many records beside one real shard, looked up
    /// in this process and by `coldforge get` in a process of its own (wall time and peak memory, files
    /// in the page cache and evicted from it).
    #[command(
        after_help = "Examples:\n  coldforge bench index                     # 100,000,000 records (a 2.4 GB table, removed afterwards)\n  coldforge bench index --records 1000000 --json"
    )]
    Index(IndexBench),
}

/// Options of `bench index`.
#[derive(Debug, Args)]
pub struct IndexBench {
    /// Records in the key table: the folder's samples.
    #[arg(long, default_value_t = 100_000_000, value_name = "N")]
    pub records: u64,
    /// Real samples (in one shard), each looked up.
    #[arg(long, default_value_t = 64, value_name = "N")]
    pub real: usize,
    /// Absent keys looked up.
    #[arg(long, default_value_t = 10_000, value_name = "N")]
    pub absent: usize,
    /// Runs of `coldforge get` in each cache state (0: none).
    #[arg(long, default_value_t = 9, value_name = "N")]
    pub get_runs: usize,
    /// Where to write the folder (default: a temporary folder in the current one, removed afterwards).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Pairs drawn by `coldforge pairs --from` over the folder's simulated index.json and sources.csv
    /// (0: not run).
    #[arg(long, default_value_t = 1_000_000, value_name = "N")]
    pub pairs: usize,
}

/// Options of `bench decode`.
#[derive(Debug, Args)]
pub struct DecodeBench {
    /// A shard folder of JPEG samples (default: the built-in panorama, turned a different number of
    /// columns for each sample).
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// Samples, spread evenly over the folder's keys.
    #[arg(long, default_value_t = 200, value_name = "N")]
    pub samples: usize,
    /// Timed runs over all the samples.
    #[arg(long, default_value_t = 5, value_name = "N")]
    pub runs: usize,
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
    #[arg(long, default_value = "128x512,32x128", value_name = "SIZES", value_parser = crate::cli::args::sizes_value)]
    pub input: String,
    /// Pairs per step.
    #[arg(long, default_value_t = 16, value_name = "B")]
    pub batch: usize,
    /// Timed steps per configuration (after one untimed).
    #[arg(long, default_value_t = 3, value_name = "N")]
    pub steps: usize,
    /// The adaptive pool before the head, as `train --pool`: HxW, or none (the paper's flattening).
    /// The default, 4x16, is the network bench/train_torch.py builds, so the figures compare; it is not
    /// `train`'s default (none): give --pool none to time the network `coldforge train` trains by default.
    #[arg(long, default_value = "4x16", value_name = "none|HxW", value_parser = crate::cli::args::pool_value)]
    pub pool: String,
    /// Run one configuration `ARCH@HxW` in this process (what the benchmark starts for each).
    #[arg(long, hide = true, value_name = "ARCH@HxW")]
    pub one: Option<String>,
    /// Where the steps run (cuda and wgpu need a build with that cargo feature). On a GPU the peak RSS
    /// is the host's; the memory check and estimate are the CPU backend's.
    #[arg(long, value_enum, default_value = "cpu")]
    pub device: DeviceArg,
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
    /// Shard container.
    #[arg(long, value_enum, default_value_t = ContainerArg::TarZst)]
    pub container: ContainerArg,
    /// Where to write the shards (default: a temporary folder under --out's parent, removed afterwards).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Read the sources from PNG files when a shard needs them, as `materialize --set` does (64 distinct
    /// shifted copies, the sources pointing at them in turn), instead of holding them all in memory.
    #[arg(long)]
    pub read_sources: bool,
    /// Write only shard 0, as worker 0 of as many workers as shards would (with --read-sources and a
    /// large --sources: the memory of one worker of a huge plan).
    #[arg(long)]
    pub first_shard_only: bool,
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
        BenchWhat::Decode(b) => decode_bench(b, global),
        BenchWhat::Index(b) => index_bench(b, global),
    }
}

fn pairs_bench(b: &PairsBench, global: &GlobalArgs) -> anyhow::Result<()> {
    let r = bench::pairs::run(&bench::pairs::Options {
        count: b.count,
        from: b.from.clone(),
        runs: b.runs,
    })?;
    if global.json {
        return print_json(&r);
    }
    println!(
        "bench pairs: {}, {} images, {} pairs per run, one thread, {} runs",
        r.settings.source, r.settings.images, r.settings.count, r.settings.runs
    );
    for t in &r.items {
        println!(
            "  {:<62} median {:>8.3} s   {:>12.0} pairs/s",
            t.item,
            t.median_us * 1e-6,
            t.pairs_per_s
        );
    }
    Ok(())
}

fn unwrap_bench(b: &UnwrapBench, global: &GlobalArgs) -> anyhow::Result<()> {
    let r = bench::unwrap::run(&bench::unwrap::Options {
        image: b.image.clone(),
        calib: b.calib.clone(),
        runs: b.runs,
        export: b.export.clone(),
    })?;
    if global.json {
        return print_json(&r);
    }
    let s = &r.settings;
    println!(
        "bench unwrap: {}, {}×{} → {}×{}, one thread, {} runs",
        s.source,
        s.source_size[0],
        s.source_size[1],
        s.panorama_size[0],
        s.panorama_size[1],
        s.runs
    );
    print_timings(&r.items, 32, 9);
    println!(
        "  area filter: {:.1} taps per pixel on average (bilinear: {:.1})",
        s.taps_per_pixel.area, s.taps_per_pixel.bilinear
    );
    Ok(())
}

/// One line per timing: the item, its median and its fastest run in µs.
fn print_timings(items: &[Timing], item_width: usize, number_width: usize) {
    for t in items {
        println!(
            "  {:<item_width$} median {:>number_width$.1} µs   min {:>number_width$.1} µs",
            t.item, t.median_us, t.min_us
        );
    }
}

fn materialize_bench(b: &MaterializeBench, global: &GlobalArgs) -> anyhow::Result<()> {
    let r = bench::materialize::run(
        &bench::materialize::Options {
            sources: b.sources,
            image: b.image.clone(),
            codec: b.codec.into(),
            quality: b.quality,
            zstd_level: b.zstd_level,
            container: b.container.into(),
            out: b.out.clone(),
            read_sources: b.read_sources,
            first_shard_only: b.first_shard_only,
        },
        Path::new("."),
        &global.bars(),
    )?;
    if global.json {
        return print_json(&r);
    }
    println!(
        "bench materialize: {} sources × {} = {} images{} ({:?}, q{}, .{}), {} threads: {:.1} s, {:.0} images/s, {:.0} bytes/image, peak RSS {:.0} MiB",
        r.sources,
        r.variants,
        r.images,
        if r.images_written < r.images {
            format!(" ({} written: shard 0)", r.images_written)
        } else {
            String::new()
        },
        r.codec,
        r.quality,
        r.container.ext(),
        r.threads,
        r.seconds,
        r.images_per_second,
        r.bytes_per_image,
        r.peak_rss_mib.unwrap_or(f64::NAN)
    );
    Ok(())
}

fn effects_bench(b: &EffectsBench, global: &GlobalArgs) -> anyhow::Result<()> {
    let r = bench::effects::run(&bench::effects::Options {
        image: b.image.clone(),
        runs: b.runs,
        export: b.export.clone(),
    })?;
    if global.json {
        return print_json(&r);
    }
    println!(
        "bench effects: {}, {}×{}, one thread, {} runs (the image copy before each run subtracted)",
        r.settings.source, r.settings.size[0], r.settings.size[1], r.settings.runs
    );
    print_timings(&r.items, 66, 8);
    Ok(())
}

/// One configuration `ARCH@HxW`, measured in this process (a failure is reported, not raised).
fn train_one(
    one: &str,
    batch: usize,
    steps: usize,
    pool: Option<[usize; 2]>,
    device: Compute,
) -> Step {
    let (arch, input) = one.split_once('@').unwrap_or((one, ""));
    let measured = parse_size(input)
        .map_err(crate::cli::message)
        .and_then(|(h, w)| {
            bench::train::step(arch, h as usize, w as usize, batch, steps, pool, device)
                .map_err(crate::cli::message)
        });
    measured.unwrap_or_else(|error| Step::Failed {
        arch: arch.to_string(),
        input: input.to_string(),
        error,
    })
}

fn train_bench(b: &TrainBench, global: &GlobalArgs) -> anyhow::Result<()> {
    let pool = crate::cli::args::parse_pool(&b.pool)?;
    if let Some(one) = &b.one {
        return print_json(&train_one(one, b.batch, b.steps, pool, b.device.into()));
    }
    let exe = std::env::current_exe().context("cannot find the coldforge executable")?;
    let threads = rayon::current_num_threads();
    let device: Compute = b.device.into();
    device.require_built()?;
    if !global.json {
        println!(
            "bench train: batch {} pairs (2 × {} images), pool {}{}, {} timed steps, backend {}, {threads} threads",
            b.batch,
            b.batch,
            b.pool,
            if b.pool == "none" {
                " (train's default)"
            } else {
                " (bench/train_torch.py's network; `train` trains with --pool none unless told)"
            },
            b.steps,
            device.backend(),
        );
    }
    let mut items = Vec::new();
    let mut gpu_named = false;
    for input in b.input.split(',') {
        for arch in b.arch.split(',') {
            // A process of its own per configuration, so that the peak memory is its own.
            let out = std::process::Command::new(&exe)
                .args(["--threads", &threads.to_string(), "bench", "train"])
                .args(["--one", &format!("{arch}@{input}")])
                .args(["--batch", &b.batch.to_string()])
                .args(["--steps", &b.steps.to_string()])
                .args(["--pool", &b.pool])
                .args(["--device", device.name()])
                .output()
                .context("cannot start the benchmark process")?;
            let step: Step = serde_json::from_slice(&out.stdout).unwrap_or_else(|_| Step::Failed {
                arch: arch.to_string(),
                input: input.to_string(),
                error: format!(
                    "the benchmark process failed: {}",
                    String::from_utf8_lossy(&out.stderr).trim()
                ),
            });
            if !global.json {
                match &step {
                    Step::Failed { error, .. } => {
                        println!("  {arch:<10} {input:<8} skipped: {error}")
                    }
                    Step::Measured {
                        step_s,
                        pairs_per_s,
                        peak_rss_mib,
                        estimated_mib,
                        gpu_reserved_mib,
                        gpu,
                        ..
                    } => {
                        if let (Some(name), false) = (gpu, gpu_named) {
                            println!("  on {name}");
                            gpu_named = true;
                        }
                        let rss = peak_rss_mib.unwrap_or(f64::NAN);
                        match gpu_reserved_mib {
                            Some(gpu) => println!(
                                "  {arch:<10} {input:<8} step {step_s:>8.3} s   {pairs_per_s:>8.2} pairs/s   GPU pools {gpu:>7.0} MiB   host peak RSS {rss:>7.0} MiB"
                            ),
                            None => println!(
                                "  {arch:<10} {input:<8} step {step_s:>8.3} s   {pairs_per_s:>8.2} pairs/s   peak RSS {rss:>7.0} MiB (estimated {estimated_mib:.0})"
                            ),
                        }
                    }
                }
            }
            items.push(step);
        }
    }
    if global.json {
        return print_json(&bench::train::Report {
            bench: "train",
            settings: bench::train::Settings {
                batch: b.batch,
                pool: b.pool.clone(),
                steps: b.steps,
                backend: device.backend(),
                threads,
            },
            items,
        });
    }
    Ok(())
}

fn decode_bench(b: &DecodeBench, global: &GlobalArgs) -> anyhow::Result<()> {
    let r = bench::decode::run(&bench::decode::Options {
        data: b.data.clone(),
        samples: b.samples,
        runs: b.runs,
    })?;
    if global.json {
        return print_json(&r);
    }
    let s = &r.settings;
    println!(
        "bench decode: {} ({} samples of {}×{}, {:.0} bytes on average), one thread",
        s.source, s.samples, s.size[0], s.size[1], s.mean_bytes
    );
    for i in &r.items {
        println!(
            "  {:<32} {:>8.1} µs/image  {:>7.0} images/s  ({:.2}× coldforge's time)   {} of {} samples identical to coldforge's, at most {} levels off",
            i.decoder,
            i.us_per_image,
            i.images_per_s,
            i.time_vs_coldforge,
            i.identical_samples,
            s.samples,
            i.max_difference
        );
    }
    Ok(())
}

fn knn_bench(b: &KnnBench, global: &GlobalArgs) -> anyhow::Result<()> {
    let r = bench::knn::run(&bench::knn::Options {
        dim: b.dim,
        queries: b.queries,
    })?;
    if global.json {
        return print_json(&r);
    }
    println!(
        "bench knn: {}-D random descriptors in [0, 1), one thread, exact results checked equal",
        b.dim
    );
    for i in &r.items {
        println!(
            "  map {:>9}  k {:>5}  kiddo {:>12.0} queries/s   brute force {:>12.0} queries/s   ({:.1}×; tree built in {:.3} s)",
            i.map, i.k, i.kiddo_queries_per_s, i.brute_force_queries_per_s, i.speedup, i.build_s
        );
    }
    Ok(())
}

fn index_bench(b: &IndexBench, global: &GlobalArgs) -> anyhow::Result<()> {
    let children = b.get_runs > 0 || b.pairs > 0;
    let exe =
        std::env::current_exe().context("cannot find the coldforge binary to run `get` with")?;
    // The benchmark's child processes, as a user would type them.
    let launch = |child: &bench::index::Child<'_>| {
        let mut command = std::process::Command::new(&exe);
        match *child {
            bench::index::Child::Get { dir, key, out } => {
                command
                    .args(["-q", "get"])
                    .arg(dir)
                    .arg(key)
                    .arg("--out")
                    .arg(out);
            }
            bench::index::Child::Pairs { from, count, out } => {
                command
                    .args(["-q", "pairs", "--from"])
                    .arg(from)
                    .args(["--count", &count.to_string(), "--out"])
                    .arg(out);
            }
        }
        command
    };
    let r = bench::index::run(
        &bench::index::Options {
            records: b.records,
            real: b.real,
            absent: b.absent,
            get_runs: b.get_runs,
            children,
            out: b.out.clone(),
            pairs: b.pairs,
        },
        Path::new("."),
        &global.bars(),
        Some(&launch),
    )?;
    if global.json {
        return print_json(&r);
    }
    let ms = |v: Option<f64>| v.map_or("not run".to_string(), |v| format!("{v:.1} ms"));
    println!(
        "bench index: a key table of {} records ({:.2} GB, written in {:.1} s; this process's peak RSS {:.0} MiB)",
        r.records,
        r.table_bytes as f64 / 1e9,
        r.write_s,
        r.bench_peak_rss_mib.unwrap_or(f64::NAN)
    );
    println!(
        "  open {:.1} µs   read a sample {:.1} µs (slowest {:.1})   absent key {:.1} µs   (medians, in this process)",
        r.open_us, r.read_us, r.read_max_us, r.absent_us
    );
    println!(
        "  coldforge get, a process of its own: {} in the page cache, {} evicted from it; peak RSS {}",
        ms(r.get_warm_ms),
        ms(r.get_evicted_ms),
        r.get_peak_rss_mib
            .map_or("not run".to_string(), |v| format!("{v:.1} MiB"))
    );
    match &r.pairs {
        Some(p) => println!(
            "  coldforge pairs --from, a process of its own: {} pairs over {} samples of {} sources in {:.2} s; peak RSS {:.1} MiB",
            p.pairs,
            p.samples,
            p.sources,
            p.wall_ms / 1e3,
            p.peak_rss_mib
        ),
        None => println!("  coldforge pairs --from: not run"),
    }
    Ok(())
}

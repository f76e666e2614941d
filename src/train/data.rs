//! Where the trainer's images come from, and the loader that turns pairs into batches on its own threads.
//!
//! Three sources, one interface ([`Images::load`] by key): a shard folder (random access through
//! `index.json`, one seek per sample), a panorama manifest (`panoramas.csv` from `coldforge unwrap`), or a
//! panorama manifest with a plan, where sample `SOURCE-vNNN` is made on the fly exactly as `materialize`
//! would make it (so an epoch of 977,856 pairs needs no materialized set).

use crate::dataset::{KeyTable, source_of};
use crate::pairs::{Pair, PairSampler, Pool};
use crate::plan::Plan;
use crate::{Error, Result};
use image::RgbImage;
use rayon::prelude::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::time::{Duration, Instant};

/// A source of images by key.
pub enum Images {
    /// A shard folder.
    Shards {
        /// The folder.
        dir: PathBuf,
        /// Its key table.
        table: Box<KeyTable>,
    },
    /// Panorama files by key.
    Files(HashMap<String, PathBuf>),
    /// Samples made on the fly: panorama files by source key, and the plan and seed that make variants.
    Plan {
        /// Panorama files by source key.
        files: HashMap<String, PathBuf>,
        /// The plan.
        plan: Box<Plan>,
        /// The plan's seed.
        seed: u64,
    },
}

/// The panorama file of every row of a panorama manifest (column `panorama`, relative to the manifest),
/// and the pool of its rows.
fn panorama_files(set: &Path) -> Result<(HashMap<String, PathBuf>, Pool)> {
    let table = crate::manifest::Table::read(set, &["key", "room", "x", "y", "panorama"])?;
    let dir = set.parent().unwrap_or(Path::new("."));
    let mut files = HashMap::with_capacity(table.len());
    for row in 0..table.len() {
        let file = table.text(row, "panorama");
        if file.is_empty() {
            return Err(table.field_error(row, "panorama", "a panorama file"));
        }
        files.insert(table.text(row, "key").to_string(), dir.join(file));
    }
    Ok((files, Pool::from_table(&table, set)?))
}

impl Images {
    /// The images of `source` and their pool, the one way every caller chooses: with `plan`, every
    /// variant of that plan of a panorama manifest's images (`plan_seed`); else a shard folder's
    /// samples, or a panorama manifest's panoramas.
    ///
    /// # Errors
    /// A plan over a shard folder (its variants are already made), and the errors of
    /// [`Images::planned`], [`Images::shards`] and [`Images::panoramas`].
    pub fn open(source: &Path, plan: Option<Plan>, plan_seed: u64) -> Result<(Images, Pool)> {
        if !source.exists() {
            return Err(crate::pairs::missing_source(source));
        }
        match plan {
            Some(_) if source.is_dir() => Err(Error::invalid(format!(
                "{} is a shard folder, whose variants are already made: a plan makes the variants of a panorama manifest's images; drop the plan, or give the panorama manifest",
                source.display()
            ))),
            Some(plan) => Images::planned(source, plan, plan_seed),
            None if source.is_dir() => Images::shards(source),
            None => Images::panoramas(source),
        }
    }

    /// The images of a shard folder, with their pool.
    ///
    /// # Errors
    /// A missing or malformed index or `sources.csv`.
    pub fn shards(dir: &Path) -> Result<(Images, Pool)> {
        let pool = Pool::from_shards(dir)?;
        let table = Box::new(KeyTable::open(dir)?);
        Ok((
            Images::Shards {
                dir: dir.to_path_buf(),
                table,
            },
            pool,
        ))
    }

    /// The panoramas of a manifest with a `panorama` column, with their pool.
    ///
    /// # Errors
    /// A bad manifest (naming the line and column).
    pub fn panoramas(set: &Path) -> Result<(Images, Pool)> {
        let (files, pool) = panorama_files(set)?;
        Ok((Images::Files(files), pool))
    }

    /// Every variant of `plan` of every panorama of `set`, made on the fly, with their pool (keys
    /// `SOURCE-vNNN`, each with its source's room and position).
    ///
    /// # Errors
    /// A bad manifest.
    pub fn planned(set: &Path, plan: Plan, seed: u64) -> Result<(Images, Pool)> {
        let (files, sources) = panorama_files(set)?;
        let rows = sources
            .items()
            .iter()
            .map(|it| (it.key.clone(), sources.rooms[it.room].clone(), it.x, it.y))
            .collect();
        let pool = Pool::with_variants(
            &format!("{} × plan {}", set.display(), plan.name),
            rows,
            plan.variants(),
        )?;
        Ok((
            Images::Plan {
                files,
                plan: Box::new(plan),
                seed,
            },
            pool,
        ))
    }

    /// Whether `key` is one of these images (for callers that tell an unknown key from damage).
    pub fn holds(&self, key: &str) -> bool {
        match self {
            Images::Files(files) => files.contains_key(key),
            Images::Shards { table, .. } => table
                .dataset_holds(key)
                .unwrap_or_else(|| table.candidates(key).is_ok_and(|c| !c.is_empty())),
            Images::Plan { files, plan, .. } => source_of(key).is_some_and(|s| {
                files.contains_key(s)
                    && key[s.len() + 2..]
                        .parse::<usize>()
                        .is_ok_and(|v| v < plan.variants())
            }),
        }
    }

    /// The image of `key`.
    ///
    /// # Errors
    /// An unknown key, an unreadable or corrupt image (naming the file and key).
    pub fn load(&self, key: &str) -> Result<RgbImage> {
        let open = |path: &Path| -> Result<RgbImage> {
            Ok(image::open(path)
                .map_err(|e| Error::image(path, format!("key {key}: {e}")))?
                .to_rgb8())
        };
        match self {
            Images::Files(files) => open(
                files
                    .get(key)
                    .ok_or_else(|| unknown(key, "the panorama manifest"))?,
            ),
            Images::Shards { dir, table } => {
                let (bytes, _) = table.read(key)?;
                table
                    .header()
                    .codec
                    .decode(&bytes)
                    .map_err(|e| Error::image(dir, format!("sample {key}: {e}")))
            }
            Images::Plan { files, plan, seed } => {
                let (source, v) = source_of(key)
                    .and_then(|s| Some((s, key[s.len() + 2..].parse::<usize>().ok()?)))
                    .filter(|(_, v)| *v < plan.variants())
                    .ok_or_else(|| unknown(key, "the plan's samples (SOURCE-vNNN)"))?;
                let img = open(
                    files
                        .get(source)
                        .ok_or_else(|| unknown(key, "the panorama manifest"))?,
                )?;
                let recipe = plan.recipe(*seed, source, v, img.width(), img.height())?;
                Ok(recipe.apply(&img))
            }
        }
    }
}

fn unknown(key: &str, what: &str) -> Error {
    Error::key_not_found(key, format!("image key {key} is not in {what}"))
}

/// The area-average taps of resampling `n_in` pixels to `n_out`: for each output pixel, the source
/// pixels it covers and the share of the output each covers (fractional at the edges), flat: output `o`
/// has taps `start[o]..start[o + 1]` of `index` and `weight`.
struct Taps {
    start: Vec<usize>,
    index: Vec<usize>,
    weight: Vec<f32>,
}

impl Taps {
    fn new(n_in: usize, n_out: usize) -> Taps {
        let scale = n_in as f64 / n_out as f64;
        let mut t = Taps {
            start: vec![0],
            index: Vec::new(),
            weight: Vec::new(),
        };
        for o in 0..n_out {
            let (a, b) = (o as f64 * scale, (o + 1) as f64 * scale);
            let mut i = a.floor() as usize;
            while (i as f64) < b && i < n_in {
                let cover = (b.min(i as f64 + 1.0) - a.max(i as f64)) / scale;
                if cover > 0.0 {
                    t.index.push(i);
                    t.weight.push(cover as f32);
                }
                i += 1;
            }
            t.start.push(t.index.len());
        }
        t
    }

    /// Output `o`'s taps.
    fn of(&self, o: usize) -> impl Iterator<Item = (usize, f32)> + '_ {
        let r = self.start[o]..self.start[o + 1];
        self.index[r.clone()]
            .iter()
            .copied()
            .zip(self.weight[r].iter().copied())
    }
}

/// An image as CHW floats in [0, 1] at `h × w`, area-averaged (each output pixel the mean of the source
/// area it covers, fractional at the edges), optionally normalised with ImageNet's mean and deviation.
/// Separable: along x into rows of `w` pixels, then along y; each output value is the same sum, in the
/// same order, whatever the loop layout (the tests hold it to the direct formula bit for bit).
pub fn to_input(img: &RgbImage, h: usize, w: usize, imagenet: bool) -> Vec<f32> {
    let mut out = vec![0f32; 3 * h * w];
    to_input_into(img, h, w, imagenet, &mut out);
    out
}

/// [`to_input`] into `out` (`3 × h × w` values, CHW), without allocating the output: what a caller that
/// fills one buffer for a whole batch uses.
///
/// # Panics
/// If `out` does not hold exactly `3 × h × w` values (a caller's bug, not an input's).
pub fn to_input_into(img: &RgbImage, h: usize, w: usize, imagenet: bool, out: &mut [f32]) {
    const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
    const STD: [f32; 3] = [0.229, 0.224, 0.225];
    area_average(img, h, w, out, |c, v| {
        let v = v / 255.0;
        if imagenet { (v - MEAN[c]) / STD[c] } else { v }
    });
}

/// The area average of [`to_input`] as CHW bytes: each value rounded to the nearest integer (the pixels
/// themselves at the image's own size), for a consumer that converts to floats itself (on a GPU, say)
/// and moves a quarter of the bytes.
///
/// # Panics
/// If `out` does not hold exactly `3 × h × w` values (a caller's bug, not an input's).
pub fn to_input_u8_into(img: &RgbImage, h: usize, w: usize, out: &mut [u8]) {
    // Every weight set sums to 1, so the average lies in 0..=255 up to rounding (at the image's own
    // size it is the pixel itself). `(v + 0.5) as u8` is round-half-up, saturating at both ends:
    // `round().clamp(0, 255)` for these values, without a libm call per value.
    area_average(img, h, w, out, |_, v| (v + 0.5) as u8);
}

/// The separable area average of `img` at `h × w` (values in 0..=255), written as CHW through `emit`
/// (channel, value).
fn area_average<T>(
    img: &RgbImage,
    h: usize,
    w: usize,
    out: &mut [T],
    emit: impl Fn(usize, f32) -> T,
) {
    assert_eq!(
        out.len(),
        3 * h * w,
        "the output holds 3 × {h} × {w} values"
    );
    let (sw, sh) = (img.width() as usize, img.height() as usize);
    let raw = img.as_raw();
    if (w, h) == (sw, sh) {
        // One tap of weight 1 each way: the pixels themselves, plane by plane.
        for (c, plane) in out.chunks_exact_mut(h * w).enumerate() {
            for (o, px) in plane.iter_mut().zip(raw.chunks_exact(3)) {
                *o = emit(c, f32::from(px[c]));
            }
        }
        return;
    }
    let (tx, ty) = (Taps::new(sw, w), Taps::new(sh, h));
    // Pass 1, along x: rows[y][x][c]. At the same width every output has one tap of weight 1, and
    // -0 + 1·v is v: the pixels themselves, read straight from the image in pass 2.
    let rows: Vec<f32> = if w == sw {
        Vec::new()
    } else {
        let mut rows = vec![0f32; sh * w * 3];
        for (src, dst) in raw.chunks_exact(sw * 3).zip(rows.chunks_exact_mut(w * 3)) {
            for (x, px) in dst.chunks_exact_mut(3).enumerate() {
                let mut acc = [-0.0f32; 3];
                for (i, k) in tx.of(x) {
                    let s = &src[i * 3..i * 3 + 3];
                    for c in 0..3 {
                        acc[c] += k * f32::from(s[c]);
                    }
                }
                px.copy_from_slice(&acc);
            }
        }
        rows
    };
    // Pass 2, along y, into the three planes. At the same height the width differs (the same size
    // returned above), so each output row is its pass-1 row: one tap of weight 1, as along x.
    let mut acc = vec![-0.0f32; w * 3];
    for y in 0..h {
        if h == sh {
            acc.copy_from_slice(&rows[y * w * 3..(y + 1) * w * 3]);
        } else {
            acc.fill(-0.0);
            for (i, k) in ty.of(y) {
                let r = i * w * 3..(i + 1) * w * 3;
                if w == sw {
                    for (a, &v) in acc.iter_mut().zip(&raw[r]) {
                        *a += k * f32::from(v);
                    }
                } else {
                    for (a, &v) in acc.iter_mut().zip(&rows[r]) {
                        *a += k * v;
                    }
                }
            }
        }
        for c in 0..3 {
            let plane = &mut out[(c * h + y) * w..(c * h + y + 1) * w];
            for (x, o) in plane.iter_mut().enumerate() {
                *o = emit(c, acc[x * 3 + c]);
            }
        }
    }
}

/// A batch ready for the model: both images of each pair as CHW floats, and the labels.
pub struct Batch {
    /// First images, `n × 3 × h × w`.
    pub a: Vec<f32>,
    /// Second images.
    pub b: Vec<f32>,
    /// Labels.
    pub labels: Vec<f32>,
    /// Pairs in the batch.
    pub len: usize,
    /// Samples left out because they could not be loaded (key, why), with [`InputSpec::skip_bad`].
    pub skipped: Vec<(String, String)>,
}

/// How the loader prepares inputs.
#[derive(Debug, Clone, Copy)]
pub struct InputSpec {
    /// Height.
    pub h: usize,
    /// Width.
    pub w: usize,
    /// Normalise with ImageNet's mean and deviation.
    pub imagenet: bool,
    /// Leave out a pair (or image) whose sample cannot be loaded — a damaged shard — and report it in
    /// [`Batch::skipped`], instead of failing the batch.
    pub skip_bad: bool,
}

/// One image prepared for the model, or (key, why) when it cannot be loaded.
fn prepare(
    images: &Images,
    key: &str,
    input: InputSpec,
) -> std::result::Result<Vec<f32>, (String, Error)> {
    images
        .load(key)
        .map(|img| to_input(&img, input.h, input.w, input.imagenet))
        .map_err(|e| (key.to_string(), e))
}

/// A batch's prepared items: those loaded with their labels, and those left out (key, why).
struct Kept<T> {
    good: Vec<T>,
    labels: Vec<f32>,
    skipped: Vec<(String, String)>,
}

/// Splits prepared items (each with its label) into the good ones and the skipped ones; the first
/// failure is the error unless `input.skip_bad`.
fn keep_good<T>(
    prepared: Vec<std::result::Result<T, (String, Error)>>,
    labels: impl IntoIterator<Item = f32>,
    input: InputSpec,
) -> Result<Kept<T>> {
    let mut k = Kept {
        good: Vec::new(),
        labels: Vec::new(),
        skipped: Vec::new(),
    };
    for (p, label) in prepared.into_iter().zip(labels) {
        match p {
            Ok(v) => {
                k.good.push(v);
                k.labels.push(label);
            }
            Err((key, e)) if input.skip_bad => k.skipped.push((key, e.to_string())),
            Err((_, e)) => {
                return Err(e.hint(
                    "to leave damaged samples out of training instead, give ⟨skip_bad_samples⟩",
                ));
            }
        }
    }
    Ok(k)
}

/// Prepares one batch of pairs (images decoded, resized, in parallel).
///
/// # Errors
/// An image that cannot be loaded (unless `input.skip_bad`: then its pair is left out).
pub fn make_batch(
    sampler: &PairSampler,
    first: &Images,
    second: &Images,
    pairs: &[Pair],
    input: InputSpec,
) -> Result<Batch> {
    let prepared: Vec<_> = pairs
        .par_iter()
        .map(|p| {
            Ok((
                prepare(first, &sampler.first().key(p.a), input)?,
                prepare(second, &sampler.second().key(p.b), input)?,
            ))
        })
        .collect();
    let Kept {
        good,
        labels,
        skipped,
    } = keep_good(prepared, pairs.iter().map(|p| p.label as f32), input)?;
    let mut batch = Batch {
        a: Vec::with_capacity(good.len() * 3 * input.h * input.w),
        b: Vec::with_capacity(good.len() * 3 * input.h * input.w),
        labels,
        len: good.len(),
        skipped,
    };
    for (a, b) in good {
        batch.a.extend_from_slice(&a);
        batch.b.extend_from_slice(&b);
    }
    Ok(batch)
}

/// The images of a classifier's epoch: `count` indices into a pool of `n`, whole seeded permutations
/// one after another (every image once before any twice), from `derive(seed, "classify", epoch)`.
pub fn image_order(n: usize, count: usize, seed: u64, epoch: u64) -> Vec<usize> {
    use rand::seq::SliceRandom as _;
    let mut rng = crate::seed::rng(crate::seed::derive(seed, "classify", epoch));
    let mut order = Vec::with_capacity(count);
    while order.len() < count && n > 0 {
        let mut round: Vec<usize> = (0..n).collect();
        round.shuffle(&mut rng);
        order.extend(round.into_iter().take(count - order.len()));
    }
    order
}

/// Prepares one classifier batch: the images of pool items `indices` (in `a`), labelled by room index.
///
/// # Errors
/// An image that cannot be loaded (unless `input.skip_bad`: then it is left out).
pub fn make_image_batch(
    pool: &crate::pairs::Pool,
    images: &Images,
    indices: &[usize],
    input: InputSpec,
) -> Result<Batch> {
    let prepared: Vec<_> = indices
        .par_iter()
        .map(|&i| prepare(images, &pool.key(i), input))
        .collect();
    let labels = indices.iter().map(|&i| pool.room(i) as f32);
    let kept = keep_good(prepared, labels, input)?;
    Ok(Batch {
        len: kept.good.len(),
        a: kept.good.concat(),
        b: Vec::new(),
        labels: kept.labels,
        skipped: kept.skipped,
    })
}

/// Batches made ahead on a thread of their own, a few at a time; the loader's idle time (blocked on a
/// full queue) is counted, so a run can show that the model did not wait for data.
pub struct Loader {
    receiver: Receiver<Result<Batch>>,
    handle: Option<std::thread::JoinHandle<Duration>>,
    /// Time the consumer spent waiting for a batch.
    pub waited: Duration,
    /// Time the loader spent idle, once it has ended.
    idle: Duration,
}

/// The error of a loader thread that panicked, with its message.
fn loader_panic(panic: &(dyn std::any::Any + Send)) -> crate::Error {
    let message = crate::error::panic_message(panic).unwrap_or("no message");
    crate::Error::invalid(format!(
        "the data loader's thread failed ({message}); the epoch was not finished, and nothing of it was saved"
    ))
}

impl Loader {
    /// Starts drawing epoch `epoch` of `sampler` (after its first `skip` pairs) and preparing its batches
    /// of `batch` pairs, at most `ahead` batches ahead of the consumer.
    pub fn start(
        sampler: std::sync::Arc<PairSampler>,
        images: std::sync::Arc<(Images, Option<Images>)>,
        epoch: u64,
        skip: usize,
        batch: usize,
        input: InputSpec,
        ahead: usize,
    ) -> Loader {
        Loader::spawn(ahead, move |emit| {
            let (first, second) = (&images.0, images.1.as_ref().unwrap_or(&images.0));
            let mut pairs = sampler.epoch(epoch).skip(skip).peekable();
            while pairs.peek().is_some() {
                let chunk: Vec<Pair> = pairs.by_ref().take(batch.max(1)).collect();
                if !emit(make_batch(&sampler, first, second, &chunk, input)) {
                    break;
                }
            }
        })
    }

    /// Starts preparing a classifier's batches: the first pool's items in `order` (after the first `skip`),
    /// `batch` images each.
    #[allow(clippy::too_many_arguments)]
    pub fn start_images(
        sampler: std::sync::Arc<PairSampler>,
        images: std::sync::Arc<(Images, Option<Images>)>,
        order: Vec<usize>,
        skip: usize,
        batch: usize,
        input: InputSpec,
        ahead: usize,
    ) -> Loader {
        Loader::spawn(ahead, move |emit| {
            for chunk in order.get(skip..).unwrap_or(&[]).chunks(batch.max(1)) {
                if !emit(make_image_batch(sampler.first(), &images.0, chunk, input)) {
                    break;
                }
            }
        })
    }

    /// Runs `produce` on a thread of its own; it hands each batch to `emit`, which blocks while `ahead`
    /// batches wait for the consumer and returns false when production should stop (the consumer has
    /// gone, or the batch was an error).
    fn spawn(
        ahead: usize,
        produce: impl FnOnce(&mut dyn FnMut(Result<Batch>) -> bool) + Send + 'static,
    ) -> Loader {
        let (sender, receiver): (SyncSender<Result<Batch>>, _) = sync_channel(ahead.max(1));
        let handle = std::thread::spawn(move || {
            let mut idle = Duration::ZERO;
            produce(&mut |made| {
                let failed = made.is_err();
                let t = Instant::now();
                let sent = sender.send(made).is_ok();
                idle += t.elapsed();
                sent && !failed
            });
            idle
        });
        Loader {
            receiver,
            handle: Some(handle),
            waited: Duration::ZERO,
            idle: Duration::ZERO,
        }
    }

    /// The next batch, or None at the end.
    ///
    /// # Errors
    /// The loader's error (an image that cannot be loaded), or its thread's failure: a loader that
    /// ends by panicking is an error, never the end of the epoch.
    pub fn next_batch(&mut self) -> Option<Result<Batch>> {
        let t = Instant::now();
        let b = self.receiver.recv().ok();
        self.waited += t.elapsed();
        if b.is_none() {
            // The loader has ended: normally, or by a panic, which its join says.
            if let Some(handle) = self.handle.take() {
                match handle.join() {
                    Ok(idle) => self.idle = idle,
                    Err(panic) => return Some(Err(loader_panic(panic.as_ref()))),
                }
            }
        }
        b
    }

    /// Stops the loader and returns the time it spent idle (blocked because the queue was full).
    ///
    /// # Errors
    /// The loader's thread panicked.
    pub fn finish(mut self) -> Result<Duration> {
        drop(std::mem::replace(&mut self.receiver, sync_channel(1).1));
        match self.handle.take() {
            None => Ok(self.idle),
            Some(h) => h.join().map_err(|panic| loader_panic(panic.as_ref())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A loader whose thread panics is an error for the consumer (never the end of the epoch), and for
    /// `finish`; one that ends normally ends the stream.
    #[test]
    fn a_loader_thread_that_panics_is_an_error_not_the_end_of_the_epoch() {
        let mut loader = Loader::spawn(2, |_emit| panic!("a source went missing"));
        let Some(Err(e)) = loader.next_batch() else {
            panic!("an error, not a batch or the end");
        };
        assert!(e.to_string().contains("a source went missing"), "{e}");
        assert!(
            loader.finish().is_ok(),
            "the panic was reported once, by next_batch"
        );
        let loader = Loader::spawn(2, |_emit| panic!("later"));
        std::thread::sleep(Duration::from_millis(50));
        assert!(loader.finish().unwrap_err().to_string().contains("later"));
        let mut loader = Loader::spawn(2, |_emit| {});
        assert!(loader.next_batch().is_none());
        assert!(loader.finish().is_ok());
    }

    /// The direct formula, one output value at a time (what `to_input` computed before its loops were
    /// laid out for speed).
    fn reference(img: &RgbImage, h: usize, w: usize, imagenet: bool) -> Vec<f32> {
        let (sw, sh) = (img.width() as usize, img.height() as usize);
        let (tx, ty) = (Taps::new(sw, w), Taps::new(sh, h));
        let raw = img.as_raw();
        let mut rows = vec![0f32; sh * w * 3];
        for y in 0..sh {
            for x in 0..w {
                for c in 0..3 {
                    rows[(y * w + x) * 3 + c] = tx
                        .of(x)
                        .map(|(i, k)| k * f32::from(raw[(y * sw + i) * 3 + c]))
                        .sum();
                }
            }
        }
        const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
        const STD: [f32; 3] = [0.229, 0.224, 0.225];
        let mut out = vec![0f32; 3 * h * w];
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    let v: f32 = ty
                        .of(y)
                        .map(|(i, k)| k * rows[(i * w + x) * 3 + c])
                        .sum::<f32>()
                        / 255.0;
                    out[(c * h + y) * w + x] = if imagenet { (v - MEAN[c]) / STD[c] } else { v };
                }
            }
        }
        out
    }

    #[test]
    fn to_input_is_the_direct_area_average_bit_for_bit() {
        let img = RgbImage::from_fn(128, 40, |x, y| {
            image::Rgb([(x * 7 + y) as u8, (x * y % 251) as u8, (255 - x) as u8])
        });
        for (h, w) in [
            (40, 128),
            (10, 32),
            (16, 64),
            (13, 50),
            (40, 77),
            (7, 200),
            (80, 256),
            (20, 128),
            (40, 64),
        ] {
            for imagenet in [false, true] {
                let got = to_input(&img, h, w, imagenet);
                let want = reference(&img, h, w, imagenet);
                assert_eq!(got.len(), 3 * h * w);
                assert!(
                    got.iter()
                        .zip(&want)
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "{h}×{w} imagenet {imagenet}"
                );
            }
        }
        // Same size: the pixels themselves over 255.
        let same = to_input(&img, 40, 128, false);
        assert_eq!(same[0], f32::from(img.get_pixel(0, 0)[0]) / 255.0);
        assert_eq!(
            same[40 * 128 + 5],
            f32::from(img.get_pixel(5, 0)[1]) / 255.0
        );
    }

    #[test]
    fn to_input_u8_is_the_rounded_area_average() {
        let img = RgbImage::from_fn(128, 40, |x, y| {
            image::Rgb([(x * 7 + y) as u8, (x * y % 251) as u8, (255 - x) as u8])
        });
        // At the image's own size: the pixels themselves, as CHW planes.
        let mut same = vec![0u8; 3 * 40 * 128];
        to_input_u8_into(&img, 40, 128, &mut same);
        for (x, y) in [(0, 0), (5, 0), (127, 39), (64, 17)] {
            for c in 0..3 {
                assert_eq!(
                    same[(c * 40 + y) * 128 + x],
                    img.get_pixel(x as u32, y as u32)[c]
                );
            }
        }
        // Resized: within half a level of the direct formula's value.
        for (h, w) in [(10, 32), (13, 50), (40, 77), (80, 256)] {
            let mut got = vec![0u8; 3 * h * w];
            to_input_u8_into(&img, h, w, &mut got);
            let want = reference(&img, h, w, false);
            for (g, v) in got.iter().zip(&want) {
                assert!(
                    (f32::from(*g) - v * 255.0).abs() <= 0.5 + 1e-3,
                    "{h}×{w}: {g} vs {v}"
                );
            }
        }
    }
}

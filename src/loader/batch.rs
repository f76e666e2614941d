//! A batch ready for a model, and what makes one: the pairs of an epoch (or a classifier's images), each
//! distinct image of a batch read and decoded once, converted straight into the batch's buffer.

use super::images::Images;
use super::input::{to_input_into, to_input_u8_into};
use super::ring::Batches;
use crate::pairs::{Pair, PairSampler, Pool};
use crate::{Error, Result};
use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// The element type of a batch's images.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dtype {
    /// Floats in [0, 1] (or ImageNet-normalised): what the trainer feeds its model.
    F32,
    /// The same area average rounded to bytes, for a consumer that converts where it trains.
    U8,
}

/// Images of a batch, row after row (`3 × h × w` values each, CHW).
#[derive(Debug, Clone, PartialEq)]
pub enum Pixels {
    /// As floats.
    F32(Vec<f32>),
    /// As bytes.
    U8(Vec<u8>),
}

impl Pixels {
    fn zeros(dtype: Dtype, n: usize) -> Pixels {
        match dtype {
            Dtype::F32 => Pixels::F32(vec![0.0; n]),
            Dtype::U8 => Pixels::U8(vec![0; n]),
        }
    }

    /// The floats, or None for bytes.
    pub fn as_f32(&self) -> Option<&[f32]> {
        match self {
            Pixels::F32(v) => Some(v),
            Pixels::U8(_) => None,
        }
    }

    /// The values' bytes, in the machine's order.
    pub fn as_bytes(&self) -> &[u8] {
        match self {
            Pixels::F32(v) => bytemuck::cast_slice(v),
            Pixels::U8(v) => v,
        }
    }

    /// The values' bytes, writable (where a caller reads a batch without copying it).
    pub fn as_bytes_mut(&mut self) -> &mut [u8] {
        match self {
            Pixels::F32(v) => bytemuck::cast_slice_mut(v),
            Pixels::U8(v) => v,
        }
    }

    /// Row `to` becomes a copy of `src`'s row `from` (`per` values a row; same element type).
    fn copy_row_from(&mut self, src: &Pixels, from: usize, to: usize, per: usize) {
        match (self, src) {
            (Pixels::F32(d), Pixels::F32(s)) => {
                d[to * per..(to + 1) * per].copy_from_slice(&s[from * per..(from + 1) * per]);
            }
            (Pixels::U8(d), Pixels::U8(s)) => {
                d[to * per..(to + 1) * per].copy_from_slice(&s[from * per..(from + 1) * per]);
            }
            _ => unreachable!("both sides of a batch have one element type"),
        }
    }

    /// Row `to` becomes a copy of its own row `from`.
    fn copy_row_within(&mut self, from: usize, to: usize, per: usize) {
        match self {
            Pixels::F32(v) => v.copy_within(from * per..(from + 1) * per, to * per),
            Pixels::U8(v) => v.copy_within(from * per..(from + 1) * per, to * per),
        }
    }

    /// Row `row` becomes the input of `img`.
    fn convert(&mut self, img: &image::RgbImage, row: usize, input: InputSpec) {
        let per = 3 * input.h * input.w;
        match self {
            Pixels::F32(v) => to_input_into(
                img,
                input.h,
                input.w,
                input.imagenet,
                &mut v[row * per..(row + 1) * per],
            ),
            Pixels::U8(v) => {
                to_input_u8_into(img, input.h, input.w, &mut v[row * per..(row + 1) * per])
            }
        }
    }
}

/// A batch ready for the model: both images of each pair (or a classifier's one image) and the labels.
/// Its buffers hold a full batch; the first `len` rows are this batch's.
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    /// First images, `len × 3 × h × w` used.
    pub a: Pixels,
    /// Second images (empty for a classifier's batch).
    pub b: Pixels,
    /// Labels, `len` of them.
    pub labels: Vec<f32>,
    /// Pairs (or images) in the batch.
    pub len: usize,
    /// Samples left out because they could not be loaded (key, why), with [`InputSpec::skip_bad`].
    pub skipped: Vec<(String, String)>,
}

impl Batch {
    /// An empty batch of room for `rows` pairs (or images, without `pairs`) of `per` values each.
    pub fn new(rows: usize, per: usize, dtype: Dtype, pairs: bool) -> Batch {
        Batch {
            a: Pixels::zeros(dtype, rows * per),
            b: Pixels::zeros(dtype, if pairs { rows * per } else { 0 }),
            labels: Vec::with_capacity(rows),
            len: 0,
            skipped: Vec::new(),
        }
    }

    /// The first images' floats in use (`len` rows), or None for a batch of bytes.
    pub fn a_f32(&self, per: usize) -> Option<&[f32]> {
        self.a.as_f32().map(|v| &v[..self.len * per])
    }

    /// The second images' floats in use, or None for a batch of bytes.
    pub fn b_f32(&self, per: usize) -> Option<&[f32]> {
        self.b.as_f32().map(|v| &v[..self.len * per])
    }

    fn clear(&mut self) {
        self.len = 0;
        self.labels.clear();
        self.skipped.clear();
    }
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

impl InputSpec {
    /// Values of one image.
    pub fn per_image(&self) -> usize {
        3 * self.h * self.w
    }
}

/// The error of an image that cannot be loaded, when damaged samples are not left out.
fn not_skipped(e: Error) -> Error {
    e.hint("to leave damaged samples out of training instead, give ⟨skip_bad_samples⟩")
}

/// An interruption once the ring's consumer has gone (the batch is left unfinished: nobody reads it).
fn abandoned(abandon: &AtomicBool) -> Result<()> {
    if abandon.load(std::sync::atomic::Ordering::Relaxed) {
        return Err(Error::interrupted("the loader was stopped"));
    }
    Ok(())
}

/// Which side of a batch an image went into.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Side {
    A,
    B,
}

/// Decoded images kept across epochs up to a byte budget (`cache="decoded"` in Python): an image is
/// kept the first time it is decoded while it fits, and never evicted; one not kept is decoded again
/// each time, as without a cache. The pixels are the same either way, so batches do not depend on it.
pub struct DecodedCache {
    budget: u64,
    kept: std::sync::Mutex<Kept>,
}

/// The images a [`DecodedCache`] keeps (by side and key) and their bytes.
type Kept = (HashMap<(bool, String), Arc<image::RgbImage>>, u64);

impl DecodedCache {
    /// A cache of at most `budget` bytes of pixels.
    pub fn new(budget: u64) -> DecodedCache {
        DecodedCache {
            budget,
            kept: std::sync::Mutex::new((HashMap::new(), 0)),
        }
    }

    /// Bytes of pixels kept.
    pub fn bytes(&self) -> u64 {
        self.lock().1
    }

    /// Images kept.
    pub fn images(&self) -> usize {
        self.lock().0.len()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Kept> {
        self.kept
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// The image `id` names: kept, or loaded by `load` (and kept while it fits).
    fn get_or_load(
        &self,
        id: &(bool, String),
        load: impl FnOnce() -> Result<image::RgbImage>,
    ) -> Result<Arc<image::RgbImage>> {
        if let Some(img) = self.lock().0.get(id) {
            return Ok(Arc::clone(img));
        }
        let img = Arc::new(load()?);
        let size = img.as_raw().len() as u64;
        let mut kept = self.lock();
        if kept.1 + size <= self.budget && !kept.0.contains_key(id) {
            kept.0.insert(id.clone(), Arc::clone(&img));
            kept.1 += size;
        }
        Ok(img)
    }
}

/// The batches of a list of pairs, `size` pairs each (the last may be shorter).
pub struct PairBatches {
    sampler: Arc<PairSampler>,
    images: Arc<(Images, Option<Images>)>,
    pairs: Vec<Pair>,
    size: usize,
    input: InputSpec,
    dtype: Dtype,
    cache: Option<Arc<DecodedCache>>,
}

impl PairBatches {
    /// The batches of `pairs` (drawn by `sampler`; first images from `images.0`, second from
    /// `images.1` or, without it, `images.0`), `size` pairs a batch.
    pub fn new(
        sampler: Arc<PairSampler>,
        images: Arc<(Images, Option<Images>)>,
        pairs: Vec<Pair>,
        size: usize,
        input: InputSpec,
        dtype: Dtype,
    ) -> PairBatches {
        PairBatches {
            sampler,
            images,
            pairs,
            size: size.max(1),
            input,
            dtype,
            cache: None,
        }
    }

    /// The same batches, with decoded images kept in `cache` (shared across epochs).
    pub fn with_cache(mut self, cache: Arc<DecodedCache>) -> PairBatches {
        self.cache = Some(cache);
        self
    }

    /// The pairs, in order.
    pub fn pairs(&self) -> &[Pair] {
        &self.pairs
    }
}

impl Batches for PairBatches {
    fn count(&self) -> usize {
        self.pairs.len().div_ceil(self.size)
    }

    fn buffer(&self) -> Batch {
        Batch::new(self.size, self.input.per_image(), self.dtype, true)
    }

    fn fill(&self, index: usize, out: &mut Batch, abandon: &AtomicBool) -> Result<()> {
        out.clear();
        let pairs = &self.pairs[index * self.size..((index + 1) * self.size).min(self.pairs.len())];
        let (first, second) = (&self.images.0, self.images.1.as_ref());
        let per = self.input.per_image();
        // Where each key's input already is in this batch: every distinct image decoded once. With one
        // source both sides share keys; with two, a key names a different image on each side.
        let mut seen: HashMap<(bool, String), (Side, usize)> = HashMap::new();
        for pair in pairs {
            abandoned(abandon)?;
            let row = out.len;
            let mut place = |side: Side, key: String| -> std::result::Result<(), (String, Error)> {
                let source = if side == Side::B && second.is_some() {
                    (true, second.unwrap_or(first))
                } else {
                    (false, first)
                };
                let id = (source.0, key);
                if let Some(&(from_side, from_row)) = seen.get(&id) {
                    let (dst, src) = match (side, from_side) {
                        (Side::A, Side::A) | (Side::B, Side::B) => {
                            let pixels = if side == Side::A {
                                &mut out.a
                            } else {
                                &mut out.b
                            };
                            pixels.copy_row_within(from_row, row, per);
                            return Ok(());
                        }
                        (Side::A, Side::B) => (&mut out.a, &out.b),
                        (Side::B, Side::A) => (&mut out.b, &out.a),
                    };
                    dst.copy_row_from(src, from_row, row, per);
                    return Ok(());
                }
                let img = match &self.cache {
                    Some(cache) => cache.get_or_load(&id, || source.1.load(&id.1)),
                    None => source.1.load(&id.1).map(Arc::new),
                }
                .map_err(|e| (id.1.clone(), e))?;
                let pixels = if side == Side::A {
                    &mut out.a
                } else {
                    &mut out.b
                };
                pixels.convert(&img, row, self.input);
                Ok(())
            };
            let (a, b) = (
                self.sampler.first().key(pair.a),
                self.sampler.second().key(pair.b),
            );
            let placed = place(Side::A, a.to_string()).and_then(|()| place(Side::B, b.to_string()));
            match placed {
                Ok(()) => {
                    // Only a pair kept marks its rows as holding its keys (a later pair may reuse a
                    // row a left-out pair wrote).
                    seen.entry((false, a.into_owned()))
                        .or_insert((Side::A, row));
                    seen.entry((second.is_some(), b.into_owned()))
                        .or_insert((Side::B, row));
                    out.labels.push(pair.label as f32);
                    out.len += 1;
                }
                Err((key, e)) if self.input.skip_bad => out.skipped.push((key, e.to_string())),
                Err((_, e)) => return Err(not_skipped(e)),
            }
        }
        Ok(())
    }
}

/// The pairs of epoch `epoch` of `sampler` that rank `rank` of `world_size` trains on, after the first
/// `skip` of them: every `world_size`-th pair from the `rank`-th, so the ranks' parts are disjoint and
/// together the epoch. With `drop_last`, each rank's part is cut to the same whole number of batches of
/// `batch` (what distributed training needs: every rank takes the same number of steps).
pub fn epoch_pairs(sampler: &PairSampler, epoch: u64, part: Part, skip: usize) -> Vec<Pair> {
    let mut pairs: Vec<Pair> = sampler
        .epoch(epoch)
        .skip(part.rank)
        .step_by(part.world_size.max(1))
        .skip(skip)
        .collect();
    pairs.truncate(part.pairs(sampler.config().count).saturating_sub(skip));
    pairs
}

/// One rank's part of an epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Part {
    /// This rank.
    pub rank: usize,
    /// Ranks in all.
    pub world_size: usize,
    /// Pairs a batch.
    pub batch: usize,
    /// Leave out a last batch shorter than `batch` (and cut every rank to the same batches).
    pub drop_last: bool,
}

impl Part {
    /// The whole epoch, for one process.
    pub fn whole(batch: usize) -> Part {
        Part {
            rank: 0,
            world_size: 1,
            batch,
            drop_last: false,
        }
    }

    /// This rank's pairs of an epoch of `count`: every `world_size`-th from the `rank`-th, cut with
    /// `drop_last` to the whole batches every rank gets.
    pub fn pairs(&self, count: usize) -> usize {
        let (world, batch) = (self.world_size.max(1), self.batch.max(1));
        if self.drop_last {
            count / world / batch * batch
        } else {
            count / world + usize::from(self.rank < count % world)
        }
    }

    /// This rank's batches of an epoch of `count` pairs.
    pub fn batches(&self, count: usize) -> usize {
        self.pairs(count).div_ceil(self.batch.max(1))
    }

    /// Checks the rank against the world size.
    ///
    /// # Errors
    /// A world size of 0, or a rank outside it.
    pub fn check(&self) -> Result<()> {
        if self.world_size == 0 || self.rank >= self.world_size {
            return Err(Error::invalid(format!(
                "⟨rank⟩ {} of ⟨world_size⟩ {}: the rank is 0 to world_size − 1",
                self.rank, self.world_size
            )));
        }
        if self.batch == 0 {
            return Err(Error::invalid(
                "⟨batch_size⟩ 0: a batch holds at least one pair",
            ));
        }
        Ok(())
    }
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

/// A classifier's batches: the images of pool items in `order`, `size` a batch, labelled by room.
pub struct ImageBatches {
    pool: Arc<PairSampler>,
    images: Arc<(Images, Option<Images>)>,
    order: Vec<usize>,
    size: usize,
    input: InputSpec,
}

impl ImageBatches {
    /// The batches of the first pool's items `order` of `sampler`, from `images.0`.
    pub fn new(
        sampler: Arc<PairSampler>,
        images: Arc<(Images, Option<Images>)>,
        order: Vec<usize>,
        size: usize,
        input: InputSpec,
    ) -> ImageBatches {
        ImageBatches {
            pool: sampler,
            images,
            order,
            size: size.max(1),
            input,
        }
    }

    fn pool(&self) -> &Pool {
        self.pool.first()
    }
}

impl Batches for ImageBatches {
    fn count(&self) -> usize {
        self.order.len().div_ceil(self.size)
    }

    fn buffer(&self) -> Batch {
        Batch::new(self.size, self.input.per_image(), Dtype::F32, false)
    }

    fn fill(&self, index: usize, out: &mut Batch, abandon: &AtomicBool) -> Result<()> {
        out.clear();
        let items = &self.order[index * self.size..((index + 1) * self.size).min(self.order.len())];
        for &item in items {
            abandoned(abandon)?;
            let key = self.pool().key(item);
            match self.images.0.load(&key) {
                Ok(img) => {
                    out.a.convert(&img, out.len, self.input);
                    out.labels.push(self.pool().room(item) as f32);
                    out.len += 1;
                }
                Err(e) if self.input.skip_bad => {
                    out.skipped.push((key.into_owned(), e.to_string()))
                }
                Err(e) => return Err(not_skipped(e)),
            }
        }
        Ok(())
    }
}

impl Batches for Box<dyn Batches> {
    fn count(&self) -> usize {
        (**self).count()
    }
    fn buffer(&self) -> Batch {
        (**self).buffer()
    }
    fn fill(&self, index: usize, out: &mut Batch, abandon: &AtomicBool) -> Result<()> {
        (**self).fill(index, out, abandon)
    }
}

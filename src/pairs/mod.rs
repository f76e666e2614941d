//! Labelled image pairs for the Siamese trainer (docs/pairs.md, docs/formats.md).
//!
//! A [`Pool`] is the images a side of a pair is drawn from — a set manifest (frames or panoramas) or a shard
//! folder, whose augmented samples inherit their source's room and pose. A [`PairSampler`] draws, per
//! epoch, a stream of pairs: the first image uniform over the first pool, the second from the same room with
//! probability P, else uniform over the other rooms' images. It holds only the pools, so an epoch of any
//! length needs memory proportional to the set; each epoch's generator is derived from the seed and the
//! epoch number, so epochs differ and any epoch can be replayed alone.

pub mod list;

use crate::manifest::Table;
use crate::{Error, Result};
use rand::Rng as _;
use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::ops::Range;
use std::path::Path;

/// What a pair's label means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Task {
    /// Room discrimination: 0 = same room, 1 = different rooms.
    Room,
    /// Global localization: distance / K_b within a room, 1 across rooms.
    Pose,
}

impl Task {
    /// The task's name on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Task::Room => "room",
            Task::Pose => "pose",
        }
    }
}

/// One place images of a pool were taken: an image of a manifest, or the source of a shard folder's
/// variants (every variant inherits its source's room and position).
#[derive(Debug, Clone, PartialEq)]
pub struct Item {
    /// The image's key, or its source's key when the pool holds variants.
    pub key: String,
    /// Index of its room in the pool's room list.
    pub room: usize,
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
}

/// The images one side of a pair is drawn from, grouped by room.
///
/// A pool of a shard folder holds its sources, not its samples: image `j` is variant `j % variants` of
/// source `j / variants` (key `SOURCE-vNNN`, made when asked for). Every source has every variant, so a
/// draw uniform over images is one uniform over sources, then over variants, and the pool's memory is
/// that of the sources, whatever the number of variants (100 M samples of 284,000 sources: tens of MB).
#[derive(Debug, Clone)]
pub struct Pool {
    /// Where it came from (a path), for messages.
    pub origin: String,
    /// Room labels, sorted; [`Item::room`] indexes this.
    pub rooms: Vec<String>,
    /// The images (or sources), grouped by room (in room order), each room in its input order.
    items: Vec<Item>,
    /// The range of `items` holding each room.
    item_ranges: Vec<Range<usize>>,
    /// Images per item: None when each item is one image keyed by its own key.
    variants: Option<usize>,
}

impl Pool {
    /// A pool from (key, room, x, y) rows, one image each, in input order; keys must be unique.
    ///
    /// # Errors
    /// An empty input, or a key given twice.
    pub fn new(origin: &str, rows: Vec<(String, String, f64, f64)>) -> Result<Pool> {
        Pool::build(origin, rows, None)
    }

    /// A pool of `variants` images of each source row (key, room, x, y), keyed `SOURCE-vNNN`
    /// ([`crate::dataset::sample_key`]), in input order, each source's variants in number order.
    ///
    /// # Errors
    /// An empty input, a source given twice, no variants.
    pub fn with_variants(
        origin: &str,
        rows: Vec<(String, String, f64, f64)>,
        variants: usize,
    ) -> Result<Pool> {
        if variants == 0 {
            return Err(Error::invalid(format!(
                "{origin}: a plan of 0 variants gives no images to pair"
            )));
        }
        Pool::build(origin, rows, Some(variants))
    }

    fn build(
        origin: &str,
        rows: Vec<(String, String, f64, f64)>,
        variants: Option<usize>,
    ) -> Result<Pool> {
        if rows.is_empty() {
            return Err(Error::invalid(format!(
                "{origin} holds no images: nothing to pair (check that the set or shard folder is the one you meant)"
            )));
        }
        let what = if variants.is_some() { "source" } else { "key" };
        let mut seen = HashMap::with_capacity(rows.len());
        for (i, (key, ..)) in rows.iter().enumerate() {
            if let Some(first) = seen.insert(key.as_str(), i) {
                return Err(Error::invalid(format!(
                    "{origin}: {what} {key} appears twice (rows {} and {}); keys must be unique",
                    first + 1,
                    i + 1
                )));
            }
        }
        drop(seen);
        let mut by_room: BTreeMap<String, Vec<(String, f64, f64)>> = BTreeMap::new();
        for (key, room, x, y) in rows {
            by_room.entry(room).or_default().push((key, x, y));
        }
        let mut pool = Pool {
            origin: origin.to_string(),
            rooms: Vec::with_capacity(by_room.len()),
            items: Vec::new(),
            item_ranges: Vec::with_capacity(by_room.len()),
            variants,
        };
        for (r, (room, members)) in by_room.into_iter().enumerate() {
            let start = pool.items.len();
            pool.items.extend(
                members
                    .into_iter()
                    .map(|(key, x, y)| Item { key, room: r, x, y }),
            );
            pool.rooms.push(room);
            pool.item_ranges.push(start..pool.items.len());
        }
        Ok(pool)
    }

    /// A pool from a manifest with `key`, `room`, `x` and `y` columns: a frames, set or panorama manifest, or
    /// a shard folder's `sources.csv`.
    ///
    /// # Errors
    /// An unreadable file, a missing column, a bad field (naming the line and column), an empty set.
    pub fn from_csv(path: &Path) -> Result<Pool> {
        Pool::from_table(&Table::read(path, &["key", "room", "x", "y"])?, path)
    }

    /// [`Pool::from_csv`] over a table already read (with `key`, `room`, `x`, `y` among its columns).
    ///
    /// # Errors
    /// A bad field (naming the line and column), an empty set.
    pub fn from_table(table: &Table, path: &Path) -> Result<Pool> {
        Pool::new(
            &path.display().to_string(),
            crate::manifest::labelled_rows(table)?,
        )
    }

    /// A pool of every sample of a shard folder: its sources (from `index.json`, sorted by key), each
    /// with its room and position (from the folder's `sources.csv`), times the plan's variants. For the
    /// usual keys, image order is the sorted order of the sample keys.
    ///
    /// # Errors
    /// A missing or malformed index or `sources.csv`, a source that `sources.csv` does not list.
    pub fn from_shards(dir: &Path) -> Result<Pool> {
        let index = crate::dataset::read_index(dir)?;
        let sources_path = dir.join(crate::dataset::SOURCES_FILE);
        if !sources_path.exists() {
            return Err(Error::file_not_found(
                &sources_path,
                format!(
                    "{} is missing: it gives the room and pose of each sample's source; rerun `coldforge materialize` into {} (it keeps the finished shards and writes the file)",
                    sources_path.display(),
                    dir.display()
                ),
            ));
        }
        // The table is dropped once read: at 284,000 sources it is most of this function's peak memory.
        let mut labels: HashMap<String, (String, f64, f64)> = {
            let table = Table::read(&sources_path, &["key", "room", "x", "y"])?;
            crate::manifest::labelled_rows(&table)?
                .into_iter()
                .map(|(key, room, x, y)| (key, (room, x, y)))
                .collect()
        };
        let variants = index.config.plan.variants();
        let mut sources = index.config.sources;
        sources.sort_unstable();
        let mut rows = Vec::with_capacity(sources.len());
        for source in sources {
            let (room, x, y) = labels.remove(source.as_str()).ok_or_else(|| {
                Error::invalid(format!(
                    "{}: the samples of source {source} have no room or pose: {} does not list it (rerun `coldforge materialize` into {} to rewrite it)",
                    dir.join("index.json").display(),
                    sources_path.display(),
                    dir.display()
                ))
            })?;
            rows.push((source, room, x, y));
        }
        drop(labels);
        Pool::with_variants(&dir.display().to_string(), rows, variants)
    }

    /// [`Pool::from_shards`] for a folder, [`Pool::from_csv`] for a file.
    ///
    /// # Errors
    /// As those.
    pub fn open(path: &Path) -> Result<Pool> {
        if !path.exists() {
            return Err(missing_source(path));
        }
        if path.is_dir() {
            Pool::from_shards(path)
        } else {
            Pool::from_csv(path)
        }
    }

    /// Images per item.
    fn per_item(&self) -> usize {
        self.variants.unwrap_or(1)
    }

    /// Number of images.
    pub fn len(&self) -> usize {
        self.items.len() * self.per_item()
    }

    /// Whether the pool is empty (never, for a constructed pool).
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Variants per source (None: a pool of images, each its own item).
    pub fn variants(&self) -> Option<usize> {
        self.variants
    }

    /// The distinct places of the pool: its images, or its sources when it holds variants.
    pub fn items(&self) -> &[Item] {
        &self.items
    }

    /// The item image `j` comes from.
    fn item(&self, j: usize) -> &Item {
        &self.items[j / self.per_item()]
    }

    /// The key of image `j`.
    pub fn key(&self, j: usize) -> Cow<'_, str> {
        match self.variants {
            None => Cow::Borrowed(&self.items[j].key),
            Some(n) => Cow::Owned(crate::dataset::sample_key(&self.items[j / n].key, j % n)),
        }
    }

    /// The room (index into [`Pool::rooms`]) of image `j`.
    pub fn room(&self, j: usize) -> usize {
        self.item(j).room
    }

    /// The position (x, y in metres) of image `j`.
    pub fn position(&self, j: usize) -> (f64, f64) {
        let it = self.item(j);
        (it.x, it.y)
    }

    /// The images of room `r` (an index into [`Pool::rooms`]).
    pub fn room_range(&self, r: usize) -> Range<usize> {
        let (items, n) = (&self.item_ranges[r], self.per_item());
        items.start * n..items.end * n
    }

    /// The items (images or sources) of room `r`.
    fn room_items(&self, r: usize) -> &[Item] {
        &self.items[self.item_ranges[r].clone()]
    }

    /// Each item's key, with its position in [`Pool::items`]: what [`Pool::find`] looks keys up in.
    pub fn item_index(&self) -> HashMap<String, usize> {
        self.items
            .iter()
            .enumerate()
            .map(|(i, it)| (it.key.clone(), i))
            .collect()
    }

    /// The image with key `key`, given the pool's [`Pool::item_index`].
    pub fn find(&self, key: &str, index: &HashMap<String, usize>) -> Option<usize> {
        match self.variants {
            None => index.get(key).copied(),
            Some(n) => {
                let source = crate::dataset::source_of(key)?;
                let v: usize = key[source.len() + 2..].parse().ok()?;
                // `-v7` and `-v0007` are not keys of variant 7: only the written form is.
                let written = v < n && crate::dataset::sample_key(source, v) == key;
                written
                    .then(|| index.get(source).map(|&i| i * n + v))
                    .flatten()
            }
        }
    }

    /// The images of each room, by room label.
    pub fn room_counts(&self) -> BTreeMap<&str, usize> {
        self.rooms
            .iter()
            .enumerate()
            .map(|(r, label)| (label.as_str(), self.room_range(r).len()))
            .collect()
    }

    /// The largest distance between two of its images (K_b when the pool is the whole building).
    pub fn max_distance(&self) -> f64 {
        let pts: Vec<[f64; 2]> = self.items.iter().map(|i| [i.x, i.y]).collect();
        crate::geom::max_distance(&pts)
    }
}

/// How pairs are drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct PairConfig {
    /// Room or pose labels.
    pub task: Task,
    /// Probability that the second image is from the first image's room.
    pub same: f64,
    /// K_b (m): the pose label's divisor.
    pub k_b: f64,
    /// Pairs per epoch.
    pub count: usize,
    /// The seed; each epoch's generator derives from it and the epoch number.
    pub seed: u64,
    /// Whether an image may be paired with itself (same key).
    pub allow_self: bool,
}

/// One pair: indices into the first and second pools, and its label.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pair {
    /// Index of the first image in the first pool.
    pub a: usize,
    /// Index of the second image in the second pool.
    pub b: usize,
    /// Whether both are from the same room.
    pub same_room: bool,
    /// Distance between their positions (m).
    pub distance_m: f64,
    /// The label: room task 0 / 1; pose task distance / K_b within a room, 1 across rooms.
    pub label: f64,
}

/// Draws labelled pairs, epoch by epoch, as a stream.
#[derive(Debug, Clone)]
pub struct PairSampler {
    a: Pool,
    b: Option<Pool>,
    config: PairConfig,
    /// For each room of the first pool, its index in the second pool (None: the second pool has no
    /// image of that room).
    room_in_b: Vec<Option<usize>>,
    /// The second pool's item index, to find a first image in it when self pairs are excluded (None:
    /// self pairs allowed, or one pool).
    b_index: Option<HashMap<String, usize>>,
    /// First-pool images whose room has no other image in the second pool (a same-room draw for them
    /// becomes a different-room pair).
    lonely: usize,
}

impl PairSampler {
    /// A sampler of pairs (a from `a`, b from `b`, or from `a` as well when `b` is None).
    ///
    /// # Errors
    /// `same` outside [0, 1]; a count of 0; a non-positive K_b; only one room where different-room pairs
    /// are needed; a K_b smaller than a within-room distance (a pose label above 1).
    pub fn new(a: Pool, b: Option<Pool>, config: PairConfig) -> Result<PairSampler> {
        if !(0.0..=1.0).contains(&config.same) {
            return Err(Error::invalid(format!(
                "same-room share {}: give a number from 0 to 1 (0.5 = half the pairs from the same room)",
                config.same
            )));
        }
        if config.count == 0 {
            return Err(Error::invalid(
                "pairs per epoch 0: an epoch needs at least one pair",
            ));
        }
        if !(config.k_b.is_finite() && config.k_b > 0.0) {
            return Err(Error::invalid(format!(
                "K_b = {} m: it must be a positive distance (the building's largest distance between two frames)",
                config.k_b
            )));
        }
        let second = b.as_ref().unwrap_or(&a);
        let b_room: HashMap<&str, usize> = second
            .rooms
            .iter()
            .enumerate()
            .map(|(i, r)| (r.as_str(), i))
            .collect();
        let room_in_b: Vec<Option<usize>> = a
            .rooms
            .iter()
            .map(|r| b_room.get(r.as_str()).copied())
            .collect();
        // Every room of the first pool needs images of other rooms in the second, unless all pairs are
        // same-room; the room task needs two rooms in any case.
        let one_room = |pool: &Pool| pool.rooms.len() == 1;
        if config.task == Task::Room && one_room(&a) && one_room(second) && a.rooms == second.rooms
        {
            return Err(Error::invalid(format!(
                "{} has one room ({}): the room task needs pairs from different rooms; use a set with more rooms",
                a.origin, a.rooms[0]
            )));
        }
        if config.same < 1.0 {
            for (r, room) in a.rooms.iter().enumerate() {
                let own = room_in_b[r].map_or(0, |i| second.room_range(i).len());
                if own == second.len() {
                    return Err(Error::invalid(format!(
                        "{} has no image outside room {room}, so a different-room pair for the {} images of {room} in {} cannot be drawn; use ⟨same⟩ 1 or a set with more rooms",
                        second.origin,
                        a.room_range(r).len(),
                        a.origin
                    )));
                }
            }
        }
        let b_index = (!config.allow_self && b.is_some()).then(|| second.item_index());
        // A room is lonely for all its first images when the second pool has none of it; for one first
        // image when the second pool's only image of it is that image, with self pairs excluded. The
        // first pool's index is built only if a second pool has a room of one image.
        let mut a_index = None;
        let mut lonely = 0;
        for (r, rb) in room_in_b.iter().enumerate() {
            let range = rb.map_or(0..0, |rb| second.room_range(rb));
            if range.is_empty() {
                lonely += a.room_range(r).len();
            } else if range.len() == 1 && !config.allow_self {
                let me = if b.is_none() {
                    Some(range.start)
                } else {
                    let index = a_index.get_or_insert_with(|| a.item_index());
                    a.find(&second.key(range.start), index)
                };
                lonely += usize::from(me.is_some_and(|i| a.room_range(r).contains(&i)));
            }
        }
        if config.task == Task::Pose {
            // The largest within-room distance bounds every same-room pair's distance.
            for (r, room) in a.rooms.iter().enumerate() {
                let mut pts: Vec<[f64; 2]> = a.room_items(r).iter().map(|i| [i.x, i.y]).collect();
                if b.is_some()
                    && let Some(rb) = room_in_b[r]
                {
                    pts.extend(second.room_items(rb).iter().map(|i| [i.x, i.y]));
                }
                let d = crate::geom::max_distance(&pts);
                if d > config.k_b * (1.0 + 1e-12) {
                    return Err(Error::invalid(format!(
                        "K_b = {} m is smaller than a distance within room {room} ({d:.3} m), so a pose label would be above 1; give a larger ⟨kb⟩ (the building's largest distance between two frames)",
                        config.k_b
                    )));
                }
            }
        }
        Ok(PairSampler {
            a,
            b,
            config,
            room_in_b,
            b_index,
            lonely,
        })
    }

    /// The first pool.
    pub fn first(&self) -> &Pool {
        &self.a
    }

    /// The second pool (the first, when pairs are drawn within one pool).
    pub fn second(&self) -> &Pool {
        self.b.as_ref().unwrap_or(&self.a)
    }

    /// The configuration.
    pub fn config(&self) -> &PairConfig {
        &self.config
    }

    /// The share of same-room pairs to expect: P, less the same-room draws of images whose room has no
    /// partner in the second pool (those become different-room pairs).
    pub fn expected_same_share(&self) -> f64 {
        self.config.same * (1.0 - self.lonely as f64 / self.a.len() as f64)
    }

    /// Images of the first pool with no same-room partner in the second.
    pub fn lonely(&self) -> usize {
        self.lonely
    }

    /// The pairs of epoch `epoch`: `count` of them, drawn as the iterator is advanced.
    pub fn epoch(&self, epoch: u64) -> impl Iterator<Item = Pair> + '_ {
        let mut rng = crate::seed::rng(crate::seed::derive(self.config.seed, "pairs", epoch));
        (0..self.config.count).map(move |_| self.draw(&mut rng))
    }

    /// The second pool's image with the key of first image `a`, when self pairs are excluded.
    fn self_in_b(&self, a: usize) -> Option<usize> {
        if self.config.allow_self {
            return None;
        }
        match &self.b_index {
            None => Some(a),
            Some(index) => self.second().find(&self.a.key(a), index),
        }
    }

    fn draw(&self, rng: &mut crate::seed::Rng) -> Pair {
        let second = self.second();
        let a = rng.random_range(0..self.a.len() as u64) as usize;
        let room_a = self.a.room(a);
        let want_same = rng.random::<f64>() < self.config.same;
        let mut b = None;
        if want_same && let Some(r) = self.room_in_b[room_a] {
            let range = second.room_range(r);
            // Uniform over the room, skipping the image itself when self pairs are excluded.
            let me = self.self_in_b(a).filter(|i| range.contains(i));
            let n = range.len() - usize::from(me.is_some());
            if n > 0 {
                let mut j = range.start + rng.random_range(0..n as u64) as usize;
                if me.is_some_and(|m| j >= m) {
                    j += 1;
                }
                b = Some(j);
            }
        }
        let b = b.unwrap_or_else(|| {
            // Uniform over the images of every other room: an index into the pool with the room's range
            // cut out.
            let own = self.room_in_b[room_a].map_or(0..0, |r| second.room_range(r));
            let j = rng.random_range(0..(second.len() - own.len()) as u64) as usize;
            if j >= own.start { j + own.len() } else { j }
        });
        let same_room = self.a.rooms[room_a] == second.rooms[second.room(b)];
        let ((xa, ya), (xb, yb)) = (self.a.position(a), second.position(b));
        let distance_m = (xa - xb).hypot(ya - yb);
        let label = match (self.config.task, same_room) {
            (Task::Room, true) => 0.0,
            (_, false) => 1.0,
            // The construction checked K_b against every within-room distance; the bound only absorbs
            // the last bit of rounding.
            (Task::Pose, true) => (distance_m / self.config.k_b).min(1.0),
        };
        Pair {
            a,
            b,
            same_room,
            distance_m,
            label,
        }
    }

    /// The CSV row of a pair: epoch, a_key, b_key, label, a_room, b_room, distance_m.
    pub fn row(&self, epoch: u64, pair: &Pair) -> [String; 7] {
        let second = self.second();
        [
            epoch.to_string(),
            self.a.key(pair.a).into_owned(),
            second.key(pair.b).into_owned(),
            pair.label.to_string(),
            self.a.rooms[self.a.room(pair.a)].clone(),
            second.rooms[second.room(pair.b)].clone(),
            pair.distance_m.to_string(),
        ]
    }
}

/// The columns of a pair list.
pub const PAIR_COLUMNS: [&str; 7] = [
    "epoch",
    "a_key",
    "b_key",
    "label",
    "a_room",
    "b_room",
    "distance_m",
];

/// A source (a set or panorama manifest, a shard folder) that is not there.
pub fn missing_source(source: &Path) -> Error {
    Error::file_not_found(
        source,
        format!("{}: no such set manifest or shard folder", source.display()),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three rooms: A with 3 images on a line, B with 2, C with 1.
    fn pool() -> Pool {
        let rows = [
            ("a0", "A", 0.0, 0.0),
            ("b0", "B", 10.0, 0.0),
            ("a1", "A", 1.0, 0.0),
            ("c0", "C", 20.0, 0.0),
            ("a2", "A", 3.0, 0.0),
            ("b1", "B", 10.0, 4.0),
        ];
        Pool::new(
            "test",
            rows.iter()
                .map(|&(k, r, x, y)| (k.to_string(), r.to_string(), x, y))
                .collect(),
        )
        .unwrap()
    }

    fn config(task: Task, same: f64) -> PairConfig {
        PairConfig {
            task,
            same,
            k_b: 20.4,
            count: 20_000,
            seed: 7,
            allow_self: false,
        }
    }

    #[test]
    fn pools_group_by_room_in_input_order() {
        let p = pool();
        assert_eq!(p.rooms, ["A", "B", "C"]);
        let keys: Vec<Cow<str>> = (0..p.len()).map(|j| p.key(j)).collect();
        assert_eq!(keys, ["a0", "a1", "a2", "b0", "b1", "c0"]);
        let ranges: Vec<Range<usize>> = (0..3).map(|r| p.room_range(r)).collect();
        assert_eq!(ranges, [0..3, 3..5, 5..6]);
    }

    #[test]
    fn labels_follow_the_task() {
        let s = PairSampler::new(pool(), None, config(Task::Pose, 0.5)).unwrap();
        for pair in s.epoch(0).take(2000) {
            let (a, b) = (s.first().key(pair.a), s.second().key(pair.b));
            assert_ne!(a, b, "no self pairs");
            let ((xa, ya), (xb, yb)) = (s.first().position(pair.a), s.second().position(pair.b));
            let d = ((xa - xb).powi(2) + (ya - yb).powi(2)).sqrt();
            assert!((pair.distance_m - d).abs() < 1e-12);
            if a[..1] == b[..1] {
                assert!(pair.same_room);
                assert!((pair.label - d / 20.4).abs() < 1e-15);
            } else {
                assert_eq!(pair.label, 1.0);
            }
        }
        let r = PairSampler::new(pool(), None, config(Task::Room, 0.5)).unwrap();
        assert!(
            r.epoch(0)
                .all(|p| p.label == if p.same_room { 0.0 } else { 1.0 })
        );
    }

    #[test]
    fn the_same_room_share_converges_and_lonely_images_fall_back() {
        // c0 is alone in C: its same-room draws become different-room pairs (1/6 of the anchors).
        let s = PairSampler::new(pool(), None, config(Task::Room, 0.3)).unwrap();
        assert_eq!(s.lonely(), 1);
        let expected = 0.3 * 5.0 / 6.0;
        assert!((s.expected_same_share() - expected).abs() < 1e-12);
        let n = s.config().count as f64;
        let same = s.epoch(3).filter(|p| p.same_room).count() as f64 / n;
        let sigma = (expected * (1.0 - expected) / n).sqrt();
        assert!(
            (same - expected).abs() < 4.0 * sigma,
            "{same} vs {expected}"
        );
    }

    #[test]
    fn the_first_image_is_uniform_and_the_second_uniform_over_other_rooms() {
        let s = PairSampler::new(pool(), None, config(Task::Room, 0.0)).unwrap();
        let mut first = [0usize; 6];
        let mut b_given_a0 = [0usize; 6];
        for p in s.epoch(1) {
            first[p.a] += 1;
            if p.a == 0 {
                b_given_a0[p.b] += 1;
            }
        }
        let n = s.config().count as f64;
        for c in first {
            assert!((c as f64 / n - 1.0 / 6.0).abs() < 0.02, "{first:?}");
        }
        // Room A is 0..3: never drawn; B and C images equally likely.
        assert_eq!(&b_given_a0[..3], &[0, 0, 0]);
        let total: usize = b_given_a0.iter().sum();
        for c in &b_given_a0[3..] {
            assert!(
                (*c as f64 / total as f64 - 1.0 / 3.0).abs() < 0.05,
                "{b_given_a0:?}"
            );
        }
    }

    #[test]
    fn epochs_are_deterministic_and_differ() {
        let s = PairSampler::new(pool(), None, config(Task::Pose, 0.5)).unwrap();
        let e0: Vec<Pair> = s.epoch(0).take(100).collect();
        assert_eq!(e0, s.epoch(0).take(100).collect::<Vec<_>>());
        assert_ne!(e0, s.epoch(1).take(100).collect::<Vec<_>>());
    }

    #[test]
    fn self_pairs_only_when_asked() {
        let mut c = config(Task::Room, 1.0);
        c.allow_self = true;
        let s = PairSampler::new(pool(), None, c).unwrap();
        assert_eq!(s.lonely(), 0);
        assert!(s.epoch(0).any(|p| p.a == p.b));
        let s = PairSampler::new(pool(), None, config(Task::Room, 1.0)).unwrap();
        assert!(s.epoch(0).all(|p| p.a != p.b));
    }

    #[test]
    fn a_second_pool_is_used_for_the_second_image() {
        let map = Pool::new(
            "map",
            vec![
                ("m-a".into(), "A".into(), 0.5, 0.0),
                ("m-b".into(), "B".into(), 10.0, 1.0),
            ],
        )
        .unwrap();
        let s = PairSampler::new(pool(), Some(map), config(Task::Room, 0.5)).unwrap();
        // C has no image in the map: c0's same-room draws fall back.
        assert_eq!(s.lonely(), 1);
        for p in s.epoch(0).take(500) {
            assert!(s.second().key(p.b).starts_with("m-"));
        }
    }

    /// `pool()`'s rows as sources of `n` variants each, and the same images written out one by one.
    fn variant_pools(n: usize) -> (Pool, Pool) {
        let rows: Vec<(String, String, f64, f64)> = [
            ("a0", "A", 0.0, 0.0),
            ("b0", "B", 10.0, 0.0),
            ("a1", "A", 1.0, 0.0),
            ("c0", "C", 20.0, 0.0),
        ]
        .iter()
        .map(|&(k, r, x, y)| (k.to_string(), r.to_string(), x, y))
        .collect();
        let expanded = rows
            .iter()
            .flat_map(|(k, r, x, y)| {
                (0..n).map(move |v| (format!("{k}-v{v:03}"), r.clone(), *x, *y))
            })
            .collect();
        (
            Pool::with_variants("sources", rows, n).unwrap(),
            Pool::new("images", expanded).unwrap(),
        )
    }

    #[test]
    fn a_pool_of_variants_is_its_images_written_out() {
        let (sources, images) = variant_pools(3);
        assert_eq!(sources.len(), 12);
        assert_eq!(sources.items().len(), 4);
        assert_eq!(sources.room_counts(), images.room_counts());
        let index = sources.item_index();
        for j in 0..images.len() {
            assert_eq!(sources.key(j), images.key(j));
            assert_eq!(sources.room(j), images.room(j));
            assert_eq!(sources.position(j), images.position(j));
            assert_eq!(sources.find(&images.key(j), &index), Some(j));
        }
        for absent in [
            "a0-v003", "a0-v1", "a0-v0001", "zz-v000", "a0", "a0-v", "-v000",
        ] {
            assert_eq!(sources.find(absent, &index), None, "{absent}");
        }
        let e = Pool::with_variants("p", vec![("x".into(), "A".into(), 0.0, 0.0)], 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("0 variants"), "{e}");
    }

    #[test]
    fn a_pool_of_variants_draws_the_pairs_of_its_images() {
        let (sources, images) = variant_pools(3);
        let (map_sources, map_images) = variant_pools(2);
        for (task, same, allow_self) in [
            (Task::Pose, 0.5, false),
            (Task::Room, 0.9, true),
            (Task::Room, 1.0, false),
        ] {
            let mut c = config(task, same);
            c.allow_self = allow_self;
            c.count = 3000;
            let cases = [
                (sources.clone(), None, images.clone(), None),
                (
                    sources.clone(),
                    Some(map_sources.clone()),
                    images.clone(),
                    Some(map_images.clone()),
                ),
                // A pool of variants against a manifest of the same keys, both ways.
                (
                    sources.clone(),
                    Some(map_images.clone()),
                    images.clone(),
                    Some(map_images.clone()),
                ),
                (
                    images.clone(),
                    Some(map_sources.clone()),
                    images.clone(),
                    Some(map_images.clone()),
                ),
            ];
            for (a, b, a_images, b_images) in cases {
                let s = PairSampler::new(a, b, c.clone()).unwrap();
                let t = PairSampler::new(a_images, b_images, c.clone()).unwrap();
                assert_eq!(s.lonely(), t.lonely());
                let rows = |s: &PairSampler| s.epoch(2).map(|p| s.row(2, &p)).collect::<Vec<_>>();
                assert_eq!(rows(&s), rows(&t), "{task:?} {same} {allow_self}");
            }
        }
    }

    #[test]
    fn an_image_whose_only_room_partner_is_itself_is_lonely() {
        // The map's only image of C is c0 itself; its only image of B is b0, which the first pool lacks.
        let map = Pool::new(
            "map",
            vec![
                ("a9".into(), "A".into(), 0.0, 0.0),
                ("b9".into(), "B".into(), 10.0, 0.0),
                ("c0-v001".into(), "C".into(), 20.0, 0.0),
            ],
        )
        .unwrap();
        let (sources, _) = variant_pools(2);
        let s =
            PairSampler::new(sources.clone(), Some(map.clone()), config(Task::Room, 1.0)).unwrap();
        assert_eq!(s.lonely(), 1);
        let c0 = sources.find("c0-v001", &sources.item_index()).unwrap();
        for p in s.epoch(0).filter(|p| p.a == c0) {
            assert!(!p.same_room, "c0-v001 has no other image of C in the map");
        }
        let mut c = config(Task::Room, 1.0);
        c.allow_self = true;
        assert_eq!(PairSampler::new(sources, Some(map), c).unwrap().lonely(), 0);
    }

    #[test]
    fn bad_configurations_are_refused_with_reasons() {
        let err = |r: Result<PairSampler>| r.unwrap_err().to_string();
        assert!(
            err(PairSampler::new(pool(), None, config(Task::Room, 1.5)))
                .contains("same-room share 1.5")
        );
        let mut c = config(Task::Pose, 0.5);
        c.k_b = 2.0;
        let e = err(PairSampler::new(pool(), None, c));
        assert!(
            e.contains("smaller than a distance within room A (3.000 m)"),
            "{e}"
        );
        let one = Pool::new(
            "one",
            vec![
                ("x".into(), "A".into(), 0.0, 0.0),
                ("y".into(), "A".into(), 1.0, 0.0),
            ],
        )
        .unwrap();
        let e = err(PairSampler::new(one.clone(), None, config(Task::Room, 0.5)));
        assert!(e.contains("one room (A)"), "{e}");
        let e = err(PairSampler::new(one, None, config(Task::Pose, 0.5)));
        assert!(e.contains("no image outside room A"), "{e}");
        let e = Pool::new("empty.csv", Vec::new()).unwrap_err().to_string();
        assert!(e.contains("empty.csv holds no images"), "{e}");
        let e = Pool::new("d.csv", vec![("x".into(), "A".into(), 0.0, 0.0); 2])
            .unwrap_err()
            .to_string();
        assert!(e.contains("key x appears twice (rows 1 and 2)"), "{e}");
    }
}

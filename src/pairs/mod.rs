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

/// One image a pair can use: its key, room (an index into [`Pool::rooms`]) and position.
#[derive(Debug, Clone, PartialEq)]
pub struct Item {
    /// The image's key (a frame key, or a shard sample key).
    pub key: String,
    /// Index of its room in the pool's room list.
    pub room: usize,
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
}

/// The images one side of a pair is drawn from, grouped by room.
#[derive(Debug, Clone)]
pub struct Pool {
    /// Where it came from (a path), for messages.
    pub origin: String,
    /// Room labels, sorted; [`Item::room`] indexes this.
    pub rooms: Vec<String>,
    /// The images, grouped by room (in room order), each room in its input order.
    pub items: Vec<Item>,
    /// The range of `items` holding each room.
    pub room_ranges: Vec<Range<usize>>,
}

impl Pool {
    /// A pool from (key, room, x, y) rows, in input order; keys must be unique.
    ///
    /// # Errors
    /// An empty input, or a key given twice.
    pub fn new(origin: &str, rows: Vec<(String, String, f64, f64)>) -> Result<Pool> {
        if rows.is_empty() {
            return Err(Error::invalid(format!(
                "{origin} holds no images: nothing to pair (check that the set or shard folder is the one you meant)"
            )));
        }
        let mut seen = HashMap::with_capacity(rows.len());
        for (i, (key, ..)) in rows.iter().enumerate() {
            if let Some(first) = seen.insert(key.as_str(), i) {
                return Err(Error::invalid(format!(
                    "{origin}: key {key} appears twice (rows {} and {}); keys must be unique",
                    first + 1,
                    i + 1
                )));
            }
        }
        let mut by_room: BTreeMap<String, Vec<(String, f64, f64)>> = BTreeMap::new();
        for (key, room, x, y) in rows {
            by_room.entry(room).or_default().push((key, x, y));
        }
        let mut pool = Pool {
            origin: origin.to_string(),
            rooms: Vec::with_capacity(by_room.len()),
            items: Vec::new(),
            room_ranges: Vec::with_capacity(by_room.len()),
        };
        for (r, (room, members)) in by_room.into_iter().enumerate() {
            let start = pool.items.len();
            pool.items.extend(
                members
                    .into_iter()
                    .map(|(key, x, y)| Item { key, room: r, x, y }),
            );
            pool.rooms.push(room);
            pool.room_ranges.push(start..pool.items.len());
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

    /// A pool of every sample of a shard folder (from `index.json`), each with its source's room and
    /// position (from the folder's `sources.csv`).
    ///
    /// # Errors
    /// A missing or malformed index or `sources.csv`, a sample whose source is not listed.
    pub fn from_shards(dir: &Path) -> Result<Pool> {
        let index = crate::dataset::read_index(dir)?;
        let sources_path = dir.join(crate::dataset::SOURCES_FILE);
        if !sources_path.exists() {
            return Err(Error::invalid(format!(
                "{} is missing: it gives the room and pose of each sample's source; rerun `coldforge materialize` into {} (it keeps the finished shards and writes the file)",
                sources_path.display(),
                dir.display()
            )));
        }
        let table = Table::read(&sources_path, &["key", "room", "x", "y"])?;
        let sources: HashMap<String, (String, f64, f64)> = crate::manifest::labelled_rows(&table)?
            .into_iter()
            .map(|(key, room, x, y)| (key, (room, x, y)))
            .collect();
        let mut rows = Vec::with_capacity(index.total);
        for key in index.config.keys() {
            let source = crate::dataset::source_of(&key).ok_or_else(|| {
                Error::invalid(format!(
                    "{}: sample key {key} is not SOURCE-vNNN, so its source (room, pose) is unknown",
                    dir.join("index.json").display()
                ))
            })?;
            let (room, x, y) = sources.get(source).ok_or_else(|| {
                Error::invalid(format!(
                    "{}: sample {key} comes from source {source}, which {} does not list",
                    dir.join("index.json").display(),
                    sources_path.display()
                ))
            })?;
            rows.push((key, room.clone(), *x, *y));
        }
        Pool::new(&dir.display().to_string(), rows)
    }

    /// [`Pool::from_shards`] for a folder, [`Pool::from_csv`] for a file.
    ///
    /// # Errors
    /// As those.
    pub fn open(path: &Path) -> Result<Pool> {
        if path.is_dir() {
            Pool::from_shards(path)
        } else {
            Pool::from_csv(path)
        }
    }

    /// Number of images.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether the pool is empty (never, for a constructed pool).
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// The images of each room, by room label.
    pub fn room_counts(&self) -> BTreeMap<&str, usize> {
        self.rooms
            .iter()
            .zip(&self.room_ranges)
            .map(|(r, range)| (r.as_str(), range.len()))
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
    /// For each image of the first pool, its room's index in the second pool (None: the second pool has
    /// no image of that room).
    room_in_b: Vec<Option<usize>>,
    /// For each image of the first pool, the index of the same key in the second pool, when self pairs are
    /// excluded.
    self_in_b: Vec<Option<usize>>,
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
                "--same {} is not a share: give a number from 0 to 1 (0.5 = half the pairs from the same room)",
                config.same
            )));
        }
        if config.count == 0 {
            return Err(Error::invalid(
                "--count 0: an epoch needs at least one pair",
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
            .items
            .iter()
            .map(|it| b_room.get(a.rooms[it.room].as_str()).copied())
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
                let own = b_room
                    .get(room.as_str())
                    .map_or(0, |&i| second.room_ranges[i].len());
                if own == second.len() {
                    return Err(Error::invalid(format!(
                        "{} has no image outside room {room}, so a different-room pair for the {} images of {room} in {} cannot be drawn; use --same 1 or a set with more rooms",
                        second.origin,
                        a.room_ranges[r].len(),
                        a.origin
                    )));
                }
            }
        }
        let self_in_b: Vec<Option<usize>> = if config.allow_self {
            vec![None; a.len()]
        } else if b.is_none() {
            (0..a.len()).map(Some).collect()
        } else {
            let keys: HashMap<&str, usize> = second
                .items
                .iter()
                .enumerate()
                .map(|(i, it)| (it.key.as_str(), i))
                .collect();
            a.items
                .iter()
                .map(|it| keys.get(it.key.as_str()).copied())
                .collect()
        };
        let lonely = (0..a.len())
            .filter(|&i| {
                room_in_b[i].is_none_or(|r| {
                    let n = second.room_ranges[r].len();
                    n == 0 || (n == 1 && self_in_b[i].is_some())
                })
            })
            .count();
        if config.task == Task::Pose {
            // The largest within-room distance bounds every same-room pair's distance.
            for (r, room) in a.rooms.iter().enumerate() {
                let mut pts: Vec<[f64; 2]> = a.items[a.room_ranges[r].clone()]
                    .iter()
                    .map(|i| [i.x, i.y])
                    .collect();
                if b.is_some()
                    && let Some(&rb) = b_room.get(room.as_str())
                {
                    pts.extend(
                        second.items[second.room_ranges[rb].clone()]
                            .iter()
                            .map(|i| [i.x, i.y]),
                    );
                }
                let d = crate::geom::max_distance(&pts);
                if d > config.k_b * (1.0 + 1e-12) {
                    return Err(Error::invalid(format!(
                        "K_b = {} m is smaller than a distance within room {room} ({d:.3} m), so a pose label would be above 1; give a larger --kb (the building's largest distance between two frames)",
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
            self_in_b,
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

    fn draw(&self, rng: &mut crate::seed::Rng) -> Pair {
        let second = self.second();
        let a = rng.random_range(0..self.a.len() as u64) as usize;
        let want_same = rng.random::<f64>() < self.config.same;
        let mut b = None;
        if want_same && let Some(r) = self.room_in_b[a] {
            let range = second.room_ranges[r].clone();
            // Uniform over the room, skipping the image itself when self pairs are excluded.
            let me = self.self_in_b[a].filter(|i| range.contains(i));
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
            let own = self.room_in_b[a].map_or(0..0, |r| second.room_ranges[r].clone());
            let j = rng.random_range(0..(second.len() - own.len()) as u64) as usize;
            if j >= own.start { j + own.len() } else { j }
        });
        let (ia, ib) = (&self.a.items[a], &second.items[b]);
        let same_room = self.a.rooms[ia.room] == second.rooms[ib.room];
        let distance_m = (ia.x - ib.x).hypot(ia.y - ib.y);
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
        let (ia, ib) = (&self.a.items[pair.a], &second.items[pair.b]);
        [
            epoch.to_string(),
            ia.key.clone(),
            ib.key.clone(),
            pair.label.to_string(),
            self.a.rooms[ia.room].clone(),
            second.rooms[ib.room].clone(),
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
        let keys: Vec<&str> = p.items.iter().map(|i| i.key.as_str()).collect();
        assert_eq!(keys, ["a0", "a1", "a2", "b0", "b1", "c0"]);
        assert_eq!(p.room_ranges, [0..3, 3..5, 5..6]);
    }

    #[test]
    fn labels_follow_the_task() {
        let s = PairSampler::new(pool(), None, config(Task::Pose, 0.5)).unwrap();
        for pair in s.epoch(0).take(2000) {
            let (a, b) = (&s.first().items[pair.a], &s.second().items[pair.b]);
            assert_ne!(a.key, b.key, "no self pairs");
            let d = ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt();
            assert!((pair.distance_m - d).abs() < 1e-12);
            if a.key[..1] == b.key[..1] {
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
            assert!(s.second().items[p.b].key.starts_with("m-"));
        }
    }

    #[test]
    fn bad_configurations_are_refused_with_reasons() {
        let err = |r: Result<PairSampler>| r.unwrap_err().to_string();
        assert!(
            err(PairSampler::new(pool(), None, config(Task::Room, 1.5))).contains("--same 1.5")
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

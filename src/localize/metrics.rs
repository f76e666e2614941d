//! Global localization and its figures: each query takes the pose of its nearest map descriptor; the
//! position error, whether the retrieved image is in the query's room, and Recall@1 % (the geometrically
//! nearest map image is among the round(1 % · |map|) nearest descriptors), summarised as mean, median and
//! 90th percentile.

use super::knn::MapIndex;
use super::places::Place;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The outcome of one query.
#[derive(Debug, Clone, PartialEq)]
pub struct QueryResult {
    /// Index of the query in its set.
    pub query: usize,
    /// Index of the retrieved (nearest-descriptor) map image.
    pub retrieved: usize,
    /// Euclidean distance between the two descriptors.
    pub descriptor_distance: f64,
    /// Distance between the query's and the retrieved image's positions, metres.
    pub error_m: f64,
    /// Whether the retrieved image is in the query's room.
    pub same_room: bool,
    /// Index of the geometrically nearest map image.
    pub nearest: usize,
    /// Its distance to the query, metres (the best error a retrieval could get).
    pub nearest_m: f64,
    /// Whether a map image at that smallest distance is among the Recall@1 % nearest descriptors.
    pub recall_hit: bool,
}

/// How many nearest descriptors Recall@1 % looks at: round(1 % of the map), at least one.
pub fn recall_depth(map_len: usize) -> usize {
    ((map_len as f64 * 0.01).round() as usize).max(1)
}

fn planar(a: &Place, b: &Place) -> f64 {
    (a.x - b.x).hypot(a.y - b.y)
}

/// Checks that every room of the test set has map images.
///
/// # Errors
/// The rooms the map lacks, with their query counts.
pub fn check_rooms(map: &[Place], test: &[Place], test_name: &str) -> Result<()> {
    let mapped: std::collections::BTreeSet<&str> = map.iter().map(|p| p.room.as_str()).collect();
    let mut missing: BTreeMap<&str, usize> = BTreeMap::new();
    for p in test {
        if !mapped.contains(p.room.as_str()) {
            *missing.entry(p.room.as_str()).or_insert(0) += 1;
        }
    }
    if missing.is_empty() {
        return Ok(());
    }
    let list: Vec<String> = missing
        .iter()
        .map(|(r, n)| format!("{r} ({n} images)"))
        .collect();
    Err(Error::invalid(format!(
        "test set {test_name} has rooms the map does not: {}; the map has {}. A query there can never be \
         localized right: build the map from a sequence that visits every room, or leave those rooms out",
        list.join(", "),
        mapped.into_iter().collect::<Vec<_>>().join(", ")
    )))
}

/// Localizes every query of `test` (descriptors `test_desc`) against the map.
///
/// # Errors
/// A query descriptor of another size than the map's; descriptor and place counts that disagree.
pub fn localize(
    index: &MapIndex,
    map: &[Place],
    test: &[Place],
    test_desc: &[Vec<f32>],
) -> Result<Vec<QueryResult>> {
    if index.len() != map.len() || test.len() != test_desc.len() {
        return Err(Error::invalid(format!(
            "{} map descriptors for {} map images, {} query descriptors for {} queries",
            index.len(),
            map.len(),
            test_desc.len(),
            test.len()
        )));
    }
    let depth = recall_depth(map.len());
    test.iter()
        .zip(test_desc)
        .enumerate()
        .map(|(qi, (q, d))| {
            let neighbours = index.nearest_n(d, depth)?;
            let best = neighbours[0];
            let retrieved = &map[best.index];
            let (nearest, nearest_m) = map
                .iter()
                .enumerate()
                .map(|(i, m)| (i, planar(q, m)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("the map is not empty");
            // Ties: any map image at the smallest distance counts as the nearest.
            let recall_hit = neighbours
                .iter()
                .any(|n| planar(q, &map[n.index]) <= nearest_m);
            Ok(QueryResult {
                query: qi,
                retrieved: best.index,
                descriptor_distance: f64::from(best.distance2).sqrt(),
                error_m: planar(q, retrieved),
                same_room: retrieved.room == q.room,
                nearest,
                nearest_m,
                recall_hit,
            })
        })
        .collect()
}

/// The `p`-th percentile (0–100) of sorted values, interpolating linearly between closest ranks (NumPy's
/// default).
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let rank = p / 100.0 * (n - 1) as f64;
            let (lo, hi) = (rank.floor() as usize, rank.ceil() as usize);
            sorted[lo] + (sorted[hi] - sorted[lo]) * (rank - lo as f64)
        }
    }
}

/// The figures of a group of queries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Queries.
    pub queries: usize,
    /// Mean position error, metres.
    #[serde(deserialize_with = "crate::formats::number_or_nan")]
    pub mean_error_m: f64,
    /// Median position error, metres.
    #[serde(deserialize_with = "crate::formats::number_or_nan")]
    pub median_error_m: f64,
    /// 90th percentile of the position error, metres.
    #[serde(deserialize_with = "crate::formats::number_or_nan")]
    pub p90_error_m: f64,
    /// Share of queries whose retrieved image is in their room.
    #[serde(deserialize_with = "crate::formats::number_or_nan")]
    pub room_share: f64,
    /// Share of queries whose geometrically nearest map image is among the Recall@1 % nearest descriptors.
    #[serde(deserialize_with = "crate::formats::number_or_nan")]
    pub recall_at_1pct: f64,
}

impl Summary {
    /// The figures of `results` (NaN for an empty group).
    pub fn of<'a>(results: impl IntoIterator<Item = &'a QueryResult>) -> Summary {
        let mut errors = Vec::new();
        let (mut rooms, mut hits) = (0usize, 0usize);
        for r in results {
            errors.push(r.error_m);
            rooms += usize::from(r.same_room);
            hits += usize::from(r.recall_hit);
        }
        errors.sort_by(f64::total_cmp);
        let n = errors.len();
        let share = |k: usize| {
            if n == 0 {
                f64::NAN
            } else {
                k as f64 / n as f64
            }
        };
        Summary {
            queries: n,
            mean_error_m: if n == 0 {
                f64::NAN
            } else {
                errors.iter().sum::<f64>() / n as f64
            },
            median_error_m: percentile(&errors, 50.0),
            p90_error_m: percentile(&errors, 90.0),
            room_share: share(rooms),
            recall_at_1pct: share(hits),
        }
    }
}

/// The figures of a test set: overall and per room (the queries' rooms).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetSummary {
    /// The set's name.
    pub name: String,
    /// Its lighting conditions (usually one).
    pub conditions: Vec<String>,
    /// All its queries.
    pub all: Summary,
    /// Per room of the query.
    pub rooms: BTreeMap<String, Summary>,
}

impl SetSummary {
    /// The summary of one test set's results.
    pub fn of(name: &str, test: &[Place], results: &[QueryResult]) -> SetSummary {
        let mut by_room: BTreeMap<String, Vec<&QueryResult>> = BTreeMap::new();
        for r in results {
            by_room
                .entry(test[r.query].room.clone())
                .or_default()
                .push(r);
        }
        let conditions: std::collections::BTreeSet<String> =
            test.iter().map(|p| p.condition.clone()).collect();
        SetSummary {
            name: name.to_string(),
            conditions: conditions.into_iter().collect(),
            all: Summary::of(results),
            rooms: by_room
                .into_iter()
                .map(|(room, rs)| (room, Summary::of(rs)))
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn place(key: &str, room: &str, x: f64, y: f64) -> Place {
        Place {
            key: key.into(),
            room: room.into(),
            x,
            y,
            condition: "cloudy".into(),
        }
    }

    #[test]
    fn percentiles_interpolate_like_numpy() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(percentile(&v, 50.0), 2.5);
        // numpy.percentile([1, 2, 3, 4], 90) = 3.7
        assert!((percentile(&v, 90.0) - 3.7).abs() < 1e-12);
        assert_eq!(percentile(&[5.0], 90.0), 5.0);
        assert!(percentile(&[], 50.0).is_nan());
    }

    #[test]
    fn recall_at_one_percent_on_a_hand_built_map() {
        // 250 map images on a line, 1 m apart, descriptors = position reversed in order along the line, so
        // descriptor neighbours are geometric neighbours — except query B, whose descriptor points 10 m
        // away. Depth: round(2.5) = 3 (half away from zero).
        assert_eq!(recall_depth(250), 3);
        assert_eq!(recall_depth(556), 6);
        assert_eq!(recall_depth(10), 1);
        let map: Vec<Place> = (0..250)
            .map(|i| {
                place(
                    &format!("m{i}"),
                    if i < 100 { "A" } else { "B" },
                    i as f64,
                    0.0,
                )
            })
            .collect();
        let map_desc: Vec<Vec<f32>> = (0..250).map(|i| vec![-(i as f32), 0.0]).collect();
        let index = MapIndex::new(&map_desc).unwrap();
        let test = vec![
            // At 5.2 m, described as 5.1: retrieves m5 (error 0.2), nearest m5: hit.
            place("q1", "A", 5.2, 0.0),
            // At 50 m, described as 52.6: retrieves m53, depth 3 → m53, m52, m54: nearest m50 missed.
            place("q2", "A", 50.0, 0.0),
            // At 51 m, described as 52.4: neighbours m52, m53, m51 → the nearest, m51, is third: hit.
            place("q3", "A", 51.0, 0.0),
            // At 98.6 m in room A, described as 100.2: retrieves m100 (room B); m101, m99 follow, and
            // m99 is the nearest: a hit in the wrong room.
            place("q4", "A", 98.6, 0.0),
        ];
        let test_desc = vec![
            vec![-5.1, 0.0],
            vec![-52.6, 0.0],
            vec![-52.4, 0.0],
            vec![-100.2, 0.0],
        ];
        let r = localize(&index, &map, &test, &test_desc).unwrap();
        let got: Vec<(usize, bool, bool)> = r
            .iter()
            .map(|r| (r.retrieved, r.same_room, r.recall_hit))
            .collect();
        assert_eq!(
            got,
            [
                (5, true, true),
                (53, true, false),
                (52, true, true),
                (100, false, true)
            ]
        );
        assert!((r[0].error_m - 0.2).abs() < 1e-9);
        assert_eq!((r[1].nearest, r[1].nearest_m), (50, 0.0));
        assert!((r[3].error_m - 1.4).abs() < 1e-9);
        let s = Summary::of(&r);
        assert_eq!(s.queries, 4);
        assert_eq!(s.room_share, 0.75);
        assert_eq!(s.recall_at_1pct, 0.75);
        // Errors 0.2, 3, 1, 1.4 → sorted 0.2, 1, 1.4, 3.
        assert!((s.mean_error_m - 5.6 / 4.0).abs() < 1e-9);
        assert!((s.median_error_m - 1.2).abs() < 1e-9);
        let per = SetSummary::of("t", &test, &r);
        assert_eq!(per.rooms.len(), 1);
        assert_eq!(per.conditions, ["cloudy"]);
    }

    #[test]
    fn unmapped_rooms_and_mismatched_descriptors_are_refused() {
        let map = vec![place("m", "A", 0.0, 0.0)];
        let test = vec![place("q", "B", 1.0, 0.0), place("r", "B", 2.0, 0.0)];
        let e = check_rooms(&map, &test, "test1").unwrap_err().to_string();
        assert!(
            e.contains("test set test1 has rooms the map does not: B (2 images)"),
            "{e}"
        );
        let index = MapIndex::new(&[vec![0.0; 5]]).unwrap();
        let e = localize(&index, &map, &test[..1], &[vec![0.0; 4]])
            .unwrap_err()
            .to_string();
        assert!(e.contains("has 4 values but the map's have 5"), "{e}");
    }
}

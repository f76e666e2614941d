//! The robot's path through the building and the sequences that follow it.
//!
//! One route visits all nine rooms (in through a door, a loop inside, out again) and returns along the
//! corridor, as the COLD robot did. Each sequence drives it with its own lateral offsets, speed and timing
//! jitter, so the test sequences' poses differ from the training sequences'.

use crate::cold::{Condition, SequenceId};
use crate::seed;
use rand::Rng as _;
use std::f64::consts::PI;

/// A pose in the building frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Capture time, microseconds since the Unix epoch.
    pub time_us: i64,
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Heading (rad), in (-π, π].
    pub yaw: f64,
}

/// One sequence of the synthetic building, and its size at `--scale 1.0`.
#[derive(Debug, Clone, Copy)]
pub struct SequenceSpec {
    /// Which sequence.
    pub id: SequenceId,
    /// Frames at scale 1.0 (the paper's counts; night1/sunny3 split their 5708 as 2900/2808).
    pub frames: usize,
    /// Unix time of the first frame (s): each sequence was "recorded" at its own date and hour.
    pub start_unix_s: i64,
    /// Robot speed (m/s).
    pub speed: f64,
}

/// The six sequences of Freiburg part A, path 2, used by the paper.
pub const SEQUENCES: [SequenceSpec; 6] = [
    spec(Condition::Cloudy, 3, 2778, 1_152_904_768, 0.32),
    spec(Condition::Night, 1, 2900, 1_152_820_611, 0.30),
    spec(Condition::Sunny, 3, 2808, 1_152_955_249, 0.31),
    spec(Condition::Cloudy, 2, 2595, 1_152_874_032, 0.34),
    spec(Condition::Night, 2, 2707, 1_152_999_884, 0.33),
    spec(Condition::Sunny, 2, 2114, 1_152_790_125, 0.36),
];

const fn spec(
    condition: Condition,
    repeat: u32,
    frames: usize,
    start_unix_s: i64,
    speed: f64,
) -> SequenceSpec {
    SequenceSpec {
        id: SequenceId {
            path: 2,
            condition,
            repeat,
        },
        frames,
        start_unix_s,
        speed,
    }
}

/// The route's corner points before smoothing: corridor, then each room as door → loop → door.
const ROUTE: &[[f64; 2]] = &[
    [-9.2, -0.1],
    // 1PO-A
    [-8.1, -0.1],
    [-8.1, 2.2],
    [-9.05, 3.45],
    [-8.0, 3.6],
    [-7.2, 2.6],
    [-8.1, 2.0],
    [-8.1, 0.1],
    // KT-A
    [-7.7, 0.1],
    [-7.7, -2.2],
    [-8.5, -3.4],
    [-7.5, -3.8],
    [-6.6, -2.8],
    [-7.7, -2.0],
    [-7.7, -0.1],
    // 2PO1-A
    [-4.7, -0.1],
    [-4.7, 2.2],
    [-5.6, 3.2],
    [-4.6, 3.7],
    [-3.9, 2.6],
    [-4.7, 2.0],
    [-4.7, 0.1],
    // PA-A
    [-3.8, 0.1],
    [-3.8, -2.2],
    [-4.6, -3.4],
    [-3.6, -3.7],
    [-2.9, -2.6],
    [-3.8, -2.0],
    [-3.8, -0.1],
    // 2PO2-A
    [-1.2, -0.1],
    [-1.2, 2.2],
    [-2.1, 3.2],
    [-1.1, 3.7],
    [-0.4, 2.6],
    [-1.2, 2.0],
    [-1.2, 0.1],
    // ST-A
    [0.3, 0.1],
    [0.3, -2.0],
    [-1.2, -2.6],
    [-1.0, -3.7],
    [0.5, -2.5],
    [0.3, -1.9],
    [0.3, -0.1],
    // LO-A
    [2.5, -0.1],
    [2.5, 2.1],
    [8.8, 2.1],
    [9.0, 2.6],
    [8.5, 2.8],
    [2.9, 2.7],
    [2.5, 2.0],
    [2.5, 0.1],
    // TL-A
    [4.3, 0.1],
    [4.3, -2.0],
    [4.1, -2.8],
    [3.3, -2.4],
    [4.3, -1.9],
    [4.3, -0.1],
    // The corridor's hall
    [7.0, -0.1],
    [8.0, -1.2],
    [8.85, -3.7],
    [7.4, -4.0],
    [6.9, -2.4],
    [7.4, -0.3],
    // Back west along the corridor.
    [6.0, 0.25],
    [-9.3, 0.25],
];

/// The smoothed route: a dense polyline with cumulative arc length.
#[derive(Debug, Clone)]
pub struct Route {
    points: Vec<[f64; 2]>,
    cumulative: Vec<f64>,
}

impl Route {
    /// The standard route, smoothed by three rounds of Chaikin corner cutting.
    pub fn standard() -> Route {
        let mut points = ROUTE.to_vec();
        for _ in 0..3 {
            points = chaikin(&points);
        }
        let mut cumulative = Vec::with_capacity(points.len());
        let mut total = 0.0;
        cumulative.push(0.0);
        for w in points.windows(2) {
            total += dist(w[0], w[1]);
            cumulative.push(total);
        }
        Route { points, cumulative }
    }

    /// Total length (m).
    pub fn length(&self) -> f64 {
        *self.cumulative.last().expect("a route has points")
    }

    /// Position and unit tangent at arc length `s` (clamped to the route).
    pub fn at(&self, s: f64) -> ([f64; 2], [f64; 2]) {
        let s = s.clamp(0.0, self.length());
        let i = match self.cumulative.binary_search_by(|c| c.total_cmp(&s)) {
            Ok(i) => i.min(self.points.len() - 2),
            Err(i) => i.saturating_sub(1).min(self.points.len() - 2),
        };
        let (a, b) = (self.points[i], self.points[i + 1]);
        let seg = (self.cumulative[i + 1] - self.cumulative[i]).max(1e-12);
        let f = (s - self.cumulative[i]) / seg;
        let tangent = [(b[0] - a[0]) / seg, (b[1] - a[1]) / seg];
        (
            [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])],
            tangent,
        )
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn chaikin(p: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(2 * p.len());
    out.push(p[0]);
    for w in p.windows(2) {
        let (a, b) = (w[0], w[1]);
        out.push([0.75 * a[0] + 0.25 * b[0], 0.75 * a[1] + 0.25 * b[1]]);
        out.push([0.25 * a[0] + 0.75 * b[0], 0.25 * a[1] + 0.75 * b[1]]);
    }
    out.push(*p.last().expect("non-empty"));
    out
}

/// Rounds to COLD's 6 decimals, so that the poses we render are exactly the poses the names carry.
pub fn round6(v: f64) -> f64 {
    let r = (v * 1e6).round() / 1e6;
    if r == 0.0 { 0.0 } else { r }
}

/// The poses of one sequence with `frames` frames: evenly spread along the route with jitter, each
/// sequence with its own smooth lateral offset (±0.12 m) and heading wobble, all drawn from `seed`.
pub fn sequence_poses(route: &Route, spec: &SequenceSpec, frames: usize, seed: u64) -> Vec<Pose> {
    let mut rng = seed::rng(seed::derive(seed, &spec.id.to_string(), 0));
    let phases: [f64; 4] = std::array::from_fn(|_| rng.random::<f64>() * 2.0 * PI);
    let wavelengths = [7.0 + 3.0 * rng.random::<f64>(), 2.5 + rng.random::<f64>()];
    let length = route.length();
    // Time per frame follows from the path length, the frame count and the sequence's speed.
    let step_s = length / spec.speed / frames.max(1) as f64;
    let mut time_us = spec.start_unix_s * 1_000_000 + rng.random_range(0..1_000_000);
    (0..frames)
        .map(|i| {
            let jitter = 0.3 * (rng.random::<f64>() - 0.5);
            let s = length * (i as f64 + 0.5 + jitter) / frames as f64;
            let (p, t) = route.at(s);
            let lateral = 0.08 * (2.0 * PI * s / wavelengths[0] + phases[0]).sin()
                + 0.04 * (2.0 * PI * s / wavelengths[1] + phases[1]).sin();
            let normal = [-t[1], t[0]];
            let wobble =
                0.03 * (2.0 * PI * s / 3.1 + phases[2]).sin() + 0.01 * (rng.random::<f64>() - 0.5);
            let yaw = wrap_angle(t[1].atan2(t[0]) + wobble);
            let dt =
                step_s * (1.0 + 0.1 * (rng.random::<f64>() - 0.5) + 0.05 * (s + phases[3]).sin());
            let pose = Pose {
                time_us,
                x: round6(p[0] + lateral * normal[0]),
                y: round6(p[1] + lateral * normal[1]),
                yaw: round6(yaw),
            };
            time_us += (dt * 1e6).round().max(1.0) as i64;
            pose
        })
        .collect()
}

/// Wraps an angle into (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let w = a.rem_euclid(2.0 * PI);
    if w > PI { w - 2.0 * PI } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::plan::FloorPlan;

    #[test]
    fn route_stays_clear_of_furniture_and_inside() {
        let plan = FloorPlan::freiburg_a();
        for spec in &SEQUENCES {
            for p in sequence_poses(&Route::standard(), spec, 3000, 7) {
                assert!(plan.room_at(p.x, p.y).is_some(), "{p:?} outside");
                for f in &plan.furniture {
                    let dx = (f.min[0] - p.x).max(p.x - f.max[0]).max(0.0);
                    let dy = (f.min[1] - p.y).max(p.y - f.max[1]).max(0.0);
                    assert!(dx.hypot(dy) > 0.3, "{p:?} within 0.3 m of {f:?}");
                }
            }
        }
    }

    #[test]
    fn visits_every_room() {
        let plan = FloorPlan::freiburg_a();
        let poses = sequence_poses(&Route::standard(), &SEQUENCES[0], 2778, 1);
        let mut seen = [0usize; 9];
        for p in &poses {
            seen[plan.room_at(p.x, p.y).unwrap()] += 1;
        }
        assert!(seen.iter().all(|&n| n > 40), "{seen:?}");
    }

    #[test]
    fn largest_distance_is_near_the_papers_k_b() {
        let route = Route::standard();
        let points: Vec<[f64; 2]> = SEQUENCES
            .iter()
            .flat_map(|s| sequence_poses(&route, s, s.frames, crate::synth::DEFAULT_SEED))
            .map(|p| [p.x, p.y])
            .collect();
        let k_b = crate::geom::max_distance(&points);
        assert!((18.7..=19.3).contains(&k_b), "K_b = {k_b} (paper: 18.99 m)");
    }

    #[test]
    fn times_increase_and_sequences_differ() {
        let route = Route::standard();
        let a = sequence_poses(&route, &SEQUENCES[0], 500, 1);
        let b = sequence_poses(&route, &SEQUENCES[3], 500, 1);
        assert!(a.windows(2).all(|w| w[1].time_us > w[0].time_us));
        let moved = a
            .iter()
            .zip(&b)
            .filter(|(p, q)| (p.x - q.x).hypot(p.y - q.y) > 0.01)
            .count();
        assert!(
            moved > 400,
            "test poses should differ from training poses ({moved})"
        );
        assert_eq!(a, sequence_poses(&route, &SEQUENCES[0], 500, 1));
    }
}

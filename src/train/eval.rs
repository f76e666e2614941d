//! Room discrimination: descriptors of both images of each pair, their distance, and "same room" when the
//! distance is under a threshold (the paper uses 0.5). Accuracy on same-room pairs, on different-room
//! pairs, balanced ((same + different) / 2: the paper's "global accuracy" in every row of its tables) and
//! pooled over all pairs; the thresholds that maximise each of the last two; and ROC AUC.

use super::model::Branch;
use crate::Result;
use crate::loader::{Images, InputSpec, to_input};
use crate::progress::Progress;
use burn::prelude::*;
use image::RgbImage;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Descriptors of `keys`' images, in order, `batch` images per forward pass.
///
/// # Errors
/// An image that cannot be loaded.
pub fn descriptors(
    model: &Branch,
    images: &Images,
    keys: &[String],
    input: InputSpec,
    batch: usize,
    progress: &dyn Progress,
) -> Result<Vec<Vec<f32>>> {
    descriptors_of(
        model,
        keys.len(),
        |i| images.load(&keys[i]),
        input,
        batch,
        Layer::Output,
        progress,
    )
}

/// Which activations a descriptor is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layer {
    /// The head's output (a Siamese branch's descriptor; a classifier's room scores).
    Output,
    /// The head's penultimate layer (a room classifier's descriptor: AlexNet's fc7).
    Penultimate,
}

/// Descriptors of images `0..n`, each loaded by `load` (in parallel within a batch), in order, `batch`
/// images per forward pass.
///
/// # Errors
/// The first image that cannot be loaded.
pub fn descriptors_of(
    model: &Branch,
    n: usize,
    load: impl Fn(usize) -> Result<RgbImage> + Sync,
    input: InputSpec,
    batch: usize,
    layer: Layer,
    progress: &dyn Progress,
) -> Result<Vec<Vec<f32>>> {
    let device = model.device();
    let mut out = Vec::with_capacity(n);
    let batch = batch.max(1);
    for start in (0..n).step_by(batch) {
        let end = (start + batch).min(n);
        let pixels: Vec<Vec<f32>> = (start..end)
            .into_par_iter()
            .map(|i| Ok(to_input(&load(i)?, input.h, input.w, input.imagenet)))
            .collect::<Result<_>>()?;
        let flat: Vec<f32> = pixels.concat();
        let x = Tensor::<4>::from_data(
            TensorData::new(flat, [end - start, 3, input.h, input.w]),
            &device,
        );
        let d = match layer {
            Layer::Output => model.forward(x),
            Layer::Penultimate => model.penultimate(x),
        };
        let size = d.dims()[1];
        let values: Vec<f32> = d.into_data().try_to_vec().expect("f32 descriptors");
        out.extend(values.chunks(size).map(<[f32]>::to_vec));
        progress.advance((end - start) as u64);
    }
    Ok(out)
}

/// Euclidean distance of two descriptors.
pub fn distance(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from(x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Accuracy of "same room iff d < threshold". (Fields in name order: eval.json has always listed them so.)
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Accuracy {
    /// (same_room + different_room) / 2: the paper's "global accuracy", which weighs both kinds of pair
    /// alike whatever their counts (absent in older eval.json files: NaN).
    #[serde(default = "nan", deserialize_with = "crate::formats::number_or_nan")]
    pub balanced: f64,
    /// Share of different-room pairs called different.
    #[serde(deserialize_with = "crate::formats::number_or_nan")]
    pub different_room: f64,
    /// Share of all pairs called right (pooled: weighted by the counts of each kind).
    #[serde(deserialize_with = "crate::formats::number_or_nan")]
    pub overall: f64,
    /// Share of same-room pairs called same.
    #[serde(deserialize_with = "crate::formats::number_or_nan")]
    pub same_room: f64,
    /// The threshold.
    #[serde(deserialize_with = "crate::formats::number_or_nan")]
    pub threshold: f64,
}

/// The room-discrimination results of a set of pairs (fields in name order, as eval.json lists them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoomEval {
    /// At the given threshold (0.5, the paper's).
    pub at_threshold: Accuracy,
    /// At the threshold that maximises overall (pooled) accuracy.
    pub best: Accuracy,
    /// At the threshold that maximises balanced accuracy (absent in older eval.json files).
    #[serde(default)]
    pub best_balanced: Option<Accuracy>,
    /// Different-room pairs.
    pub different_pairs: usize,
    /// Area under the ROC curve of −d as a same-room score (1 = perfect, 0.5 = chance).
    #[serde(deserialize_with = "crate::formats::number_or_nan")]
    pub roc_auc: f64,
    /// Same-room pairs.
    pub same_pairs: usize,
}

impl RoomEval {
    /// The paper's accuracy table for `network`: a header row, a `---` separator row, then the rows at the
    /// given threshold and at the best one (the command's table, the demo's summary and report.html).
    pub fn table_rows(&self, network: &str) -> Vec<Vec<String>> {
        let head = [
            "Network",
            "Threshold",
            "Global Test Accuracy",
            "Same Room Accuracy",
            "Different Room Accuracy",
            "Pooled Accuracy",
        ];
        let percent = |v: f64| format!("{:.2} %", 100.0 * v);
        let mut rows = vec![
            head.map(String::from).to_vec(),
            head.map(|_| "---".to_string()).to_vec(),
        ];
        let mut lines = vec![("", &self.at_threshold)];
        if let Some(b) = &self.best_balanced {
            lines.push((" (best threshold)", b));
        }
        lines.push((" (best pooled threshold)", &self.best));
        for (what, a) in lines {
            rows.push(vec![
                format!("{network}{what}"),
                format!("{:.4}", a.threshold),
                percent(a.balanced),
                percent(a.same_room),
                percent(a.different_room),
                percent(a.overall),
            ]);
        }
        rows
    }
}

fn accuracy(d: &[f64], same: &[bool], threshold: f64) -> Accuracy {
    let (mut ss, mut sn, mut dd, mut dn) = (0usize, 0usize, 0usize, 0usize);
    for (&d, &s) in d.iter().zip(same) {
        if s {
            sn += 1;
            ss += usize::from(d < threshold);
        } else {
            dn += 1;
            dd += usize::from(d >= threshold);
        }
    }
    let share = |a: usize, n: usize| {
        if n == 0 {
            f64::NAN
        } else {
            a as f64 / n as f64
        }
    };
    let (same_room, different_room) = (share(ss, sn), share(dd, dn));
    Accuracy {
        threshold,
        same_room,
        different_room,
        balanced: (same_room + different_room) / 2.0,
        overall: share(ss + dd, sn + dn),
    }
}

fn nan() -> f64 {
    f64::NAN
}

/// Evaluates distances `d` of pairs whose rooms agree where `same` is true.
pub fn room_eval(d: &[f64], same: &[bool], threshold: f64) -> RoomEval {
    let same_pairs = same.iter().filter(|&&s| s).count();
    let different_pairs = same.len() - same_pairs;
    // Candidate thresholds: just above each distinct distance, and 0.
    let mut order: Vec<usize> = (0..d.len()).collect();
    order.sort_by(|&a, &b| d[a].total_cmp(&d[b]));
    let mut best = accuracy(d, same, 0.0);
    let mut best_balanced = best;
    let share = |a: usize, n: usize| if n == 0 { 0.0 } else { a as f64 / n as f64 };
    // Sweep: calling pairs with d ≤ order[k] "same".
    let (mut ss, mut dd) = (0usize, different_pairs);
    let mut k = 0;
    while k < order.len() {
        let v = d[order[k]];
        while k < order.len() && d[order[k]] == v {
            if same[order[k]] {
                ss += 1;
            } else {
                dd -= 1;
            }
            k += 1;
        }
        let next = order.get(k).map_or(v + 1.0, |&i| d[i]);
        let overall = (ss + dd) as f64 / d.len() as f64;
        if overall > best.overall {
            best = accuracy(d, same, (v + next) / 2.0);
        }
        let balanced = (share(ss, same_pairs) + share(dd, different_pairs)) / 2.0;
        if balanced > best_balanced.balanced || best_balanced.balanced.is_nan() {
            best_balanced = accuracy(d, same, (v + next) / 2.0);
        }
    }
    RoomEval {
        same_pairs,
        different_pairs,
        at_threshold: accuracy(d, same, threshold),
        best,
        best_balanced: Some(best_balanced),
        roc_auc: roc_auc(d, same),
    }
}

/// ROC AUC: the probability that a random same-room pair is closer than a random different-room pair
/// (ties count half), by ranks (Mann–Whitney).
pub fn roc_auc(d: &[f64], same: &[bool]) -> f64 {
    let mut order: Vec<usize> = (0..d.len()).collect();
    order.sort_by(|&a, &b| d[a].total_cmp(&d[b]));
    let n_same = same.iter().filter(|&&s| s).count() as f64;
    let n_diff = d.len() as f64 - n_same;
    if n_same == 0.0 || n_diff == 0.0 {
        return f64::NAN;
    }
    // For each same-room pair: different-room pairs farther away, plus half the ties.
    let (mut wins, mut diff_seen, mut k) = (0.0f64, 0.0f64, 0);
    while k < order.len() {
        let v = d[order[k]];
        let (mut s_tie, mut d_tie) = (0.0, 0.0);
        while k < order.len() && d[order[k]] == v {
            if same[order[k]] {
                s_tie += 1.0;
            } else {
                d_tie += 1.0;
            }
            k += 1;
        }
        wins += s_tie * (n_diff - diff_seen - d_tie) + 0.5 * s_tie * d_tie;
        diff_seen += d_tie;
    }
    wins / (n_same * n_diff)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accuracy_auc_and_best_threshold_on_a_hand_made_case() {
        // Same-room pairs at 0.1, 0.3, 0.7; different-room at 0.4, 0.9, 1.2.
        let d = [0.1, 0.3, 0.7, 0.4, 0.9, 1.2];
        let same = [true, true, true, false, false, false];
        let e = room_eval(&d, &same, 0.5);
        assert_eq!((e.same_pairs, e.different_pairs), (3, 3));
        assert_eq!(e.at_threshold.same_room, 2.0 / 3.0);
        assert_eq!(e.at_threshold.different_room, 2.0 / 3.0);
        assert_eq!(e.at_threshold.overall, 4.0 / 6.0);
        // Pairs (same, diff) ordered right: 0.1 beats all 3, 0.3 all 3, 0.7 beats 0.9 and 1.2 → 8 of 9.
        assert!((e.roc_auc - 8.0 / 9.0).abs() < 1e-12);
        // Best: threshold between 0.7 and 0.9 gets 5 of 6 (or between 0.3 and 0.4: also 5); first found wins.
        assert!((e.best.overall - 5.0 / 6.0).abs() < 1e-12, "{e:?}");
        // Balanced: (same + different) / 2 whatever the counts. Two same-room pairs at 0.1 and 0.6, four
        // different-room pairs at 0.2, 0.8, 0.9, 1.0: at 0.5, same 1/2 and different 3/4 → balanced 5/8,
        // pooled 4/6. The best balanced cut is between 0.6 and 0.8 (1 and 3/4 → 7/8); the best pooled cut
        // is the same one (5 of 6).
        let (d, same) = (
            [0.1, 0.6, 0.2, 0.8, 0.9, 1.0],
            [true, true, false, false, false, false],
        );
        let e = room_eval(&d, &same, 0.5);
        assert_eq!(e.at_threshold.balanced, 5.0 / 8.0);
        assert_eq!(e.at_threshold.overall, 4.0 / 6.0);
        let b = e.best_balanced.unwrap();
        assert_eq!(b.balanced, 7.0 / 8.0);
        assert!((0.6..0.8).contains(&b.threshold), "{b:?}");
        // With many more different-room pairs, pooled and balanced part ways: one same pair at 0.5 among
        // different pairs at 0.1 and nine at 1.0 — pooled is best calling nothing "same" below 0.1 (10 of 11),
        // balanced is best cutting above 0.5 (same 1, different 9/10 → 0.95).
        let mut d = vec![0.5, 0.1];
        d.extend([1.0; 9]);
        let mut same = vec![true];
        same.extend([false; 10]);
        let e = room_eval(&d, &same, 0.5);
        assert!((e.best.overall - 10.0 / 11.0).abs() < 1e-12, "{e:?}");
        let b = e.best_balanced.unwrap();
        assert!((b.balanced - 0.95).abs() < 1e-12, "{b:?}");
        // Ties count half.
        assert_eq!(roc_auc(&[1.0, 1.0], &[true, false]), 0.5);
        assert_eq!(roc_auc(&[0.0, 1.0], &[false, true]), 0.0);
    }
}

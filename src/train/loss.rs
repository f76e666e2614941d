//! The contrastive loss of the paper: L = ½(1 − y)·d² + ½·y·max(α − d, 0)², averaged over the batch, with d
//! the Euclidean distance between the two descriptors and y the pair's label (0 similar … 1 dissimilar,
//! continuous for the pose task).

use burn::prelude::*;

/// Added under the square root so the gradient of d is finite at d = 0 (identical descriptors).
pub const EPS: f64 = 1e-12;

/// Euclidean distances `[batch]` between rows of `a` and `b` (`[batch, n]`).
pub fn distance(a: Tensor<2>, b: Tensor<2>) -> Tensor<1> {
    let squared: Tensor<1> = (a - b).powi_scalar(2).sum_dim(1).squeeze_dim(1);
    (squared + EPS).sqrt()
}

/// The mean contrastive loss of a batch: descriptors `a`, `b` (`[batch, n]`), labels `y` (`[batch]`), margin α.
pub fn contrastive(a: Tensor<2>, b: Tensor<2>, y: Tensor<1>, margin: f64) -> Tensor<1> {
    let d = distance(a, b);
    let similar = y.clone().neg().add_scalar(1.0) * d.clone().powi_scalar(2);
    let apart = d.neg().add_scalar(margin).clamp_min(0.0).powi_scalar(2);
    let dissimilar = y * apart;
    (similar + dissimilar).mul_scalar(0.5).mean()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t2(rows: &[[f32; 2]], device: &Device) -> Tensor<2> {
        let flat: Vec<f32> = rows.iter().flatten().copied().collect();
        Tensor::from_data(TensorData::new(flat, [rows.len(), 2]), device)
    }

    fn value(t: Tensor<1>) -> f64 {
        f64::from(t.into_scalar::<f32>())
    }

    #[test]
    fn the_loss_is_the_papers_formula_on_hand_computed_values() {
        let device = crate::train::backend::inference();
        let a = t2(&[[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]], &device);
        let b = t2(&[[3.0, 4.0], [3.0, 4.0], [0.0, 1.0], [0.0, 1.0]], &device);
        let y = Tensor::<1>::from_data(TensorData::new(vec![0.0f32, 1.0, 1.0, 0.25], [4]), &device);
        // d = 5, 5, 1, 1; margin 2:
        // y=0: ½·25 = 12.5; y=1, d=5: ½·max(−3,0)² = 0; y=1, d=1: ½·1² = 0.5;
        // y=¼, d=1: ½·¾·1 + ½·¼·1 = 0.5. Mean: 13.5 / 4.
        let loss = value(contrastive(a, b, y, 2.0));
        assert!((loss - 13.5 / 4.0).abs() < 1e-5, "{loss}");
    }

    #[test]
    fn the_gradient_matches_finite_differences() {
        let device = crate::train::backend::training();
        let a0 = [[0.3f32, -0.7], [1.1, 0.2], [0.0, 0.5]];
        let b0 = [[0.1f32, 0.4], [-0.3, 0.9], [0.2, 0.45]];
        let labels = vec![0.0f32, 1.0, 0.6];
        let loss_at = |a: &[[f32; 2]; 3]| {
            let dev = crate::train::backend::inference();
            let y = Tensor::<1>::from_data(TensorData::new(labels.clone(), [3]), &dev);
            value(contrastive(t2(a, &dev), t2(&b0, &dev), y, 2.0))
        };
        let a = t2(&a0, &device).require_grad();
        let y = Tensor::<1>::from_data(TensorData::new(labels.clone(), [3]), &device);
        let grads = contrastive(a.clone(), t2(&b0, &device), y, 2.0).backward();
        let g: Vec<f32> = a
            .grad(&grads)
            .expect("a gradient")
            .into_data()
            .try_to_vec()
            .unwrap();
        let h = 1e-2f32;
        for i in 0..3 {
            for j in 0..2 {
                let (mut up, mut down) = (a0, a0);
                up[i][j] += h;
                down[i][j] -= h;
                let numeric = (loss_at(&up) - loss_at(&down)) / (2.0 * f64::from(h));
                let analytic = f64::from(g[i * 2 + j]);
                assert!(
                    (numeric - analytic).abs() < 2e-3,
                    "({i},{j}): {numeric} vs {analytic}"
                );
            }
        }
    }
}

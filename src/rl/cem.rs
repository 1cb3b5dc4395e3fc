//! The cross-entropy method over a box of real parameters: sample a Gaussian population, keep
//! the best-scoring elite, refit the mean and the per-coordinate spread to it. Used to search a
//! controller's few numbers directly in the simulator; knows nothing of what they mean.

use crate::rng::Rng;

/// One cross-entropy search: a diagonal Gaussian clipped to `[lower, upper]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Cem {
    /// The current mean.
    pub mean: Vec<f64>,
    /// The current per-coordinate standard deviation.
    pub std: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// The spread never shrinks below this share of its initial value (keeps the search alive).
    min_std: Vec<f64>,
}

impl Cem {
    /// A search starting at `mean` with spread `std`, samples clipped to `[lower, upper]`.
    pub fn new(mean: Vec<f64>, std: Vec<f64>, lower: Vec<f64>, upper: Vec<f64>) -> Self {
        debug_assert!(mean.len() == std.len() && std.len() == lower.len());
        debug_assert!(lower.len() == upper.len());
        let min_std = std.iter().map(|s| 0.1 * s).collect();
        Self {
            mean,
            std,
            lower,
            upper,
            min_std,
        }
    }

    /// `n` candidates: the mean itself first (so a population never loses what the mean scores),
    /// then `n − 1` Gaussian samples, each coordinate clipped to its bounds.
    pub fn sample(&self, n: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
        (0..n)
            .map(|i| {
                self.mean
                    .iter()
                    .zip(&self.std)
                    .enumerate()
                    .map(|(k, (m, s))| {
                        let x = if i == 0 { *m } else { m + s * rng.normal() };
                        x.clamp(self.lower[k], self.upper[k])
                    })
                    .collect()
            })
            .collect()
    }

    /// Refits the mean and spread to the `elite` highest-scoring `candidates` (higher is
    /// better; ties keep the earlier candidate first).
    pub fn update(&mut self, candidates: &[Vec<f64>], scores: &[f64], elite: usize) {
        let mut order: Vec<usize> = (0..candidates.len()).collect();
        order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
        let best = &order[..elite.clamp(1, candidates.len())];
        let n = best.len() as f64;
        let coords = self.mean.iter_mut().zip(&mut self.std).zip(&self.min_std);
        for (k, ((mean, std), floor)) in coords.enumerate() {
            let m = best.iter().map(|&i| candidates[i][k]).sum::<f64>() / n;
            let v = best
                .iter()
                .map(|&i| (candidates[i][k] - m).powi(2))
                .sum::<f64>()
                / n;
            *mean = m;
            *std = v.sqrt().max(*floor);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_peak_of_a_quadratic_inside_its_bounds() {
        let target = [0.3, -1.2, 2.0];
        let mut cem = Cem::new(
            vec![0.0; 3],
            vec![1.0; 3],
            vec![-2.0, -2.0, -2.0],
            vec![2.0, 2.0, 1.5],
        );
        let mut rng = Rng::new(7);
        for _ in 0..30 {
            let c = cem.sample(24, &mut rng);
            let s: Vec<f64> = c
                .iter()
                .map(|x| {
                    -x.iter()
                        .zip(&target)
                        .map(|(a, b)| (a - b).powi(2))
                        .sum::<f64>()
                })
                .collect();
            cem.update(&c, &s, 6);
        }
        assert!((cem.mean[0] - 0.3).abs() < 0.05, "{:?}", cem.mean);
        assert!((cem.mean[1] + 1.2).abs() < 0.05, "{:?}", cem.mean);
        // The third peak lies outside the box: the search ends on its bound.
        assert!((cem.mean[2] - 1.5).abs() < 0.05, "{:?}", cem.mean);
    }

    #[test]
    fn the_first_candidate_is_the_mean_and_samples_stay_in_bounds() {
        let cem = Cem::new(vec![0.5, 0.5], vec![10.0, 10.0], vec![0.0; 2], vec![1.0; 2]);
        let c = cem.sample(50, &mut Rng::new(1));
        assert_eq!(c[0], vec![0.5, 0.5]);
        assert!(c.iter().flatten().all(|x| (0.0..=1.0).contains(x)));
        assert!(c[1..].iter().any(|x| x != &c[0]));
    }

    #[test]
    fn the_spread_keeps_a_floor() {
        let mut cem = Cem::new(vec![0.0], vec![1.0], vec![-5.0], vec![5.0]);
        let c = vec![vec![1.0]; 4];
        cem.update(&c, &[1.0, 1.0, 1.0, 1.0], 2);
        assert_eq!(cem.mean, vec![1.0]);
        assert!((cem.std[0] - 0.1).abs() < 1e-12);
    }
}

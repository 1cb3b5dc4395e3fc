//! Running observation normalisation (off in the reference; an option here).

use serde::{Deserialize, Serialize};

/// Running mean and variance per observation entry (parallel-update form), with clipping of
/// the normalised values to ±`clip`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObsNormalizer {
    /// Running mean.
    pub mean: Vec<f64>,
    /// Running (population) variance.
    pub var: Vec<f64>,
    /// Number of samples seen.
    pub count: f64,
    /// Clip of the normalised values.
    pub clip: f64,
}

impl ObsNormalizer {
    /// A normaliser for `dim` entries (identity until updated).
    pub fn new(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
            clip: 10.0,
        }
    }

    /// Checks loaded statistics: finite means, finite variances ≥ 0, a count ≥ 0 and a clip
    /// above 0 (the error names the field).
    pub fn validate(&self) -> Result<(), String> {
        if let Some(i) = self.mean.iter().position(|m| !m.is_finite()) {
            return Err(format!(
                "normalizer.mean[{i}] = {}: expected a finite number",
                self.mean[i]
            ));
        }
        if let Some(i) = self.var.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(format!(
                "normalizer.var[{i}] = {}: expected a finite variance ≥ 0",
                self.var[i]
            ));
        }
        if !(self.count.is_finite() && self.count >= 0.0) {
            return Err(format!(
                "normalizer.count = {}: expected a finite count ≥ 0",
                self.count
            ));
        }
        if !(self.clip.is_finite() && self.clip > 0.0) {
            return Err(format!(
                "normalizer.clip = {}: expected a finite bound > 0",
                self.clip
            ));
        }
        Ok(())
    }

    /// Folds a batch (rows of `dim`) into the statistics.
    pub fn update(&mut self, batch: &[f32]) {
        let dim = self.mean.len();
        let n = (batch.len() / dim) as f64;
        if n == 0.0 {
            return;
        }
        for k in 0..dim {
            let vals = batch.iter().skip(k).step_by(dim).map(|&v| v as f64);
            let bm = vals.clone().sum::<f64>() / n;
            let bv = vals.map(|v| (v - bm).powi(2)).sum::<f64>() / n;
            let delta = bm - self.mean[k];
            let total = self.count + n;
            self.mean[k] += delta * n / total;
            let m2 = self.var[k] * self.count + bv * n + delta * delta * self.count * n / total;
            self.var[k] = m2 / total;
        }
        self.count += n;
    }

    /// Normalises rows in place.
    pub fn apply(&self, batch: &mut [f32]) {
        let dim = self.mean.len();
        for row in batch.chunks_mut(dim) {
            for (k, v) in row.iter_mut().enumerate() {
                let z = (*v as f64 - self.mean[k]) / (self.var[k] + 1e-8).sqrt();
                *v = z.clamp(-self.clip, self.clip) as f32;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn running_statistics_equal_the_batch_statistics() {
        let mut n = ObsNormalizer::new(2);
        n.count = 0.0;
        n.update(&[1.0, 10.0, 3.0, 10.0]);
        n.update(&[5.0, 10.0]);
        assert!((n.mean[0] - 3.0).abs() < 1e-9);
        assert!((n.var[0] - 8.0 / 3.0).abs() < 1e-9);
        assert!(n.var[1].abs() < 1e-9);
    }
}

//! The actor-critic of the reference (`algo/ppo/module.py`): actor MLP obs→128→128→act and
//! critic MLP obs→128→128→1, LeakyReLU (slope 0.01) hidden layers, linear outputs, orthogonal
//! weights with gain √2 and zero biases, and a state-independent diagonal Gaussian whose std is
//! a learned parameter (not its log), initialised to 1.0.
//!
//! All parameters live in one flat f32 vector (layout below) so the optimiser, the checkpoints
//! and plain-Rust inference share them; training builds burn tensors from the same vector.

use crate::rng::Rng;
use serde::{Deserialize, Serialize};

/// Negative slope of the LeakyReLU (PyTorch's default).
pub const LEAKY_SLOPE: f32 = 0.01;

/// Largest parameter magnitude a loaded policy may have (trained weights are of order 1; a
/// larger one overflows the activations to infinity).
pub const MAX_PARAMETER: f32 = 1e6;

/// Shape of one dense layer inside the flat parameter vector: weight `[inputs × outputs]`
/// (row-major, y = x·W + b) at `offset`, then the bias.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LayerShape {
    /// Inputs.
    pub inputs: usize,
    /// Outputs.
    pub outputs: usize,
    /// Offset of the weight in the flat vector; the bias follows it.
    pub offset: usize,
}

impl LayerShape {
    /// Offset of the bias.
    pub fn bias_offset(&self) -> usize {
        self.offset + self.inputs * self.outputs
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.inputs * self.outputs + self.outputs
    }

    /// Whether the layer is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Where everything sits in the flat parameter vector: actor layers, critic layers, then the
/// action std.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PolicyLayout {
    /// Observation length.
    pub obs_dim: usize,
    /// Action length.
    pub act_dim: usize,
    /// Actor layers, input to output.
    pub actor: Vec<LayerShape>,
    /// Critic layers, input to output.
    pub critic: Vec<LayerShape>,
    /// Offset of the action std (`act_dim` values).
    pub std_offset: usize,
    /// Total number of parameters.
    pub len: usize,
}

impl PolicyLayout {
    /// The layout for the given sizes and hidden widths (both networks use `hidden`).
    pub fn new(obs_dim: usize, act_dim: usize, hidden: &[usize]) -> Self {
        let mut offset = 0;
        let mut mlp = |out_dim: usize| {
            let mut dims = vec![obs_dim];
            dims.extend_from_slice(hidden);
            dims.push(out_dim);
            dims.windows(2)
                .map(|w| {
                    let l = LayerShape {
                        inputs: w[0],
                        outputs: w[1],
                        offset,
                    };
                    offset += l.len();
                    l
                })
                .collect::<Vec<_>>()
        };
        let actor = mlp(act_dim);
        let critic = mlp(1);
        let std_offset = offset;
        Self {
            obs_dim,
            act_dim,
            actor,
            critic,
            std_offset,
            len: std_offset + act_dim,
        }
    }

    /// Checks that this layout is the one [`PolicyLayout::new`] builds for its own sizes (a
    /// loaded file cannot place a layer outside the vector) and that `params` fills it with
    /// finite values.
    pub fn validate(&self, params: &[f32]) -> Result<(), String> {
        let hidden: Vec<usize> = self
            .actor
            .iter()
            .take(self.actor.len().saturating_sub(1))
            .map(|l| l.outputs)
            .collect();
        let plausible = self.obs_dim <= 1 << 20
            && self.act_dim <= 1 << 16
            && hidden.len() <= 64
            && hidden.iter().all(|&w| w <= 1 << 16);
        if !plausible || *self != Self::new(self.obs_dim, self.act_dim, &hidden) {
            return Err(format!(
                "the network layout is not a consistent {}-input, {}-output actor-critic",
                self.obs_dim, self.act_dim
            ));
        }
        if params.len() != self.len {
            return Err(format!(
                "the layout needs {} parameters, the file has {}",
                self.len,
                params.len()
            ));
        }
        if let Some(i) = params.iter().position(|p| !p.is_finite()) {
            return Err(format!("parameter {i} is not finite ({})", params[i]));
        }
        if let Some(i) = params.iter().position(|p| p.abs() > MAX_PARAMETER) {
            return Err(format!(
                "parameter {i} is {}: expected within ±{MAX_PARAMETER} (a trained network's are \
                 far smaller; such a weight overflows the activations)",
                params[i]
            ));
        }
        Ok(())
    }

    /// Fresh parameters: orthogonal weights (gain √2, as the reference initialises every layer;
    /// the actor's output layer's gain `actor_output_gain`), zero biases, std `init_std`.
    pub fn init(&self, rng: &mut Rng, init_std: f32, actor_output_gain: f64) -> Vec<f32> {
        let mut p = vec![0.0f32; self.len];
        let last_actor = self.actor.len().saturating_sub(1);
        for (i, l) in self.actor.iter().chain(&self.critic).enumerate() {
            let gain = if i == last_actor {
                actor_output_gain
            } else {
                std::f64::consts::SQRT_2
            };
            // The generator draws the same numbers whatever the gain.
            let w = orthogonal(l.inputs, l.outputs, gain, rng);
            p[l.offset..l.bias_offset()].copy_from_slice(&w);
        }
        p[self.std_offset..].fill(init_std);
        p
    }
}

/// An orthogonal `[rows × cols]` matrix scaled by `gain` (rows or columns orthonormal,
/// whichever are fewer), by Gram–Schmidt on Gaussian vectors (f64).
fn orthogonal(rows: usize, cols: usize, gain: f64, rng: &mut Rng) -> Vec<f32> {
    let (n, m) = if rows <= cols {
        (rows, cols)
    } else {
        (cols, rows)
    };
    // n orthonormal vectors of length m.
    let mut basis: Vec<Vec<f64>> = Vec::with_capacity(n);
    while basis.len() < n {
        let mut v: Vec<f64> = (0..m).map(|_| rng.normal()).collect();
        for b in &basis {
            let d: f64 = v.iter().zip(b).map(|(x, y)| x * y).sum();
            v.iter_mut().zip(b).for_each(|(x, y)| *x -= d * y);
        }
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm > 1e-6 {
            basis.push(v.into_iter().map(|x| x / norm).collect());
        }
    }
    let mut out = vec![0.0f32; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            let v = if rows <= cols {
                basis[r][c]
            } else {
                basis[c][r]
            };
            out[r * cols + c] = (gain * v) as f32;
        }
    }
    out
}

/// y = x·W + b for a batch (`x`: batch × inputs), then LeakyReLU unless `last`.
fn dense(params: &[f32], l: &LayerShape, x: &[f32], batch: usize, last: bool) -> Vec<f32> {
    let w = &params[l.offset..l.bias_offset()];
    let b = &params[l.bias_offset()..l.bias_offset() + l.outputs];
    let mut y = vec![0.0f32; batch * l.outputs];
    for i in 0..batch {
        let row = &mut y[i * l.outputs..(i + 1) * l.outputs];
        row.copy_from_slice(b);
        for (k, &xk) in x[i * l.inputs..(i + 1) * l.inputs].iter().enumerate() {
            if xk != 0.0 {
                let wk = &w[k * l.outputs..(k + 1) * l.outputs];
                row.iter_mut().zip(wk).for_each(|(r, &wv)| *r += xk * wv);
            }
        }
        if !last {
            row.iter_mut().for_each(|v| {
                if *v < 0.0 {
                    *v *= LEAKY_SLOPE
                }
            });
        }
    }
    y
}

/// Forward pass of an MLP (plain Rust) on a batch.
pub fn mlp_forward(params: &[f32], layers: &[LayerShape], x: &[f32], batch: usize) -> Vec<f32> {
    let mut h = x.to_vec();
    for (i, l) in layers.iter().enumerate() {
        h = dense(params, l, &h, batch, i + 1 == layers.len());
    }
    h
}

/// Actor means (batch × act_dim) and critic values (batch) of a batch of observations.
pub fn evaluate(
    params: &[f32],
    layout: &PolicyLayout,
    obs: &[f32],
    batch: usize,
) -> (Vec<f32>, Vec<f32>) {
    (
        mlp_forward(params, &layout.actor, obs, batch),
        mlp_forward(params, &layout.critic, obs, batch),
    )
}

/// The action std (act_dim values).
pub fn action_std<'a>(params: &'a [f32], layout: &PolicyLayout) -> &'a [f32] {
    &params[layout.std_offset..layout.std_offset + layout.act_dim]
}

/// log N(a; μ, σ) of a diagonal Gaussian, summed over dimensions.
pub fn gaussian_log_prob(action: &[f32], mean: &[f32], std: &[f32]) -> f32 {
    let mut lp = 0.0f64;
    for ((a, m), s) in action.iter().zip(mean).zip(std) {
        let z = (*a as f64 - *m as f64) / *s as f64;
        lp += -0.5 * z * z - (*s as f64).ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
    }
    lp as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orthogonal_columns_are_orthonormal_times_gain() {
        let mut rng = Rng::new(3);
        let w = orthogonal(279, 128, 2f64.sqrt(), &mut rng);
        for a in 0..128 {
            for b in 0..128 {
                let d: f64 = (0..279)
                    .map(|r| w[r * 128 + a] as f64 * w[r * 128 + b] as f64)
                    .sum();
                let want = if a == b { 2.0 } else { 0.0 };
                assert!((d - want).abs() < 1e-4, "{a} {b} {d}");
            }
        }
    }

    #[test]
    fn log_prob_matches_the_closed_form() {
        // One dimension: a = 1, μ = 0, σ = 2 → −0.5·0.25 − ln 2 − 0.5 ln 2π.
        let lp = gaussian_log_prob(&[1.0], &[0.0], &[2.0]);
        let want = -0.125 - 2f64.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
        assert!((lp as f64 - want).abs() < 1e-6);
    }
}

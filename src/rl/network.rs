//! The actor and critic MLPs as burn autodiff tensors over the flat parameter vector of
//! [`crate::rl::policy`]: the forward pass the losses differentiate, and the gradients back as a
//! flat vector. The plain-Rust forward used for acting is [`crate::rl::policy::evaluate`].

use crate::rl::optimizer::LearnerState;
use crate::rl::policy::{LayerShape, PolicyLayout};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};

/// LeakyReLU written as s·x + (1 − s)·relu(x): burn's own LeakyRelu backward takes a slow path
/// (measured in the design notes: 2.5 s against 1.7 s per reference-size update).
fn leaky_relu(x: Tensor<2>) -> Tensor<2> {
    let s = crate::rl::policy::LEAKY_SLOPE;
    x.clone().mul_scalar(s) + relu(x).mul_scalar(1.0 - s)
}

/// The MLP of `layers` (LeakyReLU between them, none after the last) on a batch `x`.
pub(crate) fn mlp(x: Tensor<2>, layers: &[(Tensor<2>, Tensor<1>)]) -> Tensor<2> {
    let mut h = x;
    for (i, (w, b)) in layers.iter().enumerate() {
        h = h.matmul(w.clone()) + b.clone().unsqueeze::<2>();
        if i + 1 < layers.len() {
            h = leaky_relu(h);
        }
    }
    h
}

/// The learner's networks as autodiff leaves: actor and critic layers (weight, bias) and σ.
pub(crate) struct NetworkLeaves {
    /// Actor layers.
    pub actor: Vec<(Tensor<2>, Tensor<1>)>,
    /// Critic layers.
    pub critic: Vec<(Tensor<2>, Tensor<1>)>,
    /// Action σ.
    pub std: Tensor<1>,
}

impl NetworkLeaves {
    /// The learner's parameters as tensors that record gradients, on `device`.
    pub fn new(learner: &LearnerState, device: &Device) -> Self {
        let l = &learner.layout;
        let p = &learner.params;
        let leaf = |ls: &LayerShape| {
            let w = Tensor::<2>::from_data(
                TensorData::new(
                    p[ls.offset..ls.bias_offset()].to_vec(),
                    [ls.inputs, ls.outputs],
                ),
                device,
            )
            .require_grad();
            let b = Tensor::<1>::from_data(
                TensorData::new(
                    p[ls.bias_offset()..ls.bias_offset() + ls.outputs].to_vec(),
                    [ls.outputs],
                ),
                device,
            )
            .require_grad();
            (w, b)
        };
        let std = Tensor::<1>::from_data(
            TensorData::new(
                p[l.std_offset..l.std_offset + l.act_dim].to_vec(),
                [l.act_dim],
            ),
            device,
        )
        .require_grad();
        Self {
            actor: l.actor.iter().map(leaf).collect(),
            critic: l.critic.iter().map(leaf).collect(),
            std,
        }
    }

    /// The gradients of `grads` on these leaves as one flat vector in the layout's order
    /// (zero where a leaf got none).
    pub fn flat_gradients(
        &self,
        layout: &PolicyLayout,
        grads: &burn::tensor::Gradients,
    ) -> Vec<f32> {
        let mut flat = vec![0.0f32; layout.len];
        let mut put = |offset: usize, g: Option<Vec<f32>>| {
            if let Some(g) = g {
                flat[offset..offset + g.len()].copy_from_slice(&g);
            }
        };
        let data1 =
            |t: Option<Tensor<1>>| t.map(|t| t.into_data().try_to_vec::<f32>().expect("f32"));
        let data2 =
            |t: Option<Tensor<2>>| t.map(|t| t.into_data().try_to_vec::<f32>().expect("f32"));
        for (ls, (w, b)) in layout
            .actor
            .iter()
            .zip(&self.actor)
            .chain(layout.critic.iter().zip(&self.critic))
        {
            put(ls.offset, data2(w.grad(grads)));
            put(ls.bias_offset(), data1(b.grad(grads)));
        }
        put(layout.std_offset, data1(self.std.grad(grads)));
        flat
    }
}

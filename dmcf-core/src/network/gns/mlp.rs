//! The multilayer perceptron of every GNS block (Sanchez-Gonzalez et al. 2020, §2.1): `hidden`
//! ReLU layers of width `width`, a linear output layer, and a LayerNorm on the output for every
//! block but the decoder.

use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::relu;

/// Shape of an [`Mlp`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MlpConfig {
    /// Input features.
    pub input: usize,
    /// Width of each hidden layer.
    pub width: usize,
    /// Number of hidden layers (GNS: 2).
    pub hidden: usize,
    /// Output features.
    pub output: usize,
    /// A LayerNorm on the output (GNS: every MLP but the decoder's).
    pub layer_norm: bool,
}

impl MlpConfig {
    /// A randomly initialised MLP (Burn's default initialisation of `Linear`).
    pub fn init(&self, device: &Device) -> Mlp {
        let mut layers = Vec::with_capacity(self.hidden + 1);
        let mut cin = self.input;
        for _ in 0..self.hidden {
            layers.push(LinearConfig::new(cin, self.width).init(device));
            cin = self.width;
        }
        layers.push(LinearConfig::new(cin, self.output).init(device));
        let norm = self.layer_norm.then(|| LayerNormConfig::new(self.output).init(device));
        Mlp { layers, norm }
    }

    /// Parameters of the MLP: weights and biases of every layer, and the LayerNorm's scale and
    /// offset.
    pub fn num_params(&self) -> usize {
        let mut n = 0;
        let mut cin = self.input;
        for _ in 0..self.hidden {
            n += (cin + 1) * self.width;
            cin = self.width;
        }
        n += (cin + 1) * self.output;
        n + if self.layer_norm { 2 * self.output } else { 0 }
    }
}

/// `x → LayerNorm(W_L relu(… relu(W_1 x + b_1) …) + b_L)`.
#[derive(Module, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    pub norm: Option<LayerNorm>,
}

impl Mlp {
    /// `[R, input] → [R, output]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        self.after_first(self.layers[0].forward(x))
    }

    /// The rest of the MLP from the first layer's output (before its activation).
    fn after_first(&self, first: Tensor<2>) -> Tensor<2> {
        let mut x = first;
        for layer in &self.layers[1..] {
            x = layer.forward(relu(x));
        }
        match &self.norm {
            Some(n) => n.forward(x),
            None => x,
        }
    }

    /// `[R, a] ‖ [R, b] ‖ … → [R, output]` without building the concatenation: the first layer's
    /// weight is split by rows, one product per part. `parts` are `(features, rows)`: a part
    /// with `rows` is gathered after its product (a product per node instead of one per edge).
    pub fn forward_parts(&self, parts: Vec<(Tensor<2>, Option<Tensor<1, Int>>)>) -> Tensor<2> {
        let first = &self.layers[0];
        let w = first.weight.val();
        let mut at = 0;
        let mut sum: Option<Tensor<2>> = None;
        for (x, rows) in parts {
            let [_, c] = x.dims();
            let y = x.matmul(w.clone().slice([at..at + c]));
            at += c;
            let y = match rows {
                Some(r) => y.select(0, r),
                None => y,
            };
            sum = Some(match sum {
                Some(s) => s + y,
                None => y,
            });
        }
        assert_eq!(at, w.dims()[0], "the parts make up the first layer's input");
        let mut x = sum.expect("at least one part");
        if let Some(b) = &first.bias {
            x = x + b.val().unsqueeze::<2>();
        }
        self.after_first(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::Module;

    #[allow(deprecated)]
    fn dev() -> Device {
        Device::ndarray()
    }

    #[test]
    fn parameter_count_is_the_formula() {
        for (hidden, norm) in [(2, true), (2, false), (0, true), (3, false)] {
            let cfg = MlpConfig { input: 7, width: 16, hidden, output: 5, layer_norm: norm };
            assert_eq!(cfg.init(&dev()).num_params(), cfg.num_params(), "{cfg:?}");
        }
    }

    /// The split first layer (with gathered parts) is the MLP of the gathered concatenation.
    #[test]
    fn parts_are_the_concatenation() {
        let d = dev();
        d.seed(1);
        let mlp = MlpConfig { input: 3 + 2 + 2, width: 8, hidden: 2, output: 4, layer_norm: true }.init(&d);
        let a = Tensor::<2>::random([6, 3], burn::tensor::Distribution::Default, &d);
        let nodes = Tensor::<2>::random([4, 2], burn::tensor::Distribution::Default, &d);
        let s = Tensor::<1, Int>::from_ints([0, 1, 3, 3, 2, 0], &d);
        let r = Tensor::<1, Int>::from_ints([1, 0, 0, 2, 3, 3], &d);
        let whole = mlp.forward(Tensor::cat(
            vec![a.clone(), nodes.clone().select(0, s.clone()), nodes.clone().select(0, r.clone())],
            1,
        ));
        let parts = mlp.forward_parts(vec![(a, None), (nodes.clone(), Some(s)), (nodes, Some(r))]);
        let diff: f32 = (whole - parts).abs().max().into_scalar();
        assert!(diff < 1e-5, "{diff}");
    }
}

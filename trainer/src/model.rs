//! The networks: a policy MLP (features → 6 logits) and a separate value MLP (features →
//! 1), no dropout, ReLU between layers. Both exist in two forms:
//!
//! - [`Mlp`], a burn module on the flex CPU backend, trained with autodiff (batched, dense
//!   input rows);
//! - [`DenseMlp`], the same weights as plain `Vec<f32>`, run by the rollout workers one row
//!   at a time. A feature row is mostly zeros (about 200 of its 1631 or 2429 values are
//!   not), so
//!   the first layer sums only the weight rows of the non-zero inputs ([`SparseRow`]); this
//!   makes inference cheap enough to run inside every game thread without batching.
//!
//! Weights are stored `[d_in, d_out]` row-major, burn's `Linear` layout (ONNX `Gemm`
//! without `transB`).

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};

/// Actions a policy scores (Stop, Up, Down, Left, Right, Bomb).
pub const NUM_ACTIONS: usize = 6;

/// An MLP as a burn module: hidden layers with ReLU, then a linear head.
#[derive(Module, Debug)]
pub struct Mlp {
    pub hidden: Vec<Linear>,
    pub head: Linear,
}

impl Mlp {
    /// A new MLP `inputs → hidden... → outputs` with burn's default initialization (seed
    /// the device first for reproducible weights).
    pub fn new(inputs: usize, hidden: &[usize], outputs: usize, device: &Device) -> Mlp {
        let mut layers = Vec::with_capacity(hidden.len());
        let mut width = inputs;
        for &h in hidden {
            layers.push(LinearConfig::new(width, h).init(device));
            width = h;
        }
        Mlp {
            hidden: layers,
            head: LinearConfig::new(width, outputs).init(device),
        }
    }

    /// The outputs for a batch `[n, inputs]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let mut x = x;
        for layer in &self.hidden {
            x = relu(layer.forward(x));
        }
        self.head.forward(x)
    }

    /// The weights as plain vectors.
    pub fn to_dense(&self) -> DenseMlp {
        let layer = |l: &Linear| {
            let w = l.weight.val();
            let [d_in, d_out] = w.dims();
            let weight = tensor_vec(w);
            let bias = match &l.bias {
                Some(b) => tensor_vec(b.val()),
                None => vec![0.0; d_out],
            };
            Dense {
                d_in,
                d_out,
                weight,
                bias,
            }
        };
        let mut layers: Vec<Dense> = self.hidden.iter().map(layer).collect();
        layers.push(layer(&self.head));
        DenseMlp { layers }
    }

    /// Widths `[inputs, hidden..., outputs]`.
    pub fn widths(&self) -> Vec<usize> {
        let mut out: Vec<usize> = self.hidden.iter().map(|l| l.weight.dims()[0]).collect();
        out.push(self.head.weight.dims()[0]);
        out.push(self.head.weight.dims()[1]);
        out
    }
}

/// The values of a tensor as a flat `Vec<f32>`.
pub fn tensor_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    let data = t.into_data();
    match data.as_slice::<f32>() {
        Ok(s) => s.to_vec(),
        Err(_) => data
            .convert::<f32>()
            .as_slice::<f32>()
            .expect("converted to f32")
            .to_vec(),
    }
}

/// A batch `[n, features]` tensor from back-to-back rows of `features` values.
pub fn rows_tensor(rows: Vec<f32>, features: usize, device: &Device) -> Tensor<2> {
    let n = rows.len() / features;
    Tensor::from_data(TensorData::new(rows, [n, features]), device)
}

/// One dense layer `y = x W + b`, `W` row-major `[d_in, d_out]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Dense {
    pub d_in: usize,
    pub d_out: usize,
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

/// An MLP's weights in plain vectors: every layer but the last is followed by ReLU.
#[derive(Clone, Debug, PartialEq)]
pub struct DenseMlp {
    pub layers: Vec<Dense>,
}

/// The non-zero values of one feature row.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SparseRow {
    pub index: Vec<u16>,
    pub value: Vec<f32>,
}

impl SparseRow {
    /// Refills this row from a dense one (reusing its storage).
    pub fn set(&mut self, dense: &[f32]) {
        self.index.clear();
        self.value.clear();
        for (i, &v) in dense.iter().enumerate() {
            if v != 0.0 {
                self.index.push(i as u16);
                self.value.push(v);
            }
        }
    }
}

/// Scratch space for [`DenseMlp::forward`], so that inference allocates nothing.
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    a: Vec<f32>,
    b: Vec<f32>,
}

impl DenseMlp {
    /// Input width.
    pub fn inputs(&self) -> usize {
        self.layers.first().map_or(0, |l| l.d_in)
    }

    /// Output width.
    pub fn outputs(&self) -> usize {
        self.layers.last().map_or(0, |l| l.d_out)
    }

    /// Checks that consecutive layers fit and weight counts match.
    pub fn validate(&self) -> Result<(), String> {
        if self.layers.is_empty() {
            return Err("an MLP needs at least one layer".into());
        }
        for (i, l) in self.layers.iter().enumerate() {
            if l.weight.len() != l.d_in * l.d_out || l.bias.len() != l.d_out {
                return Err(format!(
                    "layer {i}: weights do not match [{}, {}]",
                    l.d_in, l.d_out
                ));
            }
            if i > 0 && self.layers[i - 1].d_out != l.d_in {
                return Err(format!(
                    "layer {i} takes {} inputs, the layer before gives {}",
                    l.d_in,
                    self.layers[i - 1].d_out
                ));
            }
        }
        Ok(())
    }

    /// Checks that every weight and bias is finite, naming the first that is not. The
    /// sparse [`DenseMlp::forward`] skips zero inputs, so a NaN weight of an input that is
    /// zero on the sample rows of a load check would stay hidden until a game sets that
    /// input, where tract's dense inference gives NaN at once: a file with one is refused
    /// up front.
    pub fn check_finite(&self) -> Result<(), String> {
        for (i, l) in self.layers.iter().enumerate() {
            for (what, values) in [("weight", &l.weight), ("bias", &l.bias)] {
                if let Some(j) = values.iter().position(|v| !v.is_finite()) {
                    return Err(format!("layer {i} {what} {j} is {}", values[j]));
                }
            }
        }
        Ok(())
    }

    /// The outputs for one sparse row, written into `out` (`outputs()` values).
    pub fn forward(&self, row: &SparseRow, scratch: &mut Scratch, out: &mut [f32]) {
        let Scratch { a, b } = scratch;
        let first = &self.layers[0];
        a.clear();
        a.extend_from_slice(&first.bias);
        for (&i, &v) in row.index.iter().zip(&row.value) {
            let w = &first.weight[i as usize * first.d_out..(i as usize + 1) * first.d_out];
            axpy(v, w, a);
        }
        for layer in &self.layers[1..] {
            for x in a.iter_mut() {
                *x = x.max(0.0);
            }
            b.clear();
            b.extend_from_slice(&layer.bias);
            for (i, &h) in a.iter().enumerate() {
                if h != 0.0 {
                    axpy(h, &layer.weight[i * layer.d_out..(i + 1) * layer.d_out], b);
                }
            }
            std::mem::swap(a, b);
        }
        out.copy_from_slice(&a[..out.len()]);
    }

    /// The outputs for one dense row (a convenience for tests and tools).
    pub fn forward_dense(&self, row: &[f32]) -> Vec<f32> {
        let mut sparse = SparseRow::default();
        sparse.set(row);
        let mut out = vec![0.0; self.outputs()];
        self.forward(&sparse, &mut Scratch::default(), &mut out);
        out
    }
}

#[inline]
fn axpy(a: f32, x: &[f32], y: &mut [f32]) {
    for (y, &x) in y.iter_mut().zip(x) {
        *y += a * x;
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use features::Layout;
    use rand::{Rng, SeedableRng};
    use rules::{Action, Config, Game, ALL_ACTIONS};

    /// Feature rows (in `layout`) from a random Team game.
    pub(crate) fn game_rows(layout: Layout, seed: u64, max: usize) -> Vec<f32> {
        let game = Game::new(Config::team()).unwrap();
        let mut state = game.new_initial_state(seed);
        let mut rng = rand::rngs::SmallRng::seed_from_u64(seed);
        let mut rows = Vec::new();
        let mut buf = vec![0.0; layout.row_len()];
        while rows.len() < max * layout.row_len() {
            for seat in 0..4 {
                if state.agents[seat].alive {
                    layout.featurize(&state.observation(seat), &mut buf);
                    rows.extend_from_slice(&buf);
                }
            }
            let mut actions = [Action::Stop; 4];
            for a in actions.iter_mut() {
                *a = ALL_ACTIONS[rng.random_range(0..6)];
            }
            if state.step(&actions).done {
                state = game.new_initial_state(rng.random());
            }
        }
        rows.truncate(max * layout.row_len());
        rows
    }

    #[test]
    fn sparse_inference_matches_burn() {
        let f = Layout::Egocentric.row_len();
        let device = Device::flex();
        device.seed(3);
        let mlp = Mlp::new(f, &[64, 32], NUM_ACTIONS, &device);
        assert_eq!(mlp.widths(), vec![f, 64, 32, NUM_ACTIONS]);
        let dense = mlp.to_dense();
        dense.validate().unwrap();
        let n = 40;
        let rows = game_rows(Layout::Egocentric, 5, n);
        let burn_out = tensor_vec(mlp.forward(rows_tensor(rows.clone(), f, &device)));
        for r in 0..n {
            let ours = dense.forward_dense(&rows[r * f..(r + 1) * f]);
            for (a, b) in ours
                .iter()
                .zip(&burn_out[r * NUM_ACTIONS..(r + 1) * NUM_ACTIONS])
            {
                assert!((a - b).abs() < 1e-5, "row {r}: {a} vs {b}");
            }
        }
    }
}

//! The networks: a policy MLP (features → 6 logits) and a separate value MLP (features →
//! 1), no dropout, ReLU between layers, as [`DenseMlp`]: plain `Vec<f32>` weights that the
//! trainer's own arithmetic trains (`nn`) and the rollout workers run one row at a time. A
//! feature row is mostly zeros (about 200 of its 1,659 values are not), so the first layer
//! sums only the weight rows of the non-zero inputs ([`SparseRow`]); this makes inference
//! cheap enough to run inside every game thread without batching.
//!
//! Weights are stored `[d_in, d_out]` row-major (ONNX `Gemm` without `transB`).

/// Actions a policy scores (Stop, Up, Down, Left, Right, Bomb).
pub const NUM_ACTIONS: usize = 6;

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
        // Most of a row is zero: runs of eight zeros are passed over in one comparison.
        for (k, chunk) in dense.chunks(8).enumerate() {
            if chunk.iter().all(|&v| v == 0.0) {
                continue;
            }
            for (j, &v) in chunk.iter().enumerate() {
                if v != 0.0 {
                    self.index.push((k * 8 + j) as u16);
                    self.value.push(v);
                }
            }
        }
    }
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

    /// The same network reading `inputs` values (at least [`DenseMlp::inputs`]): the
    /// values after its own have zero weights, so it computes what it computed.
    pub fn with_inputs(mut self, inputs: usize) -> DenseMlp {
        if let Some(first) = self.layers.first_mut() {
            if inputs > first.d_in {
                first.weight.resize(inputs * first.d_out, 0.0);
                first.d_in = inputs;
            }
        }
        self
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use features::Layout;
    use rand::{Rng, SeedableRng};
    use rules::{Action, Config, Game, ALL_ACTIONS};

    /// A network of `widths` with weights drawn from `seed`.
    pub(crate) fn random_net(widths: &[usize], seed: u64) -> DenseMlp {
        DenseMlp::init(widths, &mut rand::rngs::SmallRng::seed_from_u64(seed))
    }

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
}

//! The networks: a policy MLP (features → 6 logits) and a separate value MLP (features →
//! 1), no dropout, ReLU between layers, as [`DenseMlp`]: plain `Vec<f32>` weights that the
//! trainer's own arithmetic trains (`nn`) and the rollout workers run one row at a time. A
//! feature row is mostly zeros (an egocentric row of 1,644 values has one to two hundred
//! that are not, nearly half of them `on_board`, which the trainer's networks fold away:
//! [`folded_inputs`]), so the first layer sums only the weight rows of the non-zero inputs
//! ([`SparseRow`]); this makes inference cheap enough to run inside every game thread
//! without batching.
//!
//! Weights are stored `[d_in, d_out]` row-major (ONNX `Gemm` without `transB`).

use features::Layout;
use std::ops::Range;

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
        self.set_except(dense, 0..0);
    }

    /// [`SparseRow::set`], leaving out the values of `unread` (the inputs whose weights a
    /// network has folded elsewhere: [`folded_inputs`]).
    pub fn set_except(&mut self, dense: &[f32], unread: Range<usize>) {
        self.index.clear();
        self.value.clear();
        for_each_read(dense, unread, |i, v| {
            self.index.push(i as u16);
            self.value.push(v);
        });
    }
}

/// Calls `visit(i, v)` for each non-zero value `v` of `dense` at input `i`, in order, but
/// for the inputs of `unread`: how every trainer row is made from a dense one.
pub fn for_each_read(dense: &[f32], unread: Range<usize>, mut visit: impl FnMut(usize, f32)) {
    let end = unread.end.min(dense.len());
    let start = unread.start.min(end);
    policy::sparse::for_each_nonzero(&dense[..start], 0, &mut visit);
    policy::sparse::for_each_nonzero(&dense[end..], end, visit);
}

/// The inputs of `layout` that the trainer's networks never read: the `on_board` plane,
/// which on every cell is the sum of the cell planes ([`features::CELL_PLANES`]), so its
/// first-layer weights fold into theirs ([`DenseMlp::fold_on_board`]) and the function is
/// the same. Rows leave them out: nearly half the non-zero values of an egocentric row, so
/// that much less first-layer work in the rollouts and the update. Exported files keep
/// the layout's contract: their `on_board` weights are 0.
pub fn folded_inputs(layout: Layout) -> Range<usize> {
    layout.plane_inputs(features::ON_BOARD_PLANE)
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

    /// Moves the first layer's `on_board` weights into those of the cell planes at the same
    /// cell and zeroes them: the same function on every row `layout` writes (on each cell
    /// `on_board` is the sum of the cell planes), which then need not carry the plane
    /// ([`folded_inputs`]). A network that has been folded stays so in training, as rows
    /// without the plane give its weights no gradient.
    pub fn fold_on_board(&mut self, layout: Layout) {
        let Some(first) = self.layers.first_mut() else {
            return;
        };
        features::fold_on_board(layout, &mut first.weight, first.d_out);
    }

    /// Whether any first-layer weight of the `on_board` plane is not 0 (the network reads
    /// the plane: it has not been [folded](DenseMlp::fold_on_board)).
    pub fn reads_on_board(&self, layout: Layout) -> bool {
        self.layers.first().is_some_and(|first| {
            let r = folded_inputs(layout);
            first.weight[r.start * first.d_out..r.end * first.d_out]
                .iter()
                .any(|&w| w != 0.0)
        })
    }

    /// Sets the first-layer weights of `inputs` to 0.
    pub fn clear_inputs(&mut self, inputs: Range<usize>) {
        if let Some(first) = self.layers.first_mut() {
            first.weight[inputs.start * first.d_out..inputs.end * first.d_out].fill(0.0);
        }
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

    #[test]
    fn a_folded_network_computes_the_same_without_reading_on_board() {
        let layout = Layout::EgocentricMemoryBombers;
        let net = random_net(&[layout.row_len(), 24, 16, NUM_ACTIONS], 3);
        let folded = {
            let mut f = net.clone();
            f.fold_on_board(layout);
            f
        };
        assert!(net.reads_on_board(layout));
        assert!(!folded.reads_on_board(layout));
        let f = layout.row_len();
        let rows = game_rows(layout, 5, 60);
        let (mut full, mut short) = (SparseRow::default(), SparseRow::default());
        let mut scratch = crate::nn::Scratch::default();
        let (mut left_out, mut kept) = (0, 0);
        for row in rows.chunks_exact(f) {
            full.set(row);
            short.set_except(row, folded_inputs(layout));
            left_out += full.index.len() - short.index.len();
            kept += short.index.len();
            let mut want = [0.0; NUM_ACTIONS];
            net.forward(&full.index, &full.value, &mut scratch, &mut want);
            let mut got = [0.0; NUM_ACTIONS];
            folded.forward(&short.index, &short.value, &mut scratch, &mut got);
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() < 1e-4 * (1.0 + w.abs()), "{got:?} {want:?}");
            }
            // On the full row the folded network reads zeros: the same bits.
            let mut again = [0.0; NUM_ACTIONS];
            folded.forward(&full.index, &full.value, &mut scratch, &mut again);
            assert_eq!(again, got);
        }
        // The plane was a large part of each row.
        assert!(left_out * 3 > kept, "left out {left_out}, kept {kept}");
        // Folding is the identity on a folded network.
        let mut twice = folded.clone();
        twice.fold_on_board(layout);
        assert_eq!(twice, folded);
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

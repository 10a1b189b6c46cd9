//! Small ONNX policies for tests and benchmarks: MLPs with weights drawn from a seed,
//! written by the trainer's own exporter (`trainer::onnx`, the one checkpoints use), and the
//! same networks computed here independently in f64 so that tests can check what the
//! server answers.
//!
//! The files follow `docs/model.md`: input `obs` of shape `[N, inputs]` float32 with a
//! symbolic batch dimension `N`, output `logits` `[N, 6]`, optional `value` `[N, 1]` (a
//! second MLP from `obs`, as the trainer's value network).

use features::Layout;
use rand::{Rng, SeedableRng};
use std::path::Path;
use trainer::model::{Dense, DenseMlp};

/// Actions a policy scores.
pub const NUM_ACTIONS: usize = 6;

/// A policy MLP (hidden layers with ReLU, then `logits`) and an optional value MLP of the
/// same hidden widths.
#[derive(Clone, Debug)]
pub struct Mlp {
    pub policy: DenseMlp,
    pub value: Option<DenseMlp>,
    /// The file asks for SmartSimple's action filter (`policy::ACTION_FILTER_KEY`).
    pub action_filter: bool,
    /// The feature layout the file names (`features::LAYOUT_KEY`).
    pub layout: Layout,
}

fn random_layer(d_in: usize, d_out: usize, rng: &mut impl Rng) -> Dense {
    // He-style uniform initialisation keeps activations and logits of order one.
    let a = (6.0 / d_in as f64).sqrt() as f32;
    Dense {
        d_in,
        d_out,
        weight: (0..d_in * d_out).map(|_| rng.random_range(-a..a)).collect(),
        bias: (0..d_out).map(|_| rng.random_range(-0.1..0.1)).collect(),
    }
}

fn random_mlp(inputs: usize, hidden: &[usize], outputs: usize, rng: &mut impl Rng) -> DenseMlp {
    let mut widths = vec![inputs];
    widths.extend_from_slice(hidden);
    widths.push(outputs);
    DenseMlp {
        layers: widths
            .windows(2)
            .map(|w| random_layer(w[0], w[1], rng))
            .collect(),
    }
}

/// The outputs of `mlp` for one row in f64 sums, independent of any ONNX runtime.
fn compute(mlp: &DenseMlp, row: &[f32]) -> Vec<f64> {
    assert_eq!(row.len(), mlp.inputs(), "a row has {} values", mlp.inputs());
    let mut x: Vec<f64> = row.iter().map(|&v| v as f64).collect();
    for (i, l) in mlp.layers.iter().enumerate() {
        if i > 0 {
            x.iter_mut().for_each(|v| *v = v.max(0.0));
        }
        // Weights are row-major [d_in, d_out].
        x = (0..l.d_out)
            .map(|o| {
                l.bias[o] as f64
                    + x.iter()
                        .enumerate()
                        .map(|(i, &v)| l.weight[i * l.d_out + o] as f64 * v)
                        .sum::<f64>()
            })
            .collect();
    }
    x
}

impl Mlp {
    /// Random weights from `seed`: `inputs` → each of `hidden` → 6 logits (and a value
    /// network `inputs` → `hidden` → 1). The file names the layout whose rows are `inputs`
    /// long (the board layout when none is).
    pub fn random(inputs: usize, hidden: &[usize], with_value: bool, seed: u64) -> Mlp {
        let mut rng = rand::rngs::SmallRng::seed_from_u64(seed);
        let policy = random_mlp(inputs, hidden, NUM_ACTIONS, &mut rng);
        let value = with_value.then(|| random_mlp(inputs, hidden, 1, &mut rng));
        let layout = Layout::ALL
            .into_iter()
            .find(|l| l.row_len() == inputs)
            .unwrap_or(Layout::Board);
        Mlp {
            policy,
            value,
            action_filter: false,
            layout,
        }
    }

    /// A linear policy in the `egocentric_memory` layout that plays Up while it remembers
    /// the first enemy of its observation (alive and seen this game) and Stop otherwise:
    /// its answers show whether a server kept the memory.
    pub fn remembering_the_first_enemy() -> Mlp {
        let layout = Layout::EgocentricMemory;
        let mut mlp = Mlp::random(layout.row_len(), &[], false, 3);
        let seen = Layout::Egocentric.row_len(); // slot 0's `enemy_seen`
        let l = mlp.logits_layer();
        l.weight.iter_mut().for_each(|w| *w = 0.0);
        l.bias = vec![1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        l.weight[seen * l.d_out + 1] = 2.0;
        mlp
    }

    /// The same networks with every weight of the policy NaN: a file whose logits are
    /// NaN, which every loader must refuse.
    pub fn with_nan_weights(&self) -> Mlp {
        let mut broken = self.clone();
        for l in &mut broken.policy.layers {
            l.weight.iter_mut().for_each(|w| *w = f32::NAN);
        }
        broken
    }

    /// The last (logits) layer, to set weights by hand.
    pub fn logits_layer(&mut self) -> &mut Dense {
        self.policy.layers.last_mut().expect("an MLP has layers")
    }

    /// Weights and biases of the policy network.
    pub fn policy_parameters(&self) -> usize {
        self.policy
            .layers
            .iter()
            .map(|l| l.weight.len() + l.bias.len())
            .sum()
    }

    /// The logits of one row.
    pub fn compute_logits(&self, row: &[f32]) -> [f64; NUM_ACTIONS] {
        let mut l = [0.0; NUM_ACTIONS];
        l.copy_from_slice(&compute(&self.policy, row));
        l
    }

    /// The value of one row, when the model has a value network.
    pub fn compute_value(&self, row: &[f32]) -> Option<f64> {
        self.value.as_ref().map(|v| compute(v, row)[0])
    }

    fn meta(&self) -> trainer::onnx::Meta {
        trainer::onnx::Meta {
            layout: self.layout,
            action_filter: self.action_filter,
        }
    }

    /// The encoded ONNX file.
    pub fn to_bytes(&self) -> Vec<u8> {
        trainer::onnx::export_bytes(&self.policy, self.value.as_ref(), self.meta())
    }

    /// The same function as a graph that only tract evaluates: its first `Relu` is
    /// applied twice, which `policy::sparse` does not take. For what tract-evaluated
    /// files do (the server batches only those).
    pub fn to_tract_bytes(&self) -> Vec<u8> {
        let mut model = trainer::onnx::export(&self.policy, self.value.as_ref(), self.meta());
        let graph = model.graph.as_mut().expect("an exported model has a graph");
        let at = graph
            .node
            .iter()
            .position(|n| n.op_type == "Relu")
            .expect("an MLP with a hidden layer");
        let mut again = graph.node[at].clone();
        let once = again.output[0].clone();
        let twice = format!("{once}_again");
        again.name = format!("{}_again", again.name);
        again.input = vec![once.clone()];
        again.output = vec![twice.clone()];
        for input in graph.node[at + 1..]
            .iter_mut()
            .flat_map(|n| n.input.iter_mut())
        {
            if *input == once {
                *input = twice.clone();
            }
        }
        graph.node.insert(at + 1, again);
        prost::Message::encode_to_vec(&model)
    }

    /// Writes the ONNX file to `path`, creating its directory.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        write_creating_dir(path, &self.to_bytes())
    }

    /// Writes [`Mlp::to_tract_bytes`] to `path`, creating its directory.
    pub fn write_tract(&self, path: &Path) -> std::io::Result<()> {
        write_creating_dir(path, &self.to_tract_bytes())
    }
}

fn write_creating_dir(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(path, bytes)
}

/// The index of the largest value (the first of equals), as a greedy policy picks.
pub fn argmax(values: &[f64]) -> usize {
    let mut best = 0;
    for (i, &v) in values.iter().enumerate() {
        if v > values[best] {
            best = i;
        }
    }
    best
}

/// The gap between the largest and the second largest value: argmax is only meaningful to
/// compare across runtimes when this is above their rounding differences.
pub fn margin(values: &[f64]) -> f64 {
    let best = argmax(values);
    values
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != best)
        .map(|(_, &v)| values[best] - v)
        .fold(f64::INFINITY, f64::min)
}

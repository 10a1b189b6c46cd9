//! A small ONNX policy made by our own code, for tests and benchmarks: an MLP (`Gemm` +
//! `Relu` layers, then a `Gemm` to `logits` and optionally one to `value`) written as a
//! `tract_onnx::pb::ModelProto` with prost, weights drawn from a seed, and the same network
//! computed in plain Rust so that tests can check what the server answers.
//!
//! The model follows `docs/model.md`: input `obs` of shape `[N, inputs]` float32 with a
//! symbolic batch dimension `N`, output `logits` `[N, 6]`, optional `value` `[N, 1]`.
//!
//! This file uses nothing of the `integration` crate, so other crates can include it by path
//! (`tests/examples/act_load.rs` does).

use prost::Message;
use rand::{Rng, SeedableRng};
use std::path::Path;
use tract_onnx::pb;

/// Actions a policy scores.
pub const NUM_ACTIONS: usize = 6;

/// One dense layer: `y = W x + b`, `W` of `outputs` rows of `inputs` weights.
#[derive(Clone, Debug)]
pub struct Layer {
    pub inputs: usize,
    pub outputs: usize,
    /// Row-major `[outputs, inputs]` (ONNX `Gemm` with `transB = 1`).
    pub weights: Vec<f32>,
    pub bias: Vec<f32>,
}

impl Layer {
    fn random(inputs: usize, outputs: usize, rng: &mut impl Rng) -> Layer {
        // He-style uniform initialisation keeps activations and logits of order one.
        let a = (6.0 / inputs as f64).sqrt() as f32;
        Layer {
            inputs,
            outputs,
            weights: (0..inputs * outputs)
                .map(|_| rng.random_range(-a..a))
                .collect(),
            bias: (0..outputs).map(|_| rng.random_range(-0.1..0.1)).collect(),
        }
    }

    /// `W x + b` in f64, the reference computation for tests.
    fn apply(&self, x: &[f64]) -> Vec<f64> {
        assert_eq!(x.len(), self.inputs);
        (0..self.outputs)
            .map(|o| {
                let row = &self.weights[o * self.inputs..(o + 1) * self.inputs];
                self.bias[o] as f64 + row.iter().zip(x).map(|(&w, &v)| w as f64 * v).sum::<f64>()
            })
            .collect()
    }
}

/// A multi-layer perceptron policy: hidden layers with ReLU, a logits head and an optional
/// value head on the last hidden layer.
#[derive(Clone, Debug)]
pub struct Mlp {
    pub inputs: usize,
    pub hidden: Vec<Layer>,
    pub logits: Layer,
    pub value: Option<Layer>,
}

impl Mlp {
    /// Random weights from `seed`: `inputs` → each of `hidden` → 6 logits (and 1 value).
    pub fn random(inputs: usize, hidden: &[usize], with_value: bool, seed: u64) -> Mlp {
        let mut rng = rand::rngs::SmallRng::seed_from_u64(seed);
        let mut layers = Vec::new();
        let mut width = inputs;
        for &h in hidden {
            layers.push(Layer::random(width, h, &mut rng));
            width = h;
        }
        let logits = Layer::random(width, NUM_ACTIONS, &mut rng);
        let value = with_value.then(|| Layer::random(width, 1, &mut rng));
        Mlp {
            inputs,
            hidden: layers,
            logits,
            value,
        }
    }

    fn trunk(&self, row: &[f32]) -> Vec<f64> {
        assert_eq!(row.len(), self.inputs, "a row has {} values", self.inputs);
        let mut x: Vec<f64> = row.iter().map(|&v| v as f64).collect();
        for layer in &self.hidden {
            x = layer.apply(&x).into_iter().map(|v| v.max(0.0)).collect();
        }
        x
    }

    /// The logits of one row, computed independently of any ONNX runtime (f64 sums).
    pub fn compute_logits(&self, row: &[f32]) -> [f64; NUM_ACTIONS] {
        let out = self.logits.apply(&self.trunk(row));
        let mut l = [0.0; NUM_ACTIONS];
        l.copy_from_slice(&out);
        l
    }

    /// The value of one row, when the model has a value head.
    pub fn compute_value(&self, row: &[f32]) -> Option<f64> {
        self.value.as_ref().map(|v| v.apply(&self.trunk(row))[0])
    }

    /// The model as an ONNX `ModelProto` (opset 13).
    pub fn to_onnx(&self) -> pb::ModelProto {
        let mut nodes = Vec::new();
        let mut inits = Vec::new();
        let mut x = "obs".to_string();
        for (i, layer) in self.hidden.iter().enumerate() {
            let y = format!("h{i}");
            gemm(&mut nodes, &mut inits, &format!("fc{i}"), &x, &y, layer);
            let r = format!("r{i}");
            nodes.push(pb::NodeProto {
                input: vec![y],
                output: vec![r.clone()],
                name: format!("relu{i}"),
                op_type: "Relu".into(),
                ..Default::default()
            });
            x = r;
        }
        gemm(&mut nodes, &mut inits, "pi", &x, "logits", &self.logits);
        let mut outputs = vec![value_info("logits", NUM_ACTIONS)];
        if let Some(v) = &self.value {
            gemm(&mut nodes, &mut inits, "vf", &x, "value", v);
            outputs.push(value_info("value", 1));
        }
        pb::ModelProto {
            ir_version: 8,
            opset_import: vec![pb::OperatorSetIdProto {
                domain: String::new(),
                version: 13,
            }],
            producer_name: "pommerman-tests".into(),
            producer_version: env!("CARGO_PKG_VERSION").into(),
            graph: Some(pb::GraphProto {
                node: nodes,
                name: "mlp_policy".into(),
                initializer: inits,
                input: vec![value_info("obs", self.inputs)],
                output: outputs,
                ..Default::default()
            }),
            ..Default::default()
        }
    }

    /// The encoded ONNX file.
    pub fn to_bytes(&self) -> Vec<u8> {
        self.to_onnx().encode_to_vec()
    }

    /// Writes the ONNX file to `path`, creating its directory.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        std::fs::write(path, self.to_bytes())
    }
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

fn gemm(
    nodes: &mut Vec<pb::NodeProto>,
    inits: &mut Vec<pb::TensorProto>,
    name: &str,
    x: &str,
    y: &str,
    layer: &Layer,
) {
    let w = format!("{name}.weight");
    let b = format!("{name}.bias");
    inits.push(tensor(
        &w,
        &[layer.outputs as i64, layer.inputs as i64],
        &layer.weights,
    ));
    inits.push(tensor(&b, &[layer.outputs as i64], &layer.bias));
    nodes.push(pb::NodeProto {
        input: vec![x.into(), w, b],
        output: vec![y.into()],
        name: name.into(),
        op_type: "Gemm".into(),
        attribute: vec![pb::AttributeProto {
            name: "transB".into(),
            r#type: pb::attribute_proto::AttributeType::Int as i32,
            i: 1,
            ..Default::default()
        }],
        ..Default::default()
    })
}

/// A float32 initializer with its values as raw little-endian bytes.
fn tensor(name: &str, dims: &[i64], values: &[f32]) -> pb::TensorProto {
    pb::TensorProto {
        dims: dims.to_vec(),
        data_type: pb::tensor_proto::DataType::Float as i32,
        name: name.into(),
        raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..Default::default()
    }
}

/// A float32 `[N, width]` value with the batch dimension symbolic (`N`).
fn value_info(name: &str, width: usize) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{dimension::Value, Dimension};
    let dim = |v| Dimension {
        denotation: String::new(),
        value: Some(v),
    };
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            denotation: String::new(),
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: pb::tensor_proto::DataType::Float as i32,
                shape: Some(pb::TensorShapeProto {
                    dim: vec![
                        dim(Value::DimParam("N".into())),
                        dim(Value::DimValue(width as i64)),
                    ],
                }),
            })),
        }),
        doc_string: String::new(),
    }
}

//! ONNX files of the networks, exactly as `docs/model.md` asks: one input `obs`
//! `[N, features]` float32 with `N` symbolic (the row length of the feature layout named in
//! the metadata, [`Meta`], whose keys the engine defines), output `logits` `[N, 6]`,
//! optional second output `value` `[N, 1]`. Written node by node as a
//! `tract_onnx::pb::ModelProto` (prost), each layer a `Gemm` (weights `[d_in, d_out]`, so
//! no `transB`) with raw little-endian float32 initializers, `Relu` between layers; the
//! value network is a second branch from `obs`.
//!
//! Also reads such files back: [`import_policy`] turns a `Gemm`/`Relu` chain (ours, or
//! any with `transB` 0 or 1) into a [`DenseMlp`] for fast opponents, refused as the
//! server's loader refuses it when its parameters or its logits on sample observations
//! are not finite; any other policy file runs with `policy::Policy`, the loader the
//! server uses.

use crate::model::{Dense, DenseMlp, NUM_ACTIONS};
use anyhow::{anyhow, bail, Context};
pub use policy::Meta;
use prost::Message;
use std::collections::HashMap;
use std::path::Path;
use tract_onnx::pb;

/// The model of `policy` (logits) and, when given, `value`, as an ONNX `ModelProto`
/// (opset 13), with `meta` in its metadata.
pub fn export(policy: &DenseMlp, value: Option<&DenseMlp>, meta: Meta) -> pb::ModelProto {
    let mut nodes = Vec::new();
    let mut inits = Vec::new();
    branch(&mut nodes, &mut inits, "pi", policy, "logits");
    let mut outputs = vec![value_info("logits", policy.outputs())];
    if let Some(v) = value {
        branch(&mut nodes, &mut inits, "vf", v, "value");
        outputs.push(value_info("value", v.outputs()));
    }
    pb::ModelProto {
        ir_version: 8,
        opset_import: vec![pb::OperatorSetIdProto {
            domain: String::new(),
            version: 13,
        }],
        metadata_props: meta
            .entries()
            .into_iter()
            .map(|(key, value)| pb::StringStringEntryProto {
                key: key.into(),
                value: value.into(),
            })
            .collect(),
        producer_name: "pommerman-trainer".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        graph: Some(pb::GraphProto {
            node: nodes,
            name: "policy".into(),
            initializer: inits,
            input: vec![value_info("obs", policy.inputs())],
            output: outputs,
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// The encoded ONNX file of [`export`].
pub fn export_bytes(policy: &DenseMlp, value: Option<&DenseMlp>, meta: Meta) -> Vec<u8> {
    export(policy, value, meta).encode_to_vec()
}

/// Writes the ONNX file of [`export`] atomically (a temporary file renamed into place).
pub fn write(
    path: &Path,
    policy: &DenseMlp,
    value: Option<&DenseMlp>,
    meta: Meta,
) -> anyhow::Result<Vec<u8>> {
    let bytes = export_bytes(policy, value, meta);
    crate::files::write_atomic(path, &bytes)?;
    Ok(bytes)
}

fn branch(
    nodes: &mut Vec<pb::NodeProto>,
    inits: &mut Vec<pb::TensorProto>,
    prefix: &str,
    mlp: &DenseMlp,
    output: &str,
) {
    let mut x = "obs".to_string();
    let last = mlp.layers.len() - 1;
    for (i, layer) in mlp.layers.iter().enumerate() {
        let w = format!("{prefix}.{i}.weight");
        let b = format!("{prefix}.{i}.bias");
        inits.push(tensor(
            &w,
            &[layer.d_in as i64, layer.d_out as i64],
            &layer.weight,
        ));
        inits.push(tensor(&b, &[layer.d_out as i64], &layer.bias));
        let y = if i == last {
            output.to_string()
        } else {
            format!("{prefix}.{i}.gemm")
        };
        nodes.push(pb::NodeProto {
            input: vec![x, w, b],
            output: vec![y.clone()],
            name: format!("{prefix}.{i}.gemm"),
            op_type: "Gemm".into(),
            ..Default::default()
        });
        x = y;
        if i != last {
            let r = format!("{prefix}.{i}.relu");
            nodes.push(pb::NodeProto {
                input: vec![x],
                output: vec![r.clone()],
                name: r.clone(),
                op_type: "Relu".into(),
                ..Default::default()
            });
            x = r;
        }
    }
}

fn tensor(name: &str, dims: &[i64], values: &[f32]) -> pb::TensorProto {
    pb::TensorProto {
        dims: dims.to_vec(),
        data_type: pb::tensor_proto::DataType::Float as i32,
        name: name.into(),
        raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..Default::default()
    }
}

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

/// The float values of an initializer (raw little-endian bytes or `float_data`).
fn floats(t: &pb::TensorProto) -> anyhow::Result<Vec<f32>> {
    if t.data_type != pb::tensor_proto::DataType::Float as i32 {
        bail!("initializer {} is not float32", t.name);
    }
    if !t.raw_data.is_empty() {
        if !t.raw_data.len().is_multiple_of(4) {
            bail!("initializer {}: raw data is not whole float32s", t.name);
        }
        Ok(t.raw_data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    } else {
        Ok(t.float_data.clone())
    }
}

/// An ONNX file decoded once: its [`Meta`] (an unknown filter or layout is an error), and
/// its policy as a [`DenseMlp`] when it is a `Gemm`/`Relu` chain of the layout's width
/// (else why not, for callers that then run it with `policy::Policy`). An MLP is checked
/// as the server checks a policy file before it plays: parameters that are not all
/// finite, or logits that are not finite on `policy::sample_rows`, are an error.
pub fn import(bytes: &[u8]) -> anyhow::Result<(Meta, anyhow::Result<DenseMlp>)> {
    let model = pb::ModelProto::decode(bytes).context("not an ONNX model")?;
    let meta = meta_of(&model)?;
    let mlp = mlp_of(&model, meta.layout.row_len());
    if let Ok(m) = &mlp {
        check_mlp(m, meta.layout)?;
    }
    Ok((meta, mlp))
}

/// Writes to `out` the mean of the policies of the files `inputs` ([`DenseMlp::mean`]:
/// weight averaging of a run's checkpoints), with their metadata, which must agree. The
/// file has no value output. Returns the number of networks averaged.
pub fn average(inputs: &[std::path::PathBuf], out: &Path) -> anyhow::Result<usize> {
    let mut meta = None;
    let mut nets = Vec::new();
    for path in inputs {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let (m, mlp) = import(&bytes).with_context(|| format!("{}", path.display()))?;
        let mlp = mlp.with_context(|| format!("{}", path.display()))?;
        match meta {
            None => meta = Some(m),
            Some(first) if first != m => bail!(
                "{} has metadata {m:?}, the first file {first:?}",
                path.display()
            ),
            Some(_) => {}
        }
        nets.push(mlp);
    }
    let meta = meta.ok_or_else(|| anyhow!("no policy files to average"))?;
    let mean = DenseMlp::mean(&nets).map_err(|e| anyhow!(e))?;
    write(out, &mean, None, meta)?;
    Ok(nets.len())
}

/// [`DenseMlp::check_finite`], then `policy::check_on_samples` with the MLP's own
/// inference: the refusals of `policy::Policy::from_bytes`, for the policies the trainer
/// plays without tract.
fn check_mlp(mlp: &DenseMlp, layout: features::Layout) -> anyhow::Result<()> {
    mlp.check_finite()
        .map_err(|e| anyhow!("the policy's parameters are not finite: {e}"))?;
    policy::check_on_samples(layout, |rows| {
        Ok(rows
            .chunks_exact(layout.row_len())
            .map(|row| {
                let out = mlp.forward_dense(row);
                out.try_into().expect("an imported policy has six outputs")
            })
            .collect())
    })
    .context("the check on sample observations failed")
}

fn meta_of(model: &pb::ModelProto) -> anyhow::Result<Meta> {
    Meta::read(|key| {
        Ok(model
            .metadata_props
            .iter()
            .find(|e| e.key == key)
            .map(|e| e.value.clone()))
    })
}

/// The policy branch of an ONNX file that is a chain of `Gemm` and `Relu` nodes from its
/// input to `logits` (or its only output), as a [`DenseMlp`]. Files of other shapes are
/// refused (run them with `policy::Policy`).
pub fn import_policy(bytes: &[u8]) -> anyhow::Result<DenseMlp> {
    import(bytes)?.1
}

/// [`import_policy`] of a decoded model whose rows have `features` values.
fn mlp_of(model: &pb::ModelProto, features: usize) -> anyhow::Result<DenseMlp> {
    let graph = model
        .graph
        .as_ref()
        .ok_or_else(|| anyhow!("the model has no graph"))?;
    let inits: HashMap<&str, &pb::TensorProto> = graph
        .initializer
        .iter()
        .map(|t| (t.name.as_str(), t))
        .collect();
    let input = graph
        .input
        .iter()
        .find(|i| !inits.contains_key(i.name.as_str()))
        .ok_or_else(|| anyhow!("the model has no input"))?
        .name
        .clone();
    let output = if graph.output.len() == 1 {
        graph.output[0].name.clone()
    } else {
        graph
            .output
            .iter()
            .find(|o| o.name == "logits")
            .ok_or_else(|| anyhow!("no output named 'logits'"))?
            .name
            .clone()
    };
    // Walk back from the output.
    let producer: HashMap<&str, &pb::NodeProto> = graph
        .node
        .iter()
        .flat_map(|n| n.output.iter().map(move |o| (o.as_str(), n)))
        .collect();
    let mut layers = Vec::new();
    let mut at = output.as_str();
    let mut relu_after = false;
    while at != input {
        let node = producer
            .get(at)
            .ok_or_else(|| anyhow!("nothing computes '{at}'"))?;
        match node.op_type.as_str() {
            "Relu" => {
                relu_after = true;
                at = node.input[0].as_str();
            }
            "Gemm" => {
                if !layers.is_empty() && !relu_after {
                    bail!("two Gemm layers without a Relu between them");
                }
                relu_after = false;
                layers.push(gemm_layer(node, &inits)?);
                at = node.input[0].as_str();
            }
            other => bail!("a policy MLP has Gemm and Relu nodes, not {other}"),
        }
    }
    if relu_after {
        bail!("the input goes through a Relu before the first Gemm");
    }
    layers.reverse();
    let mlp = DenseMlp { layers };
    mlp.validate().map_err(|e| anyhow!(e))?;
    if mlp.inputs() != features || mlp.outputs() != NUM_ACTIONS {
        bail!(
            "the policy maps {} inputs to {} outputs, not {features} to {NUM_ACTIONS}",
            mlp.inputs(),
            mlp.outputs()
        );
    }
    Ok(mlp)
}

/// The layer of a `Gemm` node `x·W + b` whose weights (and bias) are initializers, `W`
/// `[d_in, d_out]` or, with `transB`, `[d_out, d_in]`; one that scales (`alpha`, `beta`)
/// or transposes its input is not an MLP layer.
fn gemm_layer(
    node: &pb::NodeProto,
    inits: &HashMap<&str, &pb::TensorProto>,
) -> anyhow::Result<Dense> {
    let attr = |name: &str, default: f32| {
        node.attribute
            .iter()
            .find(|a| a.name == name)
            .map_or(default, |a| if a.r#type == 1 { a.f } else { a.i as f32 })
    };
    if attr("alpha", 1.0) != 1.0 || attr("beta", 1.0) != 1.0 || attr("transA", 0.0) != 0.0 {
        bail!("Gemm '{}' uses alpha, beta or transA", node.name);
    }
    let trans_b = attr("transB", 0.0) != 0.0;
    let w = inits
        .get(node.input.get(1).map_or("", |s| s.as_str()))
        .ok_or_else(|| anyhow!("Gemm '{}': weights are not an initializer", node.name))?;
    if w.dims.len() != 2 {
        bail!("Gemm '{}': weights are not a matrix", node.name);
    }
    let (r, c) = (w.dims[0] as usize, w.dims[1] as usize);
    let mut weight = floats(w)?;
    let (d_in, d_out) = if trans_b { (c, r) } else { (r, c) };
    if trans_b {
        let mut t = vec![0.0; weight.len()];
        for i in 0..r {
            for j in 0..c {
                t[j * r + i] = weight[i * c + j];
            }
        }
        weight = t;
    }
    let bias = match node.input.get(2).filter(|s| !s.is_empty()) {
        Some(name) => floats(
            inits
                .get(name.as_str())
                .ok_or_else(|| anyhow!("Gemm '{}': bias is not an initializer", node.name))?,
        )?,
        None => vec![0.0; d_out],
    };
    Ok(Dense {
        d_in,
        d_out,
        weight,
        bias,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::tests::random_net;
    use features::{Layout, LAYOUT_KEY};
    use policy::ACTION_FILTER_KEY;

    const BOARD: Meta = Meta {
        layout: Layout::Board,
        action_filter: false,
    };
    const N: usize = Layout::Board.row_len();

    #[test]
    fn the_onnx_file_gives_the_trainers_outputs() {
        for layout in Layout::ALL {
            the_onnx_file_gives_the_trainers_outputs_in(layout);
        }
    }

    fn the_onnx_file_gives_the_trainers_outputs_in(layout: Layout) {
        let f = layout.row_len();
        let policy = random_net(&[f, 48, 32, NUM_ACTIONS], 11);
        let value = random_net(&[f, 16, 1], 12);
        let meta = Meta {
            layout,
            action_filter: false,
        };
        let bytes = export_bytes(&policy, Some(&value), meta);
        // Loaded as the server loads policies.
        let tract = policy::Policy::from_bytes("ppo:test", &bytes).unwrap();
        assert_eq!(tract.layout(), layout);
        let n = 64;
        let rows = crate::model::tests::game_rows(layout, 9, n);
        let (logits, values) = tract.evaluate(&rows).unwrap();
        let logits: Vec<f32> = logits.concat();
        let values = values.expect("a value output");
        // The trainer's own one-row inference, row by row.
        let ours = |net: &DenseMlp| -> Vec<f32> {
            rows.chunks_exact(f)
                .flat_map(|r| net.forward_dense(r))
                .collect()
        };
        let (our_logits, our_values) = (ours(&policy), ours(&value));
        assert_eq!(logits.len(), our_logits.len());
        for (a, b) in logits.iter().zip(&our_logits) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        for (a, b) in values.iter().zip(&our_values) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        // A batch of one, as the server runs single requests.
        let one = tract.logits(&rows[..f]).unwrap();
        for (a, b) in one[0].iter().zip(&our_logits[..NUM_ACTIONS]) {
            assert!((a - b).abs() < 1e-5);
        }
        // And back into plain weights.
        assert_eq!(import_policy(&bytes).unwrap(), policy);
    }

    #[test]
    fn average_writes_the_mean_policy_and_refuses_files_that_disagree() {
        let dir = tempfile::tempdir().unwrap();
        let nets: Vec<DenseMlp> = (0..3)
            .map(|s| random_net(&[N, 8, NUM_ACTIONS], s))
            .collect();
        let paths: Vec<_> = nets
            .iter()
            .enumerate()
            .map(|(i, n)| {
                let p = dir.path().join(format!("games_{i}.onnx"));
                write(&p, n, None, BOARD).unwrap();
                p
            })
            .collect();
        let out = dir.path().join("mean.onnx");
        assert_eq!(average(&paths, &out).unwrap(), 3);
        let (meta, mean) = import(&std::fs::read(&out).unwrap()).unwrap();
        assert_eq!(meta, BOARD);
        let mean = mean.unwrap();
        let want = (nets[0].layers[1].weight[7]
            + nets[1].layers[1].weight[7]
            + nets[2].layers[1].weight[7])
            / 3.0;
        assert!((mean.layers[1].weight[7] - want).abs() < 1e-6);
        assert_eq!(DenseMlp::mean(&[nets[1].clone()]).unwrap(), nets[1]);

        let wide = dir.path().join("wide.onnx");
        write(&wide, &random_net(&[N, 9, NUM_ACTIONS], 4), None, BOARD).unwrap();
        let err = average(&[paths[0].clone(), wide], &out).unwrap_err();
        assert!(
            format!("{err:#}").contains("network 1 has layers"),
            "{err:#}"
        );
        let filtered = dir.path().join("filtered.onnx");
        let meta = Meta {
            action_filter: true,
            ..BOARD
        };
        write(&filtered, &nets[0], None, meta).unwrap();
        let err = average(&[paths[0].clone(), filtered.clone()], &out).unwrap_err();
        assert!(
            format!("{err:#}").contains("filtered.onnx has metadata"),
            "{err:#}"
        );
        assert!(average(&[], &out).is_err());
    }

    #[test]
    fn the_declared_interface_is_the_contract() {
        let policy = random_net(&[N, 8, NUM_ACTIONS], 3);
        let model = export(&policy, None, BOARD);
        assert_eq!(model.metadata_props.len(), 1, "the layout, no filter");
        assert_eq!(model.metadata_props[0].key, LAYOUT_KEY);
        assert_eq!(model.metadata_props[0].value, "board");
        let g = model.graph.unwrap();
        assert_eq!(g.input.len(), 1);
        assert_eq!(g.input[0].name, "obs");
        assert_eq!(g.output.len(), 1);
        assert_eq!(g.output[0].name, "logits");
        let Some(pb::type_proto::Value::TensorType(t)) = &g.input[0].r#type.as_ref().unwrap().value
        else {
            panic!("a tensor input")
        };
        use pb::tensor_shape_proto::dimension::Value;
        let dims: Vec<_> = t
            .shape
            .as_ref()
            .unwrap()
            .dim
            .iter()
            .map(|d| d.value.clone())
            .collect();
        assert_eq!(
            dims,
            vec![
                Some(Value::DimParam("N".into())),
                Some(Value::DimValue(N as i64))
            ]
        );
    }

    #[test]
    fn a_filtered_policy_says_so_to_both_loaders() {
        let policy = random_net(&[N, 8, NUM_ACTIONS], 3);
        for action_filter in [false, true] {
            let meta = Meta {
                action_filter,
                ..BOARD
            };
            let bytes = export_bytes(&policy, None, meta);
            assert_eq!(import(&bytes).unwrap().0, meta);
            let tract = policy::Policy::from_bytes("ppo:f", &bytes).unwrap();
            assert_eq!(tract.action_filter(), action_filter);
        }
        // An unknown filter or layout is refused by both loaders, naming the value.
        for key in [ACTION_FILTER_KEY, LAYOUT_KEY] {
            let mut model = export(
                &policy,
                None,
                Meta {
                    action_filter: true,
                    ..BOARD
                },
            );
            let entry = model.metadata_props.iter_mut().find(|e| e.key == key);
            entry.unwrap().value = "something-else".into();
            let bytes = model.encode_to_vec();
            let err = import(&bytes).unwrap_err().to_string();
            assert!(err.contains("something-else") && err.contains(key), "{err}");
            let err = policy::Policy::from_bytes("ppo:f", &bytes).unwrap_err();
            assert!(format!("{err:#}").contains("something-else"), "{err:#}");
        }
    }

    /// Policy files that would play NaN or infinite logits: all weights NaN; one NaN weight
    /// of an input that is zero on every sample row (hidden from a sparse forward that
    /// skips zero inputs, not from tract's dense one); finite parameters whose logits
    /// overflow to infinity.
    fn broken_policies(layout: Layout) -> Vec<(&'static str, DenseMlp)> {
        let good = random_net(&[layout.row_len(), 8, NUM_ACTIONS], 3);
        let mut all_nan = good.clone();
        for l in &mut all_nan.layers {
            l.weight.iter_mut().for_each(|w| *w = f32::NAN);
        }
        let samples = policy::sample_rows(layout, 3);
        let zero_input = (0..layout.row_len())
            .find(|&j| samples.chunks_exact(layout.row_len()).all(|r| r[j] == 0.0))
            .expect("an input that no sample row sets");
        let mut one_hidden_nan = good.clone();
        one_hidden_nan.layers[0].weight[zero_input * 8] = f32::NAN;
        let mut overflowing = good;
        overflowing.layers[0]
            .bias
            .iter_mut()
            .for_each(|b| *b = f32::MAX);
        overflowing.layers[1]
            .weight
            .iter_mut()
            .for_each(|w| *w = 2.0);
        vec![
            ("all weights NaN", all_nan),
            ("one NaN weight", one_hidden_nan),
            ("logits overflowing", overflowing),
        ]
    }

    #[test]
    fn a_policy_with_nan_or_infinite_logits_is_refused_by_every_loader() {
        let layout = Layout::EgocentricMemory;
        let meta = Meta {
            layout,
            action_filter: true,
        };
        let tmp = tempfile::tempdir().unwrap();
        for (case, mlp) in broken_policies(layout) {
            let bytes = export_bytes(&mlp, None, meta);
            let refused = |what: &str, err: anyhow::Error| {
                let err = format!("{err:#}");
                assert!(err.contains("not finite"), "{case}, {what}: {err}");
                err
            };
            // The server's loader, from bytes (an upload), a file and a directory.
            refused(
                "Policy::from_bytes",
                policy::Policy::from_bytes("ppo:bad", &bytes).unwrap_err(),
            );
            let dir = tmp.path().join(case.replace(' ', "_"));
            let path = dir.join("bad.onnx");
            write(&path, &mlp, None, meta).unwrap();
            let err = refused(
                "Policy::load",
                policy::Policy::load("ppo:bad", &path).unwrap_err(),
            );
            assert!(err.contains("bad.onnx"), "{case}: {err}");
            refused("load_dir", policy::load_dir(&dir).unwrap_err());
            // The trainer's own import, and the policies it plays (opponents, eval).
            refused("import", import(&bytes).unwrap_err());
            let from = crate::rollout::PolicyNet::from_onnx(&bytes).err().unwrap();
            refused("PolicyNet::from_onnx", from);
            let err = refused(
                "PolicyNet::load",
                crate::rollout::PolicyNet::load(&path).err().unwrap(),
            );
            assert!(err.contains("bad.onnx"), "{case}: {err}");
        }
        let nan = &broken_policies(layout)[1].1;
        let err = import(&export_bytes(nan, None, meta))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("layer 0 weight") && err.contains("NaN"),
            "{err}"
        );
    }

    #[test]
    fn files_that_are_not_policies_are_refused_with_a_reason() {
        assert!(import_policy(b"not onnx").is_err());
        let wrong = random_net(&[10, 4, NUM_ACTIONS], 3);
        let err = import_policy(&export_bytes(&wrong, None, BOARD))
            .unwrap_err()
            .to_string();
        assert!(err.contains("10 inputs"), "{err}");
        // A board-sized network that says it reads egocentric rows.
        let board = random_net(&[N, 4, NUM_ACTIONS], 3);
        let ego = Meta {
            layout: Layout::Egocentric,
            ..BOARD
        };
        let err = import_policy(&export_bytes(&board, None, ego))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(&format!("not {}", Layout::Egocentric.row_len())),
            "{err}"
        );
        assert!(policy::Policy::from_bytes("ppo:e", &export_bytes(&board, None, ego)).is_err());
    }
}

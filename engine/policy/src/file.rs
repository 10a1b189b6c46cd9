//! Policy files: ONNX models run with tract, by the model contract of
//! `docs/model.md`. A policy file has one input, `[N, len]` float32 rows of the feature
//! [`Layout`] its metadata names ([`features::LAYOUT_KEY`]; none: [`Layout::Board`]) with the batch
//! dimension symbolic, an output `logits` `[N, 6]` over the actions 0-5 and optionally
//! `value` `[N, 1]`. Its version is a short hash of the file's bytes.

use crate::decision::{Logits, Pick, Seat, NUM_ACTIONS};
use crate::meta::Meta;
use crate::sparse::SparseMlp;
use anyhow::{anyhow, bail, Context};
use features::Layout;
use std::path::{Path, PathBuf};
use tract_onnx::prelude::*;

type Plan = std::sync::Arc<TypedRunnableModel>;

/// One loaded ONNX policy.
pub struct Policy {
    name: String,
    version: String,
    path: PathBuf,
    plan: Plan,
    logits_output: usize,
    value_output: Option<usize>,
    meta: Meta,
    /// The same network evaluated skipping zero inputs, where the file is a plain MLP
    /// and the check agreed with tract ([`crate::sparse`]).
    sparse: Option<Sparse>,
}

/// The MLP chains of a file's outputs.
struct Sparse {
    logits: SparseMlp,
    /// The value output's chain, where the file has one and it is an MLP too.
    value: Option<SparseMlp>,
}

impl std::fmt::Debug for Policy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Policy")
            .field("name", &self.name)
            .field("version", &self.version)
            .field("path", &self.path)
            .finish()
    }
}

/// A short hash of a file's bytes (64-bit FNV-1a, 16 hex digits): the policy's version.
pub fn content_hash(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

impl Policy {
    /// Loads the policy at `path` as agent `name` and checks it on sample observations.
    pub fn load(name: &str, path: &Path) -> anyhow::Result<Policy> {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let mut policy = Policy::from_bytes(name, &bytes)
            .with_context(|| format!("policy {}", path.display()))?;
        policy.path = path.to_path_buf();
        Ok(policy)
    }

    /// A policy from the bytes of an ONNX file, checked on sample observations.
    pub fn from_bytes(name: &str, bytes: &[u8]) -> anyhow::Result<Policy> {
        let onnx = tract_onnx::onnx();
        let proto = onnx
            .proto_model_for_read(&mut &*bytes)
            .context("not a readable ONNX model")?;
        let mut model = onnx
            .model_for_proto_model(&proto)
            .context("not a readable ONNX model")?;
        let inputs = model.input_outlets()?.len();
        if inputs != 1 {
            bail!("the model has {inputs} inputs; a policy has one, [N, features] float32");
        }
        let outputs: Vec<Option<String>> = model
            .output_outlets()?
            .iter()
            .map(|&o| model.outlet_label(o).map(str::to_string))
            .collect();
        let logits_output = match outputs.iter().position(|l| l.as_deref() == Some("logits")) {
            Some(i) => i,
            None if outputs.len() == 1 => 0,
            None => bail!(
                "no output named 'logits' among {:?}",
                outputs.iter().flatten().collect::<Vec<_>>()
            ),
        };
        let value_output = outputs.iter().position(|l| l.as_deref() == Some("value"));
        let meta = Meta::read(|key| metadata(&model, key))?;
        let layout = meta.layout;
        let features = layout.row_len();
        let batch = model.sym("N");
        model = model
            .with_input_fact(0, f32::fact([batch.to_dim(), features.to_dim()]).into())
            .with_context(|| format!("the input does not take [N, {features}] float32"))?;
        let plan = model
            .into_optimized()
            .with_context(|| {
                format!(
                    "the model does not take [N, {features}] float32 rows ({} features)",
                    layout.name()
                )
            })?
            .into_runnable()?;
        let mut policy = Policy {
            name: name.to_string(),
            version: content_hash(bytes),
            path: PathBuf::new(),
            plan,
            logits_output,
            value_output,
            meta,
            sparse: None,
        };
        policy
            .check()
            .context("the check on sample observations failed")?;
        let chain = |i: usize, width: usize| {
            let graph = proto.graph.as_ref()?;
            let mlp = SparseMlp::from_graph(graph, outputs[i].as_deref()?, features)?;
            // Folded, it reads half the non-zero values of a row; the check below
            // compares it with tract as loaded.
            (mlp.outputs() == width).then(|| mlp.fold_on_board(layout))
        };
        if let Some(logits) = chain(logits_output, NUM_ACTIONS) {
            let value = value_output.and_then(|i| chain(i, 1));
            let sparse = Sparse { logits, value };
            if policy.agrees(&sparse)? {
                policy.sparse = Some(sparse);
            }
        }
        Ok(policy)
    }

    /// Whether `sparse` gives tract's logits and values on sample rows, up to rounding.
    fn agrees(&self, sparse: &Sparse) -> anyhow::Result<bool> {
        let rows = sample_rows(self.meta.layout, 3);
        let (logits, values) = self.evaluate_tract(&rows)?;
        let close = |a: &[f32], b: &[f32]| {
            let scale = b.iter().fold(1.0f32, |m, v| m.max(v.abs()));
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-4 * scale)
        };
        let mut out = Vec::new();
        sparse.logits.run(&rows, &mut out);
        let mut agree = close(&out, logits.as_flattened());
        if let (Some(mlp), Some(v)) = (&sparse.value, &values) {
            out.clear();
            mlp.run(&rows, &mut out);
            agree &= close(&out, v);
        }
        Ok(agree)
    }

    /// Whether inference skips zero inputs ([`crate::sparse`]): the file is a plain MLP
    /// whose evaluation that way agreed with tract's on sample rows.
    pub fn skips_zeros(&self) -> bool {
        self.sparse.is_some()
    }

    /// [`check_on_samples`] with tract's inference, and one value per row where the model
    /// has a value output.
    fn check(&self) -> anyhow::Result<()> {
        check_on_samples(self.meta.layout, |rows| {
            let (logits, values) = self.evaluate_tract(rows)?;
            if let Some(v) = values {
                if v.len() != logits.len() {
                    bail!("{} values for {} observations", v.len(), logits.len());
                }
            }
            Ok(logits)
        })
    }

    /// The agent name, `ppo:<file stem>`.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The version: a short hash of the file's bytes.
    pub fn version(&self) -> &str {
        &self.version
    }

    /// The file it was loaded from (empty for [`Policy::from_bytes`]).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Records the file the policy's bytes were saved to.
    pub fn set_path(&mut self, path: &Path) {
        self.path = path.to_path_buf();
    }

    /// Whether the model has a `value` output.
    pub fn has_value(&self) -> bool {
        self.value_output.is_some()
    }

    /// Whether the file asks for SmartSimple's action filter ([`crate::ACTION_FILTER_KEY`]).
    pub fn action_filter(&self) -> bool {
        self.meta.action_filter
    }

    /// The feature layout the policy reads ([`features::LAYOUT_KEY`]).
    pub fn layout(&self) -> Layout {
        self.meta.layout
    }

    /// A new seat playing this policy ([`Seat`]: the one decision), picking by `pick`, its
    /// samples drawn from `seed`.
    pub fn seat(&self, pick: Pick, seed: u64) -> Seat {
        Seat::new(self.meta, pick, seed)
    }

    /// The logits of one row, written into `out`.
    pub fn score(&self, row: &[f32], out: &mut Logits) -> anyhow::Result<()> {
        *out = self.logits(row)?[0];
        Ok(())
    }

    /// The logits of each row of `rows` (rows of the layout's length, back to back), in
    /// one inference.
    pub fn logits(&self, rows: &[f32]) -> anyhow::Result<Vec<Logits>> {
        match &self.sparse {
            Some(s) => {
                self.check_rows(rows)?;
                Ok(sparse_logits(&s.logits, rows))
            }
            None => Ok(self.evaluate_tract(rows)?.0),
        }
    }

    /// Logits and, when the model has one, values of each row, in one inference.
    pub fn evaluate(&self, rows: &[f32]) -> anyhow::Result<(Vec<Logits>, Option<Vec<f32>>)> {
        match &self.sparse {
            Some(s) if s.value.is_some() || self.value_output.is_none() => {
                self.check_rows(rows)?;
                let values = s.value.as_ref().map(|v| {
                    let mut out = Vec::new();
                    v.run(rows, &mut out);
                    out
                });
                Ok((sparse_logits(&s.logits, rows), values))
            }
            _ => self.evaluate_tract(rows),
        }
    }

    /// An error unless `rows` is one or more whole rows of the layout.
    fn check_rows(&self, rows: &[f32]) -> anyhow::Result<()> {
        let features = self.meta.layout.row_len();
        if rows.is_empty() || !rows.len().is_multiple_of(features) {
            bail!(
                "{} values are not whole rows of {features} ({} features)",
                rows.len(),
                self.meta.layout.name()
            );
        }
        Ok(())
    }

    /// [`Policy::evaluate`] by tract.
    fn evaluate_tract(&self, rows: &[f32]) -> anyhow::Result<(Vec<Logits>, Option<Vec<f32>>)> {
        let features = self.meta.layout.row_len();
        self.check_rows(rows)?;
        let n = rows.len() / features;
        let input = Tensor::from_shape(&[n, features], rows)?;
        let out = self.plan.run(tvec!(input.into()))?;
        let logits = out
            .get(self.logits_output)
            .ok_or_else(|| anyhow!("the model gave no logits output"))?;
        let view = logits.try_as_plain_ram()?;
        let flat = view.as_slice::<f32>().context("logits are not float32")?;
        if logits.shape() != [n, NUM_ACTIONS] {
            bail!(
                "logits have shape {:?}, expected [{n}, {NUM_ACTIONS}]",
                logits.shape()
            );
        }
        let rows_out = flat
            .chunks_exact(NUM_ACTIONS)
            .map(|c| c.try_into().expect("6 logits"))
            .collect();
        let values = match self.value_output {
            Some(i) => {
                let v = out
                    .get(i)
                    .ok_or_else(|| anyhow!("the model gave no value output"))?;
                let view = v.try_as_plain_ram()?;
                let flat = view.as_slice::<f32>().context("values are not float32")?;
                if flat.len() != n {
                    bail!("value has shape {:?}, expected [{n}, 1]", v.shape());
                }
                Some(flat.to_vec())
            }
            None => None,
        };
        Ok((rows_out, values))
    }
}

/// The logits of `rows` by the MLP `mlp` (its last layer 6 wide).
fn sparse_logits(mlp: &SparseMlp, rows: &[f32]) -> Vec<Logits> {
    let mut flat = Vec::new();
    mlp.run(rows, &mut flat);
    flat.chunks_exact(NUM_ACTIONS)
        .map(|c| c.try_into().expect("6 logits"))
        .collect()
}

/// The value of ONNX metadata `key`, if the file has it.
fn metadata(model: &InferenceModel, key: &str) -> anyhow::Result<Option<String>> {
    match model.properties.get(&format!("onnx.metadata_props.{key}")) {
        None => Ok(None),
        Some(v) => v
            .try_as_plain_ram()
            .and_then(|p| p.to_scalar::<String>().cloned())
            .map(Some)
            .with_context(|| format!("metadata {key} is not a string")),
    }
}

/// The check a policy passes before anyone plays it, whoever loads it (the server's
/// [`Policy::from_bytes`], the trainer's own import of its MLPs): `logits_of`, the network
/// on rows of `layout` back to back, gives on [`sample_rows`] (batches of one and of three)
/// one row of logits per observation, every logit finite. A policy that fails it would
/// play NaN ([`crate::NoAction`]) or an arbitrary action; refusing it at load says why.
pub fn check_on_samples(
    layout: Layout,
    mut logits_of: impl FnMut(&[f32]) -> anyhow::Result<Vec<Logits>>,
) -> anyhow::Result<()> {
    let samples = sample_rows(layout, 3);
    for n in [1, 3] {
        let logits = logits_of(&samples[..n * layout.row_len()])?;
        if logits.len() != n {
            bail!("{} rows of logits for {n} observations", logits.len());
        }
        if logits.iter().flatten().any(|v| !v.is_finite()) {
            bail!("logits not finite on sample observations: {logits:?}");
        }
    }
    Ok(())
}

/// Observations from the start of seeded team games, featurized in `layout`, for checks
/// and tests.
pub fn sample_rows(layout: Layout, n: usize) -> Vec<f32> {
    let game = rules::Game::new(rules::Config::team()).expect("team config");
    let mut rows = vec![0.0; n * layout.row_len()];
    for (i, row) in rows.chunks_exact_mut(layout.row_len()).enumerate() {
        let obs = game.new_initial_state(i as u64).observation(i % 4);
        layout.featurize(&obs, row);
    }
    rows
}

/// Loads every `*.onnx` in `dir` (sorted by name) as `ppo:<file stem>`. A missing directory
/// holds no policies; a file that does not load is an error naming it.
pub fn load_dir(dir: &Path) -> anyhow::Result<Vec<Policy>> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("reading {}", dir.display())),
    };
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "onnx") && p.is_file())
        .collect();
    paths.sort();
    paths
        .iter()
        .map(|p| {
            let stem = p
                .file_stem()
                .and_then(|s| s.to_str())
                .ok_or_else(|| anyhow!("{}: the name is not UTF-8", p.display()))?;
            Policy::load(&format!("ppo:{stem}"), p)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn content_hash_is_stable() {
        assert_eq!(content_hash(b""), "cbf29ce484222325");
        assert_eq!(content_hash(b"a"), "af63dc4c8601ec8c");
    }

    #[test]
    fn garbage_is_refused_with_a_reason() {
        let err = Policy::from_bytes("ppo:x", b"not onnx").unwrap_err();
        assert!(format!("{err:#}").contains("ONNX"), "{err:#}");
    }

    #[test]
    fn the_sample_check_refuses_non_finite_logits_and_missing_rows() {
        let layout = Layout::Egocentric;
        assert!(check_on_samples(layout, |rows| Ok(vec![
            [0.0; NUM_ACTIONS];
            rows.len() / layout.row_len()
        ]))
        .is_ok());
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let err = check_on_samples(layout, |rows| {
                Ok(vec![
                    [0.0, bad, 0.0, 0.0, 0.0, 0.0];
                    rows.len() / layout.row_len()
                ])
            })
            .unwrap_err();
            assert!(err.to_string().contains("not finite"), "{err}");
        }
        let err = check_on_samples(layout, |_| Ok(vec![[0.0; NUM_ACTIONS]])).unwrap_err();
        assert!(err.to_string().contains("1 rows of logits for 3"), "{err}");
    }

    #[test]
    fn a_missing_directory_holds_no_policies() {
        let dir = std::env::temp_dir().join("pommer-no-such-policies-dir");
        assert!(load_dir(&dir).unwrap().is_empty());
    }
}

//! The evaluator of plain MLPs (a chain of `Gemm` layers with `Relu` between them, as the
//! trainer exports and `docs/model.md` describes), which skips the zero inputs of every
//! layer: the server's for such files (beside tract, which runs every other graph) and the
//! trainer's, which runs its networks through [`forward`] as they learn.
//!
//! A feature row is mostly zeros (the one-hot planes: about 260 of the `board` layout's
//! 2,429 values are non-zero) and so is a layer after `Relu` (about half), so the layer
//! `y = b + Σ_j x_j W_j` summed over the non-zero `x_j` only does a tenth of the first
//! layer's multiplications and half of the next. A loaded network is folded first
//! ([`SparseMlp::fold_on_board`]), and inputs whose weights are all 0 are never read: that
//! leaves out the `on_board` plane, nearly half of a row's non-zero values. tract
//! multiplies every zero, and at batch 1 reads every weight of the file for each row. The sum runs over `j` in order with one
//! rounding per multiply and per add, the same on every machine (the AVX-512 and AVX2 paths only do
//! 16 or 8 outputs at a time, no fused multiply-add); it differs from tract's blocked kernels only
//! in rounding. [`crate::Policy`] uses it only after checking it against tract on sample
//! rows, and only for files whose weights are all finite (a zero times an infinite weight
//! is NaN in tract and skipped here).

use tract_onnx::pb;

/// One `Gemm` layer: `y = b + x W`, `W` stored input-major (row `j` is what input `j`
/// adds to every output), then `Relu` when `relu`.
#[derive(Debug)]
struct Layer {
    d_in: usize,
    d_out: usize,
    weight: LineAligned,
    bias: Vec<f32>,
    relu: bool,
}

impl Layer {
    fn view(&self) -> LayerRef<'_> {
        LayerRef {
            weight: self.weight.values(),
            bias: &self.bias,
            relu: self.relu,
        }
    }
}

/// Floats stored from a 64-byte boundary (a cache line), so that where a layer's width is
/// a multiple of 16 every block of every weight row starts on a line and no vector load
/// straddles two: loads that did made the first layer about half as fast.
#[derive(Debug)]
struct LineAligned {
    storage: Vec<f32>,
    /// Where the values start in `storage` (the padding before the boundary is zeros).
    start: usize,
}

impl LineAligned {
    const LINE: usize = 64;

    fn new(values: &[f32]) -> LineAligned {
        let spare = Self::LINE / std::mem::size_of::<f32>() - 1;
        let mut storage: Vec<f32> = Vec::with_capacity(values.len() + spare);
        // The buffer never grows, so the boundary found now stays where it is.
        let start = storage.as_ptr().align_offset(Self::LINE).min(spare);
        storage.resize(start, 0.0);
        storage.extend_from_slice(values);
        LineAligned { storage, start }
    }

    fn values(&self) -> &[f32] {
        &self.storage[self.start..]
    }

    fn values_mut(&mut self) -> &mut [f32] {
        &mut self.storage[self.start..]
    }
}

/// A chain of layers from the model's input to one of its outputs.
#[derive(Debug)]
pub struct SparseMlp {
    layers: Vec<Layer>,
    /// Per input: whether its first-layer weights are all 0, so that it adds nothing to any
    /// sum and is never read (the `on_board` plane of a folded network: half the non-zero
    /// values of a row).
    unread: Vec<bool>,
}

impl SparseMlp {
    /// The chain that computes graph output `output` from the single graph input, if the
    /// graph computes it that way: `Gemm` (alpha 1, beta 1, `A` not transposed, `B` and `C`
    /// initializers, every weight finite) and `Relu` nodes only. `None` for anything else
    /// (the policy is then run by tract alone).
    pub fn from_graph(graph: &pb::GraphProto, output: &str, d_in: usize) -> Option<SparseMlp> {
        let init = |name: &str| graph.initializer.iter().find(|t| t.name == name);
        let producer = |name: &str| {
            let mut found = graph
                .node
                .iter()
                .filter(|n| n.output.iter().any(|o| o == name));
            let node = found.next()?;
            found.next().is_none().then_some(node)
        };
        let inputs: Vec<&str> = graph
            .input
            .iter()
            .map(|i| i.name.as_str())
            .filter(|n| init(n).is_none())
            .collect();
        let [input] = inputs[..] else { return None };
        // Walk back from the output: Gemm, then optionally Relu before it, and so on.
        let mut layers = Vec::new();
        let mut at = output;
        let mut relu_after = false;
        while at != input {
            let node = producer(at)?;
            match node.op_type.as_str() {
                "Relu" if !relu_after && node.input.len() == 1 => {
                    relu_after = true;
                    at = &node.input[0];
                }
                "Gemm" if node.input.len() == 3 && node.output.len() == 1 => {
                    let layer = gemm(node, init(&node.input[1])?, init(&node.input[2])?)?;
                    layers.push(Layer {
                        relu: relu_after,
                        ..layer
                    });
                    relu_after = false;
                    at = &node.input[0];
                }
                _ => return None,
            }
        }
        if relu_after || layers.is_empty() {
            return None;
        }
        layers.reverse();
        let widths_chain = layers.windows(2).all(|w| w[0].d_out == w[1].d_in);
        (layers[0].d_in == d_in && widths_chain).then(|| SparseMlp::new(layers))
    }

    fn new(layers: Vec<Layer>) -> SparseMlp {
        let first = &layers[0];
        let unread = first
            .weight
            .values()
            .chunks_exact(first.d_out)
            .map(|row| row.iter().all(|&w| w == 0.0))
            .collect();
        SparseMlp { layers, unread }
    }

    /// The same network with its `on_board` weights folded into the cell planes'
    /// ([`features::fold_on_board`]): it no longer reads the plane. For a network of
    /// `layout`'s rows only; one that was folded already (as the trainer exports them)
    /// comes back as it was.
    pub fn fold_on_board(self, layout: features::Layout) -> SparseMlp {
        let mut layers = self.layers;
        let first = &mut layers[0];
        features::fold_on_board(layout, first.weight.values_mut(), first.d_out);
        SparseMlp::new(layers)
    }

    /// The width of the last layer.
    pub fn outputs(&self) -> usize {
        self.layers.last().map_or(0, |l| l.d_out)
    }

    /// The outputs of each row of `rows` (rows of the input width, back to back), appended
    /// to `out` row after row.
    pub fn run(&self, rows: &[f32], out: &mut Vec<f32>) {
        let d_in = self.layers[0].d_in;
        let n = self.outputs();
        out.reserve(rows.len() / d_in * n);
        SPACE.with_borrow_mut(|(scratch, input)| {
            for row in rows.chunks_exact(d_in) {
                let start = out.len();
                out.resize(start + n, 0.0);
                input.clear();
                for_each_nonzero(row, 0, |j, v| {
                    if !self.unread[j] {
                        input.push((j, v));
                    }
                });
                forward(
                    self.layers.iter().map(Layer::view),
                    input.iter().copied(),
                    scratch,
                    &mut out[start..],
                );
            }
        });
    }
}

thread_local! {
    /// Each thread's space for [`SparseMlp::run`]: the layers' activations and the row's
    /// non-zero inputs, kept between calls so that scoring a request's row on a server
    /// worker allocates nothing once warm (it grew a dozen vectors per row before).
    static SPACE: std::cell::RefCell<(Scratch, Vec<(usize, f32)>)> = Default::default();
}

/// One layer's parameters as [`forward`] reads them, borrowed from whoever owns them (a
/// loaded file here, the trainer's networks as they learn): `weight` input-major
/// (`[d_in, d_out]`, row `j` is what input `j` adds to every output), `bias` `[d_out]`,
/// and whether `Relu` follows.
#[derive(Clone, Copy, Debug)]
pub struct LayerRef<'a> {
    pub weight: &'a [f32],
    pub bias: &'a [f32],
    pub relu: bool,
}

/// Reusable space for [`forward`], so that evaluating a row allocates nothing once warm.
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    a: Vec<f32>,
    b: Vec<f32>,
    nz: Vec<(usize, f32)>,
}

/// The outputs of the chain `layers` for one input row given by its non-zero values
/// (`(index, value)` pairs, in any order), written into `out` (the last layer's width).
/// Every layer sums only the weight rows of its non-zero inputs. The one evaluator of
/// plain MLPs: [`SparseMlp`] for the server and the trainer's rollouts and measurements
/// both call it, so a policy scores a row the same while it trains and once it is served.
pub fn forward<'a>(
    layers: impl IntoIterator<Item = LayerRef<'a>>,
    input: impl IntoIterator<Item = (usize, f32)>,
    scratch: &mut Scratch,
    out: &mut [f32],
) {
    let Scratch { a, b, nz } = scratch;
    nz.clear();
    nz.extend(input);
    let wide = Width::detect();
    let mut first = true;
    for layer in layers {
        if !first {
            nz.clear();
            for_each_nonzero(a, 0, |j, v| nz.push((j, v)));
        }
        first = false;
        b.clear();
        b.resize(layer.bias.len(), 0.0);
        wide.sum(layer, nz, b);
        std::mem::swap(a, b);
    }
    out.copy_from_slice(&a[..out.len()]);
}

/// Calls `visit(base + j, v)` for each value `v` of `dense` (at `j`) that is not 0, in
/// order. Rows and hidden activations are mostly zeros, so each run of 16 values becomes a
/// bit mask of its non-zero ones (one vector comparison) and only the set bits are visited:
/// several times faster than testing value by value. Always inlined, so that the callers
/// built for wider vectors compare with them.
#[inline(always)]
pub fn for_each_nonzero(dense: &[f32], base: usize, mut visit: impl FnMut(usize, f32)) {
    let chunks = dense.chunks_exact(16);
    let tail = chunks.remainder();
    for (k, chunk) in chunks.enumerate() {
        let mut mask = chunk
            .iter()
            .enumerate()
            .fold(0u32, |m, (j, &v)| m | (((v != 0.0) as u32) << j));
        while mask != 0 {
            let j = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            visit(base + k * 16 + j, chunk[j]);
        }
    }
    let at = base + dense.len() - tail.len();
    for (j, &v) in tail.iter().enumerate() {
        if v != 0.0 {
            visit(at + j, v);
        }
    }
}

/// Outputs summed at a time: one block's sums stay in registers while the non-zero inputs
/// stream their weights past them.
const BLOCK: usize = 64;

/// The widest vector instructions this CPU runs, chosen at run time for the loops built
/// once per width (these sums, and the trainer's update). A wide width is chosen only with
/// fused multiply-add as well (every CPU with AVX2 has had it), so loops that fuse may
/// enable `fma` beside it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Width {
    Baseline,
    /// AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// AVX-512 (foundation) and FMA.
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Width {
    /// This CPU's widest.
    pub fn detect() -> Width {
        #[cfg(target_arch = "x86_64")]
        {
            let fma = std::arch::is_x86_feature_detected!("fma");
            if fma && std::arch::is_x86_feature_detected!("avx512f") {
                return Width::Avx512;
            }
            if fma && std::arch::is_x86_feature_detected!("avx2") {
                return Width::Avx2;
            }
        }
        Width::Baseline
    }

    /// `y = b + Σ_{(j, v) ∈ nz} v W_j`, then `Relu` if the layer has it.
    fn sum(self, layer: LayerRef, nz: &[(usize, f32)], y: &mut [f32]) {
        match self {
            Width::Baseline => sum(layer, nz, y),
            // SAFETY: `detect` chose these only where the CPU has the feature.
            #[cfg(target_arch = "x86_64")]
            Width::Avx2 => unsafe { sum_avx2(layer, nz, y) },
            #[cfg(target_arch = "x86_64")]
            Width::Avx512 => unsafe { sum_avx512(layer, nz, y) },
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn sum_avx512(layer: LayerRef, nz: &[(usize, f32)], y: &mut [f32]) {
    sum(layer, nz, y);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sum_avx2(layer: LayerRef, nz: &[(usize, f32)], y: &mut [f32]) {
    sum(layer, nz, y);
}

/// The loop every width compiles (inlined into the wider ones, which vectorize it). The
/// sum runs over `nz` in order with one rounding per multiply and per add (no fused
/// multiply-add), so every width gives the same bits.
#[inline(always)]
fn sum(layer: LayerRef, nz: &[(usize, f32)], y: &mut [f32]) {
    let d_out = layer.bias.len();
    let full = d_out / BLOCK * BLOCK;
    for o in (0..full).step_by(BLOCK) {
        let mut acc: [f32; BLOCK] = layer.bias[o..o + BLOCK].try_into().expect("a block");
        for &(j, v) in nz {
            let start = j * d_out + o;
            let w: &[f32; BLOCK] = layer.weight[start..start + BLOCK]
                .try_into()
                .expect("a block");
            for (a, &wv) in acc.iter_mut().zip(w) {
                *a += v * wv;
            }
        }
        y[o..o + BLOCK].copy_from_slice(&acc);
    }
    // The outputs past the last whole block (all of a narrow layer's).
    let rest = &mut y[full..];
    rest.copy_from_slice(&layer.bias[full..]);
    for &(j, v) in nz {
        let w = &layer.weight[j * d_out + full..(j + 1) * d_out];
        for (a, &wv) in rest.iter_mut().zip(w) {
            *a += v * wv;
        }
    }
    if layer.relu {
        for a in y.iter_mut() {
            *a = a.max(0.0);
        }
    }
}

/// The layer of `Gemm` node `node` with weight `b` and bias `c`, if it is one this module
/// computes exactly.
fn gemm(node: &pb::NodeProto, b: &pb::TensorProto, c: &pb::TensorProto) -> Option<Layer> {
    let attr = |name: &str| node.attribute.iter().find(|a| a.name == name);
    let float_is = |name: &str, want: f32| attr(name).is_none_or(|a| a.f == want);
    let int_of = |name: &str| attr(name).map_or(0, |a| a.i);
    if !float_is("alpha", 1.0) || !float_is("beta", 1.0) || int_of("transA") != 0 {
        return None;
    }
    let trans_b = match int_of("transB") {
        0 => false,
        1 => true,
        _ => return None,
    };
    let [rows, cols] = b.dims[..] else {
        return None;
    };
    let (rows, cols) = (usize::try_from(rows).ok()?, usize::try_from(cols).ok()?);
    let stored = floats(b)?;
    let (d_in, d_out) = if trans_b { (cols, rows) } else { (rows, cols) };
    if stored.len() != d_in * d_out || d_in == 0 || d_out == 0 {
        return None;
    }
    let weight = if trans_b {
        // Stored [out, in]: transpose to input-major.
        let mut w = vec![0.0; d_in * d_out];
        for (o, row) in stored.chunks_exact(d_in).enumerate() {
            for (j, &v) in row.iter().enumerate() {
                w[j * d_out + o] = v;
            }
        }
        w
    } else {
        stored
    };
    // The bias broadcasts only as [out] or [1, out] here.
    let bias_shape_ok = matches!(c.dims[..], [n] | [1, n] if n == d_out as i64);
    let bias = floats(c)?;
    if !bias_shape_ok || bias.len() != d_out {
        return None;
    }
    let finite = weight.iter().chain(&bias).all(|v| v.is_finite());
    finite.then_some(Layer {
        d_in,
        d_out,
        weight: LineAligned::new(&weight),
        bias,
        relu: false,
    })
}

/// The float32 values of an initializer (raw little-endian bytes or `float_data`).
fn floats(t: &pb::TensorProto) -> Option<Vec<f32>> {
    let external = pb::tensor_proto::DataLocation::External as i32;
    if t.data_type != pb::tensor_proto::DataType::Float as i32
        || t.data_location == Some(external)
        || t.segment.is_some()
    {
        return None;
    }
    if !t.raw_data.is_empty() {
        let bytes = t.raw_data.chunks_exact(4);
        if !bytes.remainder().is_empty() {
            return None;
        }
        return Some(
            bytes
                .map(|b| f32::from_le_bytes(b.try_into().expect("4 bytes")))
                .collect(),
        );
    }
    Some(t.float_data.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nonzeros_are_visited_in_order_whatever_the_length() {
        // Every length around the 16-value runs, zeros (negative ones too), NaN, tiny values.
        let pattern = [
            0.0,
            1.0,
            -0.0,
            0.5,
            0.0,
            0.0,
            f32::NAN,
            1e-30,
            0.0,
            -2.0,
            0.0,
        ];
        for len in 0..50 {
            let dense: Vec<f32> = (0..len).map(|i| pattern[(i * 7) % pattern.len()]).collect();
            let mut got = Vec::new();
            for_each_nonzero(&dense, 100, |j, v| got.push((j, v.to_bits())));
            let want: Vec<(usize, u32)> = dense
                .iter()
                .enumerate()
                .filter(|(_, &v)| v != 0.0)
                .map(|(j, &v)| (100 + j, v.to_bits()))
                .collect();
            assert_eq!(got, want, "length {len}");
        }
    }

    fn tensor(name: &str, dims: &[i64], values: &[f32]) -> pb::TensorProto {
        pb::TensorProto {
            name: name.into(),
            dims: dims.to_vec(),
            data_type: pb::tensor_proto::DataType::Float as i32,
            raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
            ..Default::default()
        }
    }

    fn node(op: &str, inputs: &[&str], output: &str) -> pb::NodeProto {
        pb::NodeProto {
            op_type: op.into(),
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![output.into()],
            ..Default::default()
        }
    }

    /// `x (3) -> Gemm 3x4 -> Relu -> Gemm 4x2 (stored transposed) -> out`.
    fn graph(w0: Vec<f32>) -> pb::GraphProto {
        let w1: Vec<f32> = (0..8).map(|i| i as f32 * 0.25 - 1.0).collect();
        let mut second = node("Gemm", &["h", "w1", "b1"], "out");
        second.attribute.push(pb::AttributeProto {
            name: "transB".into(),
            i: 1,
            ..Default::default()
        });
        pb::GraphProto {
            input: vec![pb::ValueInfoProto {
                name: "x".into(),
                ..Default::default()
            }],
            node: vec![
                node("Gemm", &["x", "w0", "b0"], "g"),
                node("Relu", &["g"], "h"),
                second,
            ],
            initializer: vec![
                tensor("w0", &[3, 4], &w0),
                tensor("b0", &[4], &[0.5, -0.5, 0.0, 1.0]),
                tensor("w1", &[2, 4], &w1),
                tensor("b1", &[2], &[0.1, 0.2]),
            ],
            ..Default::default()
        }
    }

    #[test]
    fn an_mlp_chain_gives_the_dense_computation() {
        let w0: Vec<f32> = (0..12).map(|i| (i as f32 - 5.0) * 0.3).collect();
        let mlp = SparseMlp::from_graph(&graph(w0.clone()), "out", 3).expect("an MLP");
        assert_eq!(mlp.outputs(), 2);
        let rows = [1.0, 0.0, -2.0, 0.0, 0.0, 0.0];
        let mut out = Vec::new();
        mlp.run(&rows, &mut out);
        let b0 = [0.5, -0.5, 0.0, 1.0];
        let w1: Vec<f64> = (0..8).map(|i| i as f64 * 0.25 - 1.0).collect();
        for (r, row) in rows.chunks(3).enumerate() {
            let h: Vec<f64> = (0..4)
                .map(|o| {
                    let s: f64 = (0..3).map(|j| row[j] as f64 * w0[j * 4 + o] as f64).sum();
                    (s + b0[o]).max(0.0)
                })
                .collect();
            for o in 0..2 {
                let want = [0.1, 0.2][o] + (0..4).map(|j| h[j] * w1[o * 4 + j]).sum::<f64>();
                assert!((out[r * 2 + o] as f64 - want).abs() < 1e-5, "{out:?}");
            }
        }
    }

    /// Weights from a small generator (a test needs no crate for it).
    fn values(n: usize, seed: u64) -> Vec<f32> {
        let mut x = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        (0..n)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                (x % 2001) as f32 / 1000.0 - 1.0
            })
            .collect()
    }

    fn layer(d_in: usize, d_out: usize, relu: bool, seed: u64) -> Layer {
        Layer {
            d_in,
            d_out,
            weight: LineAligned::new(&values(d_in * d_out, seed)),
            bias: values(d_out, seed + 1),
            relu,
        }
    }

    #[test]
    fn rows_score_alone_as_in_a_batch_and_as_the_dense_sums() {
        // Widths with whole blocks and a rest (150 = 2 × 64 + 22), rows with different
        // non-zero inputs, one of them all zeros.
        let mlp = SparseMlp::new(vec![
            layer(300, 150, true, 1),
            layer(150, 70, true, 2),
            layer(70, 6, false, 3),
        ]);
        for l in &mlp.layers {
            assert_eq!(l.weight.values().as_ptr() as usize % 64, 0, "on a line");
        }
        let noise = values(300 * 9, 4);
        let rows: Vec<f32> = (0..9 * 300)
            .map(|i| {
                let (r, j) = (i / 300, i % 300);
                let on = j % 7 == 0 || (j + r) % 11 == 0;
                if r == 5 || !on {
                    0.0
                } else {
                    noise[i]
                }
            })
            .collect();
        let mut batch = Vec::new();
        mlp.run(&rows, &mut batch);
        assert_eq!(batch.len(), 9 * 6);
        let mut scratch = Scratch::default();
        for (r, row) in rows.chunks_exact(300).enumerate() {
            let mut alone = vec![0.0; 6];
            let input = row.iter().enumerate().filter(|(_, &v)| v != 0.0);
            forward(
                mlp.layers.iter().map(Layer::view),
                input.map(|(j, &v)| (j, v)),
                &mut scratch,
                &mut alone,
            );
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&batch[r * 6..(r + 1) * 6]), bits(&alone), "row {r}");
            // And the sums are the network's: every layer dense, in f64.
            let mut x: Vec<f64> = row.iter().map(|&v| v as f64).collect();
            for l in &mlp.layers {
                x = (0..l.d_out)
                    .map(|o| {
                        let s = l.bias[o] as f64
                            + (0..l.d_in)
                                .map(|j| x[j] * l.weight.values()[j * l.d_out + o] as f64)
                                .sum::<f64>();
                        if l.relu {
                            s.max(0.0)
                        } else {
                            s
                        }
                    })
                    .collect();
            }
            for (got, want) in alone.iter().zip(&x) {
                assert!(
                    (*got as f64 - want).abs() < 1e-3 * want.abs().max(1.0),
                    "row {r}"
                );
            }
        }
    }

    #[test]
    fn a_folded_network_reads_no_on_board_value_and_scores_rows_as_before() {
        let layout = features::Layout::Board;
        let n = layout.row_len();
        let mlp = || SparseMlp::new(vec![layer(n, 70, true, 5), layer(70, 6, false, 6)]);
        let plain = mlp();
        assert!(plain.unread.iter().all(|&u| !u), "random weights: all read");
        let folded = mlp().fold_on_board(layout);
        let on_board = layout.plane_inputs(features::ON_BOARD_PLANE);
        for (j, &unread) in folded.unread.iter().enumerate() {
            assert_eq!(unread, on_board.contains(&j), "input {j}");
        }
        let rows = crate::sample_rows(layout, 8);
        let score = |m: &SparseMlp| {
            let mut out = Vec::new();
            m.run(&rows, &mut out);
            out
        };
        let (before, after) = (score(&plain), score(&folded));
        assert_eq!(before.len(), 8 * 6);
        for (b, a) in before.iter().zip(&after) {
            assert!(
                (b - a).abs() <= 1e-4 * b.abs().max(1.0),
                "{b} folded to {a}"
            );
        }
        // Folding a folded network changes no bit: what it skips adds nothing.
        let twice = mlp().fold_on_board(layout).fold_on_board(layout);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&score(&twice)), bits(&after));
        // And what it marks unread it does not read: skipping an input that is read (a
        // cell plane's, non-zero on every row) changes the scores.
        let mut blind = mlp().fold_on_board(layout);
        let read = (0..n).find(|&j| (0..8).all(|r| rows[r * n + j] != 0.0));
        blind.unread[read.expect("an input non-zero on every sample row")] = true;
        assert_ne!(bits(&score(&blind)), bits(&after));
    }

    #[test]
    fn other_graphs_and_non_finite_weights_are_left_to_tract() {
        let w0 = vec![0.5; 12];
        assert!(SparseMlp::from_graph(&graph(w0.clone()), "g", 4).is_none());
        assert!(SparseMlp::from_graph(&graph(w0.clone()), "nowhere", 3).is_none());
        let mut scaled = graph(w0.clone());
        scaled.node[0].attribute.push(pb::AttributeProto {
            name: "alpha".into(),
            f: 2.0,
            ..Default::default()
        });
        assert!(SparseMlp::from_graph(&scaled, "out", 3).is_none());
        let mut sigmoid = graph(w0.clone());
        sigmoid.node[1].op_type = "Sigmoid".into();
        assert!(SparseMlp::from_graph(&sigmoid, "out", 3).is_none());
        let mut nan = w0;
        nan[3] = f32::NAN;
        assert!(SparseMlp::from_graph(&graph(nan), "out", 3).is_none());
    }
}

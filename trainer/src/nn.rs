//! The networks' training arithmetic, written out instead of taken from a tensor library:
//! batched forward and backward passes of a [`DenseMlp`] over sparse input rows, the
//! minibatch's rows shared between threads, and Adam.
//!
//! A feature row has one to two hundred non-zero values of its 1,644 (mostly one-hot planes
//! of a 9×9 window; fewer once `on_board` is folded away), so a dense library spends most
//! of an update multiplying zeros in the first layer. Here the first layer's forward pass
//! sums the weight rows of the non-zero inputs only, its backward pass touches only those
//! weight rows, and no gradient of the input is formed. The hidden activations are about
//! half zeros after ReLU; their rows are skipped as well. The function is the same MLP: the
//! ONNX contract (`docs/model.md`) is unchanged.
//!
//! The loops are written once and compiled three times: with AVX-512 or AVX2, and FMA, where
//! the CPU has them (chosen at run time), and for the baseline target otherwise.

use crate::model::{Dense, DenseMlp, SparseRow};
use crate::store::RowStore;
pub use policy::sparse::Scratch;
use policy::sparse::{LayerRef, Width};
use rand::Rng;

/// Adam's constants (burn's defaults, which the earlier trainer used: ε is added to
/// `√v̂`'s bias-corrected form, as there).
pub const BETA1: f32 = 0.9;
pub const BETA2: f32 = 0.999;
pub const EPSILON: f32 = 1e-5;

impl DenseMlp {
    /// A new MLP `widths[0] → … → widths[last]` (ReLU between layers), each weight and bias
    /// drawn uniformly from `±1/√fan_in` (the usual default of `Linear` layers).
    pub fn init(widths: &[usize], rng: &mut impl Rng) -> DenseMlp {
        let layers = widths
            .windows(2)
            .map(|w| {
                let (d_in, d_out) = (w[0], w[1]);
                let bound = 1.0 / (d_in as f32).sqrt();
                let mut draw = |n: usize| -> Vec<f32> {
                    (0..n).map(|_| rng.random_range(-bound..bound)).collect()
                };
                Dense {
                    d_in,
                    d_out,
                    weight: draw(d_in * d_out),
                    bias: draw(d_out),
                }
            })
            .collect();
        DenseMlp { layers }
    }

    /// An MLP of the same shape with every value 0 (gradients, Adam's moments).
    pub fn zeros_like(&self) -> DenseMlp {
        DenseMlp {
            layers: self
                .layers
                .iter()
                .map(|l| Dense {
                    d_in: l.d_in,
                    d_out: l.d_out,
                    weight: vec![0.0; l.weight.len()],
                    bias: vec![0.0; l.bias.len()],
                })
                .collect(),
        }
    }

    /// Widths `[inputs, hidden..., outputs]`.
    pub fn widths(&self) -> Vec<usize> {
        let mut w: Vec<usize> = self.layers.iter().map(|l| l.d_in).collect();
        w.push(self.outputs());
        w
    }

    /// Every parameter tensor (each layer's weight, then its bias).
    fn tensors_mut(&mut self) -> impl Iterator<Item = &mut Vec<f32>> {
        self.layers
            .iter_mut()
            .flat_map(|l| [&mut l.weight, &mut l.bias])
    }

    fn tensors(&self) -> impl Iterator<Item = &Vec<f32>> {
        self.layers.iter().flat_map(|l| [&l.weight, &l.bias])
    }

    /// The outputs for one sparse row (`index`, `value`), written into `out` (`outputs()`
    /// values), by the evaluator the server runs exported files with
    /// ([`policy::sparse::forward`]), so a row scores the same in training and in play.
    pub fn forward(&self, index: &[u16], value: &[f32], scratch: &mut Scratch, out: &mut [f32]) {
        let last = self.layers.len().saturating_sub(1);
        let layers = self.layers.iter().enumerate().map(|(i, l)| LayerRef {
            weight: &l.weight,
            bias: &l.bias,
            relu: i < last,
        });
        let input = index.iter().zip(value).map(|(&i, &v)| (i as usize, v));
        policy::sparse::forward(layers, input, scratch, out);
    }

    /// The outputs for one dense row (a convenience for tests and tools).
    pub fn forward_dense(&self, row: &[f32]) -> Vec<f32> {
        let mut sparse = SparseRow::default();
        sparse.set(row);
        let mut out = vec![0.0; self.outputs()];
        self.forward(
            &sparse.index,
            &sparse.value,
            &mut Scratch::default(),
            &mut out,
        );
        out
    }

    /// Sets every value to 0, keeping the storage.
    fn clear(&mut self) {
        for t in self.tensors_mut() {
            t.fill(0.0);
        }
    }

    /// Adds `other` (of the same shape) into this one.
    fn add(&mut self, other: &DenseMlp) {
        for (a, b) in self.tensors_mut().zip(other.tensors()) {
            for (x, y) in a.iter_mut().zip(b) {
                *x += y;
            }
        }
    }

    /// The element-wise mean of networks of one shape: stochastic weight averaging of a
    /// run's last checkpoints (`trainer average`). An error names the first network whose
    /// widths differ from the first's.
    pub fn mean(nets: &[DenseMlp]) -> Result<DenseMlp, String> {
        let (first, rest) = nets.split_first().ok_or("no networks to average")?;
        let mut sum = first.clone();
        for (i, n) in rest.iter().enumerate() {
            if n.widths() != first.widths() {
                return Err(format!(
                    "network {} has layers of widths {:?}, the first {:?}",
                    i + 1,
                    n.widths(),
                    first.widths()
                ));
            }
            sum.add(n);
        }
        let scale = 1.0 / nets.len() as f32;
        for t in sum.tensors_mut() {
            t.iter_mut().for_each(|v| *v *= scale);
        }
        Ok(sum)
    }
}

/// The activations of one forward pass over a slice of a minibatch, kept for the backward
/// pass, and its scratch: reused from step to step so that steps allocate nothing.
#[derive(Clone, Debug, Default)]
pub struct Tape {
    /// Per layer, its outputs for every row (`[rows, d_out]`): after ReLU for the hidden
    /// layers, raw for the last (the network's outputs).
    outs: Vec<Vec<f32>>,
    /// Gradients of the current layer's outputs, and of the layer's below.
    d_cur: Vec<f32>,
    d_prev: Vec<f32>,
    /// The non-zero activations of the row being summed.
    nz: Vec<(usize, f32)>,
}

impl Tape {
    /// The network's outputs of the last forward pass, `[rows, outputs]` back to back.
    pub fn outputs(&self) -> &[f32] {
        self.outs.last().map_or(&[], |o| o.as_slice())
    }
}

/// One thread's share of a minibatch step: its tape and the gradients of its rows.
#[derive(Clone, Debug)]
pub struct Worker {
    tape: Tape,
    grads: DenseMlp,
}

/// The gradient of a loss with respect to the network's outputs, for a slice of a
/// minibatch: called with the slice's offset in the minibatch, the outputs of its rows
/// (`[rows, outputs]`), and where to write `∂loss/∂outputs` (same shape). It returns the
/// slice's statistics, which are summed over the slices.
pub trait Loss<S>: Sync {
    fn gradient(&self, offset: usize, outputs: &[f32], d_outputs: &mut [f32]) -> S;
}

impl<S, F: Fn(usize, &[f32], &mut [f32]) -> S + Sync> Loss<S> for F {
    fn gradient(&self, offset: usize, outputs: &[f32], d_outputs: &mut [f32]) -> S {
        self(offset, outputs, d_outputs)
    }
}

/// A network's training state: its weights, one [`Worker`] per thread, and Adam's moments.
#[derive(Clone, Debug)]
pub struct Trainable {
    pub net: DenseMlp,
    workers: Vec<Worker>,
    pub adam: Adam,
}

impl Trainable {
    /// `net`, trained on `threads` threads (at least one), with fresh optimizer moments.
    pub fn new(net: DenseMlp, threads: usize) -> Trainable {
        let workers = (0..threads.max(1))
            .map(|_| Worker {
                tape: Tape::default(),
                grads: net.zeros_like(),
            })
            .collect();
        Trainable {
            adam: Adam::new(&net),
            net,
            workers,
        }
    }

    /// Forgets the optimizer's moments (after imitation, before RL).
    pub fn reset_optimizer(&mut self) {
        self.adam = Adam::new(&self.net);
    }

    /// One gradient step of `loss` over minibatch `idx` of `rows`: its rows are split
    /// between the workers' threads, their gradients summed, then each tensor's gradient
    /// is clipped to norm `max_norm` (0: no clip) and Adam steps with rate `lr`. Returns the
    /// sum of the slices' statistics.
    pub fn step<S: Send + std::iter::Sum<S>>(
        &mut self,
        rows: &RowStore,
        idx: &[usize],
        loss: &impl Loss<S>,
        lr: f32,
        max_norm: f32,
    ) -> S {
        let stats = self.gradients(rows, idx, loss);
        let (first, rest) = self.workers.split_first_mut().expect("one worker at least");
        for w in rest.iter() {
            first.grads.add(&w.grads);
        }
        self.adam
            .step(&mut self.net, &mut first.grads, lr, max_norm);
        stats
    }

    /// The gradients of `loss` over `idx`, left in the workers (one share each).
    fn gradients<S: Send + std::iter::Sum<S>>(
        &mut self,
        rows: &RowStore,
        idx: &[usize],
        loss: &impl Loss<S>,
    ) -> S {
        let share = idx.len().div_ceil(self.workers.len()).max(1);
        let net = &self.net;
        let work = |(k, w): (usize, &mut Worker)| -> S {
            let offset = (k * share).min(idx.len());
            let part = &idx[offset..(offset + share).min(idx.len())];
            w.grads.clear();
            forward(net, rows, part, &mut w.tape);
            let outputs = net.outputs();
            let tape = &mut w.tape;
            tape.d_cur.clear();
            tape.d_cur.resize(part.len() * outputs, 0.0);
            let out = tape.outs.last().map_or(&[][..], |o| o.as_slice());
            let stats = loss.gradient(offset, out, &mut tape.d_cur);
            backward(net, rows, part, tape, &mut w.grads);
            stats
        };
        let mut workers = self.workers.iter_mut().enumerate();
        let first = workers.next().expect("one worker at least");
        std::thread::scope(|scope| {
            let others: Vec<_> = workers.map(|w| scope.spawn(move || work(w))).collect();
            let mine = work(first);
            std::iter::once(mine)
                .chain(
                    others
                        .into_iter()
                        .map(|h| h.join().expect("a gradient worker does not panic")),
                )
                .sum()
        })
    }
}

/// Adam's moments of one network and its step count.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    pub m: DenseMlp,
    pub v: DenseMlp,
    pub steps: u64,
}

impl Adam {
    /// Fresh moments for `net`.
    pub fn new(net: &DenseMlp) -> Adam {
        Adam {
            m: net.zeros_like(),
            v: net.zeros_like(),
            steps: 0,
        }
    }

    /// One step of `net` along `grads` (clipped in place first, each tensor to norm
    /// `max_norm` on its own, as burn's norm clipping does; 0: no clip).
    pub fn step(&mut self, net: &mut DenseMlp, grads: &mut DenseMlp, lr: f32, max_norm: f32) {
        self.steps += 1;
        let t = self.steps.min(i32::MAX as u64) as i32;
        let correction2 = (1.0 - BETA2.powi(t)).sqrt();
        let factor = lr * correction2 / (1.0 - BETA1.powi(t));
        let eps = EPSILON * correction2;
        let tensors = net
            .tensors_mut()
            .zip(grads.tensors_mut())
            .zip(self.m.tensors_mut().zip(self.v.tensors_mut()));
        for ((p, g), (m, v)) in tensors {
            if max_norm > 0.0 {
                let norm = g.iter().map(|x| x * x).sum::<f32>().sqrt();
                let coef = (max_norm / (norm + f32::MIN_POSITIVE)).min(1.0);
                if coef < 1.0 {
                    g.iter_mut().for_each(|x| *x *= coef);
                }
            }
            for (((p, &g), m), v) in p.iter_mut().zip(g.iter()).zip(m.iter_mut()).zip(v) {
                *m = BETA1 * *m + (1.0 - BETA1) * g;
                *v = BETA2 * *v + (1.0 - BETA2) * g * g;
                *p -= factor * *m / (v.sqrt() + eps);
            }
        }
    }
}

/// The outputs of `net` for rows `idx` of `rows`, kept in `tape` (see [`Tape::outputs`]).
pub fn forward(net: &DenseMlp, rows: &RowStore, idx: &[usize], tape: &mut Tape) {
    match Width::detect() {
        Width::Baseline => forward_in::<false>(net, rows, idx, tape),
        // SAFETY: `detect` chose these only where the CPU has the features.
        #[cfg(target_arch = "x86_64")]
        Width::Avx2 => unsafe { forward_avx2(net, rows, idx, tape) },
        #[cfg(target_arch = "x86_64")]
        Width::Avx512 => unsafe { forward_avx512(net, rows, idx, tape) },
    }
}

/// Accumulates into `grads` the gradients of the loss whose output gradients are in
/// `tape.d_cur`, for the rows of the last [`forward`] on `tape`.
fn backward(net: &DenseMlp, rows: &RowStore, idx: &[usize], tape: &mut Tape, grads: &mut DenseMlp) {
    match Width::detect() {
        Width::Baseline => backward_in::<false>(net, rows, idx, tape, grads),
        // SAFETY: `detect` chose these only where the CPU has the features.
        #[cfg(target_arch = "x86_64")]
        Width::Avx2 => unsafe { backward_avx2(net, rows, idx, tape, grads) },
        #[cfg(target_arch = "x86_64")]
        Width::Avx512 => unsafe { backward_avx512(net, rows, idx, tape, grads) },
    }
}

/// The loop `$inner::<true>` built for AVX2 and for AVX-512 (each with FMA), as `$avx2` and
/// `$avx512`. Callers must check that the CPU has the features ([`Width::detect`]).
macro_rules! built_for_each_width {
    ($inner:ident => $avx2:ident, $avx512:ident($($arg:ident: $ty:ty),*)) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn $avx2($($arg: $ty),*) {
            $inner::<true>($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f,fma")]
        unsafe fn $avx512($($arg: $ty),*) {
            $inner::<true>($($arg),*)
        }
    };
}

built_for_each_width!(forward_in => forward_avx2, forward_avx512(
    net: &DenseMlp,
    rows: &RowStore,
    idx: &[usize],
    tape: &mut Tape
));
built_for_each_width!(backward_in => backward_avx2, backward_avx512(
    net: &DenseMlp,
    rows: &RowStore,
    idx: &[usize],
    tape: &mut Tape,
    grads: &mut DenseMlp
));

/// `y += a·x` (fused multiply-adds when `FMA`).
#[inline(always)]
fn axpy<const FMA: bool>(a: f32, x: &[f32], y: &mut [f32]) {
    for (y, &x) in y.iter_mut().zip(x) {
        *y = if FMA { a.mul_add(x, *y) } else { a * x + *y };
    }
}

/// `x·y`, summed in eight lanes so that the loop vectorizes.
#[inline(always)]
fn dot<const FMA: bool>(x: &[f32], y: &[f32]) -> f32 {
    let mut lanes = [0.0f32; 8];
    let (xc, yc) = (x.chunks_exact(8), y.chunks_exact(8));
    let tail: f32 = xc
        .remainder()
        .iter()
        .zip(yc.remainder())
        .map(|(a, b)| a * b)
        .sum();
    for (a, b) in xc.zip(yc) {
        for k in 0..8 {
            lanes[k] = if FMA {
                a[k].mul_add(b[k], lanes[k])
            } else {
                a[k] * b[k] + lanes[k]
            };
        }
    }
    lanes.iter().sum::<f32>() + tail
}

/// Rows ahead of the one being summed whose bytes are asked for early.
const PREFETCH_AHEAD: usize = 2;

/// Asks the CPU to start loading row `i` of `rows`. A minibatch's rows lie scattered over
/// the cycle's store, and waiting for each row's first bytes was a quarter of the first
/// layer's time.
#[inline(always)]
fn prefetch(rows: &RowStore, i: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let (index, value) = rows.row(i);
        // SAFETY: SSE is part of every x86-64 CPU, and a prefetch reads nothing (its
        // addresses lie inside the row's slices anyway).
        unsafe {
            for line in index.chunks(32) {
                _mm_prefetch::<_MM_HINT_T0>(line.as_ptr().cast());
            }
            for line in value.chunks(16) {
                _mm_prefetch::<_MM_HINT_T0>(line.as_ptr().cast());
            }
        }
    }
}

#[inline(always)]
fn relu(x: &mut [f32]) {
    for v in x {
        *v = v.max(0.0);
    }
}

/// Outputs handled at a time by [`sum_rows`] and [`scatter_rows`]: a block of sums or of
/// output gradients stays in registers while the inputs stream their weight rows past,
/// instead of being loaded and stored again for every input.
const BLOCK: usize = 64;

/// `y += Σ v W_i` over the inputs `(i, v)` of `inputs` (row `i` of `weight`, `y.len()`
/// wide): for each output the same multiply-adds in the same order as one [`axpy`] per
/// input, so the same bits.
#[inline(always)]
fn sum_rows<const FMA: bool>(
    weight: &[f32],
    inputs: impl Iterator<Item = (usize, f32)> + Clone,
    y: &mut [f32],
) {
    let d_out = y.len();
    let full = d_out / BLOCK * BLOCK;
    for o in (0..full).step_by(BLOCK) {
        let mut acc: [f32; BLOCK] = y[o..o + BLOCK].try_into().expect("a block");
        for (i, v) in inputs.clone() {
            axpy::<FMA>(v, &weight[i * d_out + o..i * d_out + o + BLOCK], &mut acc);
        }
        y[o..o + BLOCK].copy_from_slice(&acc);
    }
    if full < d_out {
        for (i, v) in inputs {
            axpy::<FMA>(
                v,
                &weight[i * d_out + full..(i + 1) * d_out],
                &mut y[full..],
            );
        }
    }
}

/// `G_i += v d` for the inputs `(i, v)` of `inputs` (row `i` of `grad`, `d.len()` wide):
/// the gradients of a layer's weights for one row, `d` held in registers a block at a
/// time; the same operations as one [`axpy`] per input.
#[inline(always)]
fn scatter_rows<const FMA: bool>(
    grad: &mut [f32],
    inputs: impl Iterator<Item = (usize, f32)> + Clone,
    d: &[f32],
) {
    let d_out = d.len();
    let full = d_out / BLOCK * BLOCK;
    for o in (0..full).step_by(BLOCK) {
        let block: [f32; BLOCK] = d[o..o + BLOCK].try_into().expect("a block");
        for (i, v) in inputs.clone() {
            axpy::<FMA>(v, &block, &mut grad[i * d_out + o..i * d_out + o + BLOCK]);
        }
    }
    if full < d_out {
        for (i, v) in inputs {
            axpy::<FMA>(v, &d[full..], &mut grad[i * d_out + full..(i + 1) * d_out]);
        }
    }
}

/// The non-zero activations `(k, h)` of `x`, into `nz` (reused).
#[inline(always)]
fn active(x: &[f32], nz: &mut Vec<(usize, f32)>) {
    nz.clear();
    policy::sparse::for_each_nonzero(x, 0, |k, h| nz.push((k, h)));
}

#[inline(always)]
fn forward_in<const FMA: bool>(net: &DenseMlp, rows: &RowStore, idx: &[usize], tape: &mut Tape) {
    let n = net.layers.len();
    tape.outs.resize_with(n, Vec::new);
    let nz = &mut tape.nz;
    for (l, layer) in net.layers.iter().enumerate() {
        let (below, here) = tape.outs.split_at_mut(l);
        let out = &mut here[0];
        out.clear();
        out.reserve(idx.len() * layer.d_out);
        for _ in 0..idx.len() {
            out.extend_from_slice(&layer.bias);
        }
        for (r, y) in out.chunks_exact_mut(layer.d_out).enumerate() {
            if l == 0 {
                if let Some(&ahead) = idx.get(r + PREFETCH_AHEAD) {
                    prefetch(rows, ahead);
                }
                let (index, value) = rows.row(idx[r]);
                let inputs = index.iter().zip(value).map(|(&i, &v)| (i as usize, v));
                sum_rows::<FMA>(&layer.weight, inputs, y);
            } else {
                active(&below[l - 1][r * layer.d_in..(r + 1) * layer.d_in], nz);
                sum_rows::<FMA>(&layer.weight, nz.iter().copied(), y);
            }
            if l + 1 < n {
                relu(y);
            }
        }
    }
}

#[inline(always)]
fn backward_in<const FMA: bool>(
    net: &DenseMlp,
    rows: &RowStore,
    idx: &[usize],
    tape: &mut Tape,
    grads: &mut DenseMlp,
) {
    let Tape {
        outs,
        d_cur,
        d_prev,
        nz,
    } = tape;
    for l in (0..net.layers.len()).rev() {
        let (layer, g) = (&net.layers[l], &mut grads.layers[l]);
        let d_out = layer.d_out;
        for (r, d) in d_cur.chunks_exact(d_out).enumerate() {
            axpy::<FMA>(1.0, d, &mut g.bias);
            if l == 0 {
                if let Some(&ahead) = idx.get(r + PREFETCH_AHEAD) {
                    prefetch(rows, ahead);
                }
                let (index, value) = rows.row(idx[r]);
                let inputs = index.iter().zip(value).map(|(&i, &v)| (i as usize, v));
                scatter_rows::<FMA>(&mut g.weight, inputs, d);
            } else {
                active(&outs[l - 1][r * layer.d_in..(r + 1) * layer.d_in], nz);
                scatter_rows::<FMA>(&mut g.weight, nz.iter().copied(), d);
            }
        }
        if l == 0 {
            break;
        }
        // The gradient of the layer below's outputs, through its ReLU: zero where the
        // activation was.
        let d_in = layer.d_in;
        d_prev.clear();
        d_prev.resize(idx.len() * d_in, 0.0);
        let below = &outs[l - 1];
        for (r, d) in d_cur.chunks_exact(d_out).enumerate() {
            let x = &below[r * d_in..(r + 1) * d_in];
            let dx = &mut d_prev[r * d_in..(r + 1) * d_in];
            for k in 0..d_in {
                if x[k] > 0.0 {
                    dx[k] = dot::<FMA>(&layer.weight[k * d_out..(k + 1) * d_out], d);
                }
            }
        }
        std::mem::swap(d_cur, d_prev);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A small net and a store of random sparse rows (some values not 1, some rows empty).
    fn setup(seed: u64) -> (DenseMlp, RowStore, usize) {
        let mut rng = rand::rngs::SmallRng::seed_from_u64(seed);
        let inputs = 23;
        let net = DenseMlp::init(&[inputs, 7, 5, 3], &mut rng);
        let mut rows = RowStore::default();
        for r in 0..9 {
            let mut dense = vec![0.0f32; inputs];
            if r != 4 {
                for _ in 0..5 {
                    dense[rng.random_range(0..inputs)] = rng.random_range(-1.5..1.5);
                }
            }
            rows.push_dense(&dense, 0..0);
        }
        (net, rows, inputs)
    }

    /// The f64 outputs of `net` on a dense row, straight from the definition.
    fn reference_forward(net: &DenseMlp, x: &[f64]) -> Vec<f64> {
        let mut a = x.to_vec();
        for (l, layer) in net.layers.iter().enumerate() {
            let mut y: Vec<f64> = layer.bias.iter().map(|&b| b as f64).collect();
            for (k, &xk) in a.iter().enumerate() {
                let w = &layer.weight[k * layer.d_out..(k + 1) * layer.d_out];
                for (y, &w) in y.iter_mut().zip(w) {
                    *y += xk * w as f64;
                }
            }
            if l + 1 < net.layers.len() {
                y.iter_mut().for_each(|v| *v = v.max(0.0));
            }
            a = y;
        }
        a
    }

    fn dense_row(rows: &RowStore, i: usize, n: usize) -> Vec<f64> {
        let mut out = vec![0.0f32; n];
        rows.write_dense(i, &mut out);
        out.iter().map(|&v| v as f64).collect()
    }

    /// A loss with a known gradient: `Σ_rows Σ_j c_j · out_j²` (c differs per output).
    fn loss_of(out: &[f64]) -> f64 {
        out.iter()
            .enumerate()
            .map(|(j, o)| (j as f64 + 1.0) * 0.5 * o * o)
            .sum()
    }

    #[test]
    fn batched_and_one_row_forward_passes_match_the_definition() {
        let (net, rows, n) = setup(1);
        let idx: Vec<usize> = (0..rows.len()).rev().collect();
        let mut tape = Tape::default();
        forward(&net, &rows, &idx, &mut tape);
        let mut scratch = Scratch::default();
        for (r, &i) in idx.iter().enumerate() {
            let want = reference_forward(&net, &dense_row(&rows, i, n));
            let got = &tape.outputs()[r * 3..(r + 1) * 3];
            let (index, value) = rows.row(i);
            let mut one = [0.0f32; 3];
            net.forward(index, value, &mut scratch, &mut one);
            for j in 0..3 {
                assert!((got[j] as f64 - want[j]).abs() < 1e-5, "row {i}");
                assert!((one[j] as f64 - want[j]).abs() < 1e-5, "row {i}");
            }
        }
        // The baseline build gives the same values as the wide one.
        let mut plain = Tape::default();
        forward_in::<false>(&net, &rows, &idx, &mut plain);
        for (x, y) in plain.outputs().iter().zip(tape.outputs()) {
            assert!((x - y).abs() < 1e-5);
        }
    }

    #[test]
    fn gradients_match_finite_differences_on_any_number_of_threads() {
        let (net, rows, n) = setup(2);
        let idx: Vec<usize> = (0..rows.len()).collect();
        let loss = |_: usize, out: &[f32], d: &mut [f32]| -> f64 {
            for (k, (o, d)) in out.iter().zip(d.iter_mut()).enumerate() {
                *d = (k % 3 + 1) as f32 * o;
            }
            0.0
        };
        let total = |net: &DenseMlp| -> f64 {
            idx.iter()
                .map(|&i| loss_of(&reference_forward(net, &dense_row(&rows, i, n))))
                .sum()
        };
        for threads in [1, 2, 3] {
            let mut t = Trainable::new(net.clone(), threads);
            t.gradients(&rows, &idx, &loss);
            let mut grads = t.workers[0].grads.clone();
            for w in &t.workers[1..] {
                grads.add(&w.grads);
            }
            let h = 1e-4f32;
            for l in 0..net.layers.len() {
                for which in 0..2 {
                    let len = [net.layers[l].weight.len(), net.layers[l].bias.len()][which];
                    for k in 0..len {
                        let nudge = |s: f32| {
                            let mut m = net.clone();
                            let p = if which == 0 {
                                &mut m.layers[l].weight[k]
                            } else {
                                &mut m.layers[l].bias[k]
                            };
                            *p += s;
                            total(&m)
                        };
                        let numeric = (nudge(h) - nudge(-h)) / (2.0 * h as f64);
                        let g = &grads.layers[l];
                        let analytic = [&g.weight, &g.bias][which][k] as f64;
                        assert!(
                            (numeric - analytic).abs() < 2e-3 * (1.0 + numeric.abs()),
                            "{threads} threads, layer {l} tensor {which} [{k}]: {numeric} vs {analytic}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn adam_steps_as_written_and_clips_each_tensor_on_its_own() {
        let mut net = DenseMlp {
            layers: vec![Dense {
                d_in: 1,
                d_out: 2,
                weight: vec![1.0, -1.0],
                bias: vec![0.5, 0.0],
            }],
        };
        let mut adam = Adam::new(&net);
        // Weight gradient of norm 5 clipped to 1; the bias's (norm 0.1) kept.
        let mut g = net.zeros_like();
        g.layers[0].weight = vec![3.0, 4.0];
        g.layers[0].bias = vec![0.1, 0.0];
        adam.step(&mut net, &mut g, 0.1, 1.0);
        assert_eq!(g.layers[0].weight, vec![0.6, 0.8]);
        // First step: m̂ = g, v̂ = g², so each moves by lr·g/(|g| + ε) ≈ lr·sign(g).
        let w = &net.layers[0].weight;
        assert!(
            (w[0] - 0.9).abs() < 1e-4 && (w[1] + 1.1).abs() < 1e-4,
            "{w:?}"
        );
        assert!((net.layers[0].bias[0] - 0.4).abs() < 1e-3);
        assert_eq!(net.layers[0].bias[1], 0.0, "a zero gradient moves nothing");
        // Second step with the same gradient, by the formula.
        let mut g2 = net.zeros_like();
        g2.layers[0].weight = vec![0.6, 0.8];
        adam.step(&mut net, &mut g2, 0.1, 0.0);
        let m = BETA1 * 0.1 * 0.6 + 0.1 * 0.6;
        let v = BETA2 * 0.001 * 0.36 + 0.001 * 0.36;
        let c2 = (1.0 - BETA2 * BETA2).sqrt();
        let step = 0.1 * c2 / (1.0 - BETA1 * BETA1) * m / (v.sqrt() + EPSILON * c2);
        assert!((net.layers[0].weight[0] - (0.9 - step)).abs() < 1e-5);
        assert_eq!(adam.steps, 2);
    }
}

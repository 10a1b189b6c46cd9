//! Dynamic batching of ONNX policy inference for the server's concurrent requests.
//!
//! [`Batcher`] gathers concurrent single-row requests for one policy into one inference: it
//! waits after the first request for up to the batch window, or until the batch holds
//! `max_batch` rows, and closes the batch early once every announced request is in it. While
//! a batch is being computed the next one gathers, so under load batches form without any
//! wait. It runs on its own thread: tokio's timer has millisecond resolution, too coarse for
//! windows of a few hundred microseconds, and inference would otherwise block the async
//! workers that parse requests. A request that finds no other announced (nothing gathering,
//! nothing being computed) is a batch of one: it is computed on the request's own task,
//! sparing it the hand-off to the thread and back (two wake-ups, which cost more than a
//! fast policy's row).

use policy::{Logits, Policy};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

struct Job {
    row: Box<[f32]>,
    reply: tokio::sync::oneshot::Sender<Result<Logits, String>>,
}

/// Counts of what a batcher did, for metrics and tests.
#[derive(Debug, Default)]
pub struct BatchStats {
    pub batches: AtomicUsize,
    pub rows: AtomicUsize,
    pub largest: AtomicUsize,
}

/// Gathers concurrent requests for one policy into batched inferences (see the module
/// documentation). Dropping it ends its thread once the queue is empty.
pub struct Batcher {
    policy: Arc<Policy>,
    tx: mpsc::Sender<Job>,
    /// Requests announced (with [`Batcher::announce`]) and not yet answered.
    pending: Arc<AtomicUsize>,
    stats: Arc<BatchStats>,
    /// Values per row of the policy's feature layout.
    features: usize,
}

/// A request announced to a batcher: it will soon submit a row. The batcher does not close
/// a batch early while announced requests are missing from it (up to the window).
pub struct Ticket {
    pending: Arc<AtomicUsize>,
    armed: bool,
}

impl Drop for Ticket {
    fn drop(&mut self) {
        if self.armed {
            self.pending.fetch_sub(1, Ordering::AcqRel);
        }
    }
}

impl Batcher {
    /// A batcher for `policy` that gathers for up to `window` or `max_batch` rows.
    pub fn new(policy: Arc<Policy>, window: Duration, max_batch: usize) -> Batcher {
        let (tx, rx) = mpsc::channel::<Job>();
        let pending = Arc::new(AtomicUsize::new(0));
        let stats = Arc::new(BatchStats::default());
        let (p, s, pol) = (pending.clone(), stats.clone(), policy.clone());

        let max_batch = max_batch.max(1);
        std::thread::Builder::new()
            .name(format!("batch {}", policy.name()))
            .spawn(move || run_batches(&pol, &rx, window, max_batch, &p, &s))
            .expect("spawn the batching thread");
        let features = policy.layout().row_len();
        Batcher {
            policy,
            tx,
            pending,
            stats,
            features,
        }
    }

    /// Announces a request that will submit a row soon (call it as early as possible).
    pub fn announce(&self) -> Ticket {
        self.pending.fetch_add(1, Ordering::AcqRel);
        Ticket {
            pending: self.pending.clone(),
            armed: true,
        }
    }

    /// The logits of one featurized row, computed in a batch with concurrent requests.
    pub async fn logits(&self, mut ticket: Ticket, row: Box<[f32]>) -> Result<Logits, String> {
        assert_eq!(row.len(), self.features, "a row of the policy's layout");
        // Only this request is announced: the thread has no batch to add it to. Its ticket,
        // dropped once the row is computed, counts it off.
        if self.pending.load(Ordering::Acquire) == 1 {
            return infer(&self.policy, &row, 1, &self.stats).map(|l| l[0]);
        }
        // From here the batching thread counts the request off.
        ticket.armed = false;
        let (reply, rx) = tokio::sync::oneshot::channel();
        if self.tx.send(Job { row, reply }).is_err() {
            self.pending.fetch_sub(1, Ordering::AcqRel);
            return Err("the policy's batcher has stopped".into());
        }
        rx.await
            .map_err(|_| "the policy's batcher dropped the request".to_string())?
    }

    /// What this batcher has done so far.
    pub fn stats(&self) -> &BatchStats {
        &self.stats
    }
}

fn run_batches(
    policy: &Policy,
    rx: &mpsc::Receiver<Job>,
    window: Duration,
    max_batch: usize,
    pending: &AtomicUsize,
    stats: &BatchStats,
) {
    let mut batch: Vec<Job> = Vec::with_capacity(max_batch);
    let mut rows: Vec<f32> = Vec::with_capacity(max_batch * policy.layout().row_len());
    loop {
        match rx.recv() {
            Ok(job) => batch.push(job),
            Err(_) => return,
        }
        let deadline = Instant::now() + window;
        while batch.len() < max_batch {
            match rx.try_recv() {
                Ok(job) => {
                    batch.push(job);
                    continue;
                }
                Err(mpsc::TryRecvError::Disconnected) => break,
                Err(mpsc::TryRecvError::Empty) => {}
            }
            // Everyone announced is in: nobody to wait for.
            if pending.load(Ordering::Acquire) <= batch.len() {
                break;
            }
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            match rx.recv_timeout(deadline - now) {
                Ok(job) => batch.push(job),
                Err(_) => break,
            }
        }
        rows.clear();
        for job in &batch {
            rows.extend_from_slice(&job.row);
        }
        let n = batch.len();
        let result = infer(policy, &rows, n, stats);
        pending.fetch_sub(n, Ordering::AcqRel);
        match result {
            Ok(logits) => {
                for (job, l) in batch.drain(..).zip(logits) {
                    let _ = job.reply.send(Ok(l));
                }
            }
            Err(msg) => {
                for job in batch.drain(..) {
                    let _ = job.reply.send(Err(msg.clone()));
                }
            }
        }
    }
}

/// One batch of `n` rows, counted in `stats`.
fn infer(
    policy: &Policy,
    rows: &[f32],
    n: usize,
    stats: &BatchStats,
) -> Result<Vec<Logits>, String> {
    let result = policy.logits(rows);
    stats.batches.fetch_add(1, Ordering::Relaxed);
    stats.rows.fetch_add(n, Ordering::Relaxed);
    stats.largest.fetch_max(n, Ordering::Relaxed);
    result.map_err(|e| format!("inference failed: {e:#}"))
}

/// A loaded policy with its batcher (none when the batch window is 0).
pub struct Hosted {
    pub policy: Arc<Policy>,
    pub batcher: Option<Batcher>,
}

impl Hosted {
    /// The logits of one row: through the batcher when there is one, else one inference
    /// right here. `ticket` comes from [`Hosted::announce`].
    pub async fn logits(&self, ticket: Option<Ticket>, row: Box<[f32]>) -> Result<Logits, String> {
        match (&self.batcher, ticket) {
            (Some(b), Some(t)) => b.logits(t, row).await,
            (Some(b), None) => b.logits(b.announce(), row).await,
            (None, _) => self
                .policy
                .logits(&row)
                .map(|l| l[0])
                .map_err(|e| format!("inference failed: {e:#}")),
        }
    }

    /// Announces a request to the batcher, if any.
    pub fn announce(&self) -> Option<Ticket> {
        self.batcher.as_ref().map(Batcher::announce)
    }
}

//! Counters, gauges and latency histograms, rendered in Prometheus' text format at `/metrics`.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;
use std::time::Duration;

/// Upper bounds of the latency buckets, in seconds.
const BUCKETS: [f64; 12] = [
    0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 1.0,
];

#[derive(Default)]
struct Histogram {
    counts: [u64; BUCKETS.len()],
    count: u64,
    sum: f64,
}

/// The series of one kind of metric: by name, then by label text (e.g. `requests_total`,
/// then `route="/act"`). Keyed in two levels so that a series already there is found from
/// borrowed label text, without building a key per request.
type Series<T> = BTreeMap<&'static str, BTreeMap<String, T>>;

/// All metrics of one server.
#[derive(Default)]
pub struct Metrics {
    counters: Mutex<Series<u64>>,
    gauges: Mutex<Series<i64>>,
    histograms: Mutex<Series<Histogram>>,
}

/// `key="value"` label text for one label.
pub fn label(key: &str, value: &str) -> String {
    if !value.contains(['\\', '"']) {
        return format!("{key}=\"{value}\"");
    }
    format!(
        "{key}=\"{}\"",
        value.replace('\\', "\\\\").replace('"', "\\\"")
    )
}

/// Every series of `series` with its value, in order.
fn flat<T>(series: &Series<T>) -> impl Iterator<Item = (&'static str, &str, &T)> {
    series.iter().flat_map(|(&name, by_labels)| {
        by_labels
            .iter()
            .map(move |(labels, v)| (name, labels.as_str(), v))
    })
}

/// The entry of series `name` with `labels` in `series`, made the first time.
fn entry<'a, T: Default>(series: &'a mut Series<T>, name: &'static str, labels: &str) -> &'a mut T {
    let by_labels = series.entry(name).or_default();
    if !by_labels.contains_key(labels) {
        by_labels.insert(labels.to_string(), T::default());
    }
    by_labels.get_mut(labels).expect("just made")
}

impl Metrics {
    /// Adds one to a counter.
    pub fn inc(&self, name: &'static str, labels: impl AsRef<str>) {
        *entry(
            &mut self.counters.lock().expect("metrics lock"),
            name,
            labels.as_ref(),
        ) += 1;
    }

    /// Moves a gauge by `delta`.
    pub fn gauge_add(&self, name: &'static str, labels: impl AsRef<str>, delta: i64) {
        *entry(
            &mut self.gauges.lock().expect("metrics lock"),
            name,
            labels.as_ref(),
        ) += delta;
    }

    /// Records one latency.
    pub fn observe(&self, name: &'static str, labels: impl AsRef<str>, elapsed: Duration) {
        let secs = elapsed.as_secs_f64();
        let mut h = self.histograms.lock().expect("metrics lock");
        let h = entry(&mut h, name, labels.as_ref());
        for (i, &b) in BUCKETS.iter().enumerate() {
            if secs <= b {
                h.counts[i] += 1;
            }
        }
        h.count += 1;
        h.sum += secs;
    }

    /// The current value of a counter (for tests and summaries).
    pub fn counter(&self, name: &'static str, labels: &str) -> u64 {
        self.counters
            .lock()
            .expect("metrics lock")
            .get(name)
            .and_then(|by_labels| by_labels.get(labels))
            .copied()
            .unwrap_or(0)
    }

    /// Everything in Prometheus' text exposition format.
    pub fn render(&self) -> String {
        let mut out = String::new();
        let series = |name: &str, labels: &str, extra: &str| {
            let all: Vec<&str> = [labels, extra]
                .into_iter()
                .filter(|s| !s.is_empty())
                .collect();
            if all.is_empty() {
                format!("pommer_{name}")
            } else {
                format!("pommer_{name}{{{}}}", all.join(","))
            }
        };
        let mut typed = std::collections::BTreeSet::new();
        for (name, labels, v) in flat(&self.counters.lock().expect("metrics lock")) {
            if typed.insert(name) {
                let _ = writeln!(out, "# TYPE pommer_{name} counter");
            }
            let _ = writeln!(out, "{} {v}", series(name, labels, ""));
        }
        for (name, labels, v) in flat(&self.gauges.lock().expect("metrics lock")) {
            if typed.insert(name) {
                let _ = writeln!(out, "# TYPE pommer_{name} gauge");
            }
            let _ = writeln!(out, "{} {v}", series(name, labels, ""));
        }
        for (name, labels, h) in flat(&self.histograms.lock().expect("metrics lock")) {
            if typed.insert(name) {
                let _ = writeln!(out, "# TYPE pommer_{name} histogram");
            }
            for (i, b) in BUCKETS.iter().enumerate() {
                let _ = writeln!(
                    out,
                    "{} {}",
                    series(
                        &format!("{name}_bucket"),
                        labels,
                        &label("le", &b.to_string())
                    ),
                    h.counts[i]
                );
            }
            let _ = writeln!(
                out,
                "{} {}",
                series(&format!("{name}_bucket"), labels, "le=\"+Inf\""),
                h.count
            );
            let _ = writeln!(
                out,
                "{} {}",
                series(&format!("{name}_sum"), labels, ""),
                h.sum
            );
            let _ = writeln!(
                out,
                "{} {}",
                series(&format!("{name}_count"), labels, ""),
                h.count
            );
        }
        out
    }
}

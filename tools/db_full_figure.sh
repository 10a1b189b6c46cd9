#!/usr/bin/env bash
set -u
# Run from the repository root after `cargo build --release --workspace --bins`:
#     bash tools/db_full_figure.sh
# The ladder at full speed on a database capped at 1 MiB: log ERROR lines and server CPU
# in the 12 s after the first refused result.
d=$(mktemp -d)
RUST_LOG=info target/release/server --bind 127.0.0.1:0 --data-dir "$d/data" --policies "$d/p" \
  --ladder-concurrency 1 --ladder-agents static,random,simple,smart_simple --db-max-mb 1 \
  > "$d/log" 2>&1 &
pid=$!
for _ in $(seq 300); do grep -q "cannot store" "$d/log" 2>/dev/null && break; sleep 0.2; done
grep -q "cannot store" "$d/log" || { echo "no refused result within 60 s" >&2; kill $pid; exit 1; }
t0=$(awk '{print $14+$15}' /proc/$pid/stat); n0=$(grep -c ERROR "$d/log")
sleep 12
t1=$(awk '{print $14+$15}' /proc/$pid/stat); n1=$(grep -c ERROR "$d/log")
echo "ERROR lines in the 12 s after the first refusal: $((n1-n0)); server CPU: $(( (t1-t0) * 100 / (12 * $(getconf CLK_TCK)) ))% of a core"
kill -TERM $pid; wait $pid
rm -rf "$d"

#!/usr/bin/env bash
# HTTP seats' figures: per-move round trip of an HTTP seat (the server calling our own
# --agent-port SimpleAgent by URL, one kept-alive connection) and matches per minute with
# one such seat, against three hosted SimpleAgents; N matches played one after another.
# The server calls its own agent port as an anonymous client, so the anonymous request
# rate (200/s by default, less than a match at full speed asks) is turned off here.
#   bash tools/http_seat_figure.sh [N]        (after cargo build --release --workspace --bins)
set -euo pipefail
n=${1:-20}
bin=${POMMER_SERVER_BIN:-target/release/server}
dir=$(mktemp -d)
trap 'kill $pid 2>/dev/null; rm -rf "$dir"' EXIT
"$bin" --bind 127.0.0.1:5093 --data-dir "$dir" --policies "$dir/p" --admin-token fig \
    --agent-port 10093=simple --http-seat-hosts 127.0.0.1:10093 --anonymous-rate 0 >"$dir/log" 2>&1 &
pid=$!
for _ in $(seq 100); do curl -sf http://127.0.0.1:5093/healthz >/dev/null && break; sleep 0.1; done
python3 - "$n" <<'PY'
import json, sys, time, urllib.request
n = int(sys.argv[1])
def call(method, path, body=None):
    req = urllib.request.Request("http://127.0.0.1:5093" + path, method=method,
        data=None if body is None else json.dumps(body).encode(),
        headers={"Authorization": "Bearer fig", "Content-Type": "application/json"})
    with urllib.request.urlopen(req) as r:
        return json.loads(r.read())
seats, steps, t0 = [], 0, time.time()
for i in range(n):
    m = call("POST", "/matches", {"seats": [{"http": "http://127.0.0.1:10093"}, "simple",
                                            "simple", "simple"], "seed": i})
    while m["status"] != "finished":
        time.sleep(0.01)
        m = call("GET", "/matches/" + m["id"])
    seats.append(m["timings"]["seats"][0])
    steps += m["steps"]
wall = time.time() - t0
p50 = sorted(s["p50_reply_ms"] for s in seats)
p99 = sorted(s["p99_reply_ms"] for s in seats)
print("matches: %d, steps: %d, wall %.1f s: %.1f matches/min, %.0f steps/s"
      % (n, steps, wall, n / wall * 60, steps / wall))
print("per-move round trip of the HTTP seat, ms (range over matches): p50 %.3f-%.3f "
      "(median %.3f), p99 %.3f-%.3f (median %.3f)"
      % (p50[0], p50[-1], p50[len(p50) // 2], p99[0], p99[-1], p99[len(p99) // 2]))
print("answers on time %d, missing %d" % (sum(s["on_time"] for s in seats),
                                            sum(s["missing"] for s in seats)))
PY

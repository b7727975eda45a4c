#!/usr/bin/env bash
# Soak test of the real daemon (BENCHMARKS.md, "Soak"): plans at a steady low rate for
# MINUTES (30) from one wrk connection with WRK_DELAY_MS (20) between requests, every
# tenth body with store=true (frames enter the LLU buffer and the SQLite store), and
# the daemon's resident memory and open file descriptors sampled every SAMPLE seconds (30).
#
#   bench/load/soak.sh [BUILD_DIR]     prints CSV samples, then a summary line (JSON)
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
BUILD="${1:-$ROOT/build/release}"
MODEL="${MODEL:-$ROOT/model/default}"
MINUTES="${MINUTES:-30}"
SAMPLE="${SAMPLE:-30}"
PORT="${PORT:-18490}"
URL="http://127.0.0.1:$PORT"
W="$(mktemp -d /tmp/olivia-soak.XXXXXX)"
cleanup() { kill ${WRK:-} ${DAEMON:-} 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$W"; }
trap cleanup EXIT
. "$ROOT/bench/load/daemon.sh"

sim_bodies 12 1
for f in "$W"/bodies/body-*0.json; do  # every tenth body goes to the buffer
  python3 -c "import json,sys; b=json.load(open(sys.argv[1])); b['store']=True; json.dump(b, open(sys.argv[1],'w'))" "$f"
done
"$BUILD/server/oliviad" --listen "127.0.0.1:$PORT" --data "$W/data" --model "$MODEL" --log-level warn \
  > "$W/daemon.log" 2>&1 &
DAEMON=$!
for _ in $(seq 1 600); do curl -fs "$URL/readyz" >/dev/null 2>&1 && break; sleep 0.1; done
export BODIES_DIR="$W/bodies" WRK_DELAY_MS="${WRK_DELAY_MS:-20}"
wrk -t1 -c1 -d"$((MINUTES * 60))s" -s "$ROOT/bench/load/plan.lua" "$URL" > "$W/wrk.txt" &
WRK=$!
echo "elapsed_s,rss_kb,fds,plans"
t0=$(date +%s)
while kill -0 "$WRK" 2>/dev/null; do
  rss=$(awk '/VmRSS/ {print $2}' "/proc/$DAEMON/status")
  fds=$(ls "/proc/$DAEMON/fd" | wc -l)
  plans=$(curl -fs "$URL/metrics" | awk '/^olivia_http_requests_total/ && /route="plan"/ {s += $2} END {print s + 0}')
  echo "$(( $(date +%s) - t0 )),$rss,$fds,$plans"
  sleep "$SAMPLE"
done | tee "$W/samples.csv"
wait "$WRK" || true
python3 - "$W/samples.csv" "$W/wrk.txt" <<'PY'
import json, sys
rows = [l.strip().split(",") for l in open(sys.argv[1]) if l[0].isdigit()]
rows = [(int(a), int(b), int(c), float(d)) for a, b, c, d in rows]
warm = [r for r in rows if r[0] >= 120] or rows  # after two minutes of warm-up
rss = [r[1] for r in warm]
fds = [r[2] for r in warm]
wrk = [l for l in open(sys.argv[2]) if l.startswith("{")]
print(json.dumps({"samples": len(rows), "rss_kb_first": rss[0], "rss_kb_last": rss[-1], "rss_kb_max": max(rss),
                  "rss_growth": round(max(rss) / rss[0] - 1, 4), "fds_first": fds[0], "fds_last": fds[-1],
                  "fds_max": max(fds), "wrk": json.loads(wrk[0]) if wrk else None}))
PY

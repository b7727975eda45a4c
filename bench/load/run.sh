#!/usr/bin/env bash
# Load test of the real daemon with wrk (BENCHMARKS.md, "Plan under load").
#
#   bench/load/run.sh [BUILD_DIR]          (default build/release: needs oliviad and olivia)
#
# 1. Generates held-out sim frames (olivia sim generate --split test) and plan bodies
#    (a PNG camera frame and a binary PCD scan each: base64 in JSON, and the same as
#    multipart/form-data with binary parts).
# 2. Starts oliviad on a fresh data directory with MODEL (default model/default).
# 3. Idle: wrk at each concurrency of CONCURRENCY for DURATION seconds, for each body
#    kind of KINDS.
# 4. Fine-tuning: uploads and captions |B| = 50 frames, the daemon queues an llu_update
#    by itself, and wrk runs at LLU_CLIENTS connections while the job runs; reports the
#    job's own wall time.
# Prints one JSON line per run and a markdown table at the end (idle runs also give the
# share of the cores the daemon used, daemon_cpus, from /proc).
# Environment: MODEL, DURATION (15), CONCURRENCY ("1 2 4 8 16"), KINDS ("json multipart"),
# LLU_CLIENTS (8, JSON bodies), PORT (18480), DAEMON_ARGS (more oliviad flags, e.g.
# "--plan-workers 3").
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
BUILD="${1:-$ROOT/build/release}"
MODEL="${MODEL:-$ROOT/model/default}"
DURATION="${DURATION:-15}"
CONCURRENCY="${CONCURRENCY:-1 2 4 8 16}"
KINDS="${KINDS:-json multipart}"
LLU_CLIENTS="${LLU_CLIENTS:-8}"
PORT="${PORT:-18480}"
URL="http://127.0.0.1:$PORT"
command -v wrk >/dev/null || { echo "wrk is missing (scripts/bootstrap installs it)" >&2; exit 2; }
W="$(mktemp -d /tmp/olivia-load.XXXXXX)"
cleanup() { [ -n "${DAEMON:-}" ] && kill "$DAEMON" 2>/dev/null; wait 2>/dev/null; rm -rf "$W"; }
trap cleanup EXIT
. "$ROOT/bench/load/daemon.sh"

sim_bodies 11 2
# shellcheck disable=SC2086  # DAEMON_ARGS: several flags
start_daemon ${DAEMON_ARGS:-}
export BODIES_DIR="$W/bodies"
wrk -t1 -c1 -d3s -s "$ROOT/bench/load/plan.lua" "$URL" >/dev/null  # warm-up

# The daemon's CPU time (user + system, clock ticks) from /proc: daemon_cpus is the
# share of the cores it used during a run (2.0 = both of two).
cpu_ticks() { awk '{print $14 + $15}' "/proc/$DAEMON/stat"; }
HZ=$(getconf CLK_TCK)
rows=()
for kind in $KINDS; do
  for c in $CONCURRENCY; do
    t=$(( c < 2 ? 1 : 2 ))
    ticks0=$(cpu_ticks)
    line=$(BODY_KIND=$kind wrk -t"$t" -c"$c" -d"${DURATION}s" -s "$ROOT/bench/load/plan.lua" "$URL" | grep '^{')
    cpus=$(awk -v a="$ticks0" -v b="$(cpu_ticks)" -v hz="$HZ" -v d="$DURATION" 'BEGIN {printf "%.2f", (b - a) / hz / d}')
    line="{\"daemon_cpus\": $cpus, ${line#\{}"
    echo "{\"phase\": \"idle\", \"body\": \"$kind\", \"clients\": $c, ${line#\{}"
    rows+=("idle|$kind|$c|$line")
  done
done

job=$(python3 "$ROOT/bench/load/llu_phase.py" import "$URL" "$W/bodies/captions.jsonl" 50)
python3 "$ROOT/bench/load/llu_phase.py" wait "$URL" "$job" running >/dev/null
wrk -t2 -c"$LLU_CLIENTS" -d"${DURATION}s" -s "$ROOT/bench/load/plan.lua" "$URL" | grep '^{' > "$W/llu.json" &
WRK=$!
jobjson=$(python3 "$ROOT/bench/load/llu_phase.py" wait "$URL" "$job" succeeded)
running_at_end=0
kill -0 "$WRK" 2>/dev/null && running_at_end=1
wait "$WRK"
line=$(cat "$W/llu.json")
echo "{\"phase\": \"llu_update\", \"body\": \"json\", \"clients\": $LLU_CLIENTS, ${line#\{}"
rows+=("during llu_update|json|$LLU_CLIENTS|$line")
python3 - "$jobjson" "$running_at_end" "$DURATION" <<'PY'
import json, sys
from datetime import datetime
j = json.loads(sys.argv[1])
fmt = lambda s: datetime.strptime(s, "%Y-%m-%dT%H:%M:%S.%fZ")
secs = (fmt(j["finished_at"]) - fmt(j["started_at"])).total_seconds() if j.get("finished_at") else None
print(json.dumps({"phase": "llu_job", "job": j["id"], "state": j["state"], "seconds": secs,
                  "overlap": "wrk ran through the whole job" if sys.argv[2] == "1"
                             else "the job outlived the %s s wrk run" % sys.argv[3]}))
PY
echo
echo "| phase | body | clients | plans/s | p50 ms | p90 ms | p99 ms | max ms | non-2xx | socket errors | daemon CPUs |"
echo "|---|---|---|---|---|---|---|---|---|---|---|"
for r in "${rows[@]}"; do
  IFS='|' read -r phase kind c json <<< "$r"
  python3 -c "import json,sys; d=json.loads(sys.argv[4]); print('| %s | %s | %s | %.1f | %.2f | %.2f | %.2f | %.1f | %d | %d | %s |' % (sys.argv[1], sys.argv[2], sys.argv[3], d['rps'], d['p50_ms'], d['p90_ms'], d['p99_ms'], d['max_ms'], d['non2xx'], d['socket_errors'], d.get('daemon_cpus', '-')))" "$phase" "$kind" "$c" "$json"
done

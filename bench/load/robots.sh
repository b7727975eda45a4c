#!/usr/bin/env bash
# Many robots on keep-alive connections at 5 Hz against the real daemon, with and
# without slow clients open (BENCHMARKS.md, "Many robots on keep-alive connections").
#
#   bench/load/robots.sh [BUILD_DIR]          (default build/release: needs oliviad and olivia)
#
# Makes plan bodies (FRAMES, below), starts oliviad (default flags plus DAEMON_ARGS), then
# for each N of ROBOTS runs bench/load/robots.py for DURATION seconds, and again with SLOW
# slow clients open for each N of SLOW_ROBOTS. Prints one JSON line per run and a markdown
# table (daemon_cpus and client_cpus: the share of the cores the daemon and robots.py used;
# load: the 1-minute load average before -> after the run, from /proc/loadavg).
# Environment: MODEL, ROBOTS ("10 40 80"), SLOW_ROBOTS ("80"), SLOW (100), DURATION (20 s per run),
# HZ (5), KIND (json; multipart sends binary parts, as robots with camera frames do),
# PORT (18481), DAEMON_ARGS, and the bodies:
#   FRAMES=sim (default)   64 held-out sim frames as run.sh makes them: a 160x120 PNG and a
#                          binary PCD scan of ~5,000 points (olivia sim generate)
#   FRAMES=640x480         camera frames of that size from $BUILD/bench/make_frames: JPEG
#   FRAMES=1920x1080       quality 90 with 6 grey levels of sensor noise, and xyz_f32 LiDAR of
#   (any WIDTHxHEIGHT)     POINTS points (default 20,000 up to 640x480, else 130,000);
#                          FRAME_COUNT (8) frames, each from another hallway world
#   BODIES=DIR             a directory of body-*.json / body-*.multipart to use as they are
# e.g.  FRAMES=1920x1080 KIND=multipart DURATION=15 bench/load/robots.sh
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
BUILD="${1:-$ROOT/build/release}"
MODEL="${MODEL:-$ROOT/model/default}"
ROBOTS="${ROBOTS:-10 40 80}"
SLOW_ROBOTS="${SLOW_ROBOTS:-80}"
SLOW="${SLOW:-100}"
SECONDS_PER_RUN="${DURATION:-20}"
HZ="${HZ:-5}"
KIND="${KIND:-json}"
PORT="${PORT:-18481}"
URL="http://127.0.0.1:$PORT"
W="$(mktemp -d /tmp/olivia-robots.XXXXXX)"
cleanup() { [ -n "${DAEMON:-}" ] && kill "$DAEMON" 2>/dev/null; wait 2>/dev/null; rm -rf "$W"; }
trap cleanup EXIT
. "$ROOT/bench/load/daemon.sh"

FRAMES="${FRAMES:-sim}"
LABEL="$FRAMES"  # the "frames" field of each JSON line
if [ -n "${BODIES:-}" ]; then
  LABEL="bodies $(basename "$BODIES")"
else
  case "$FRAMES" in
    sim)
      sim_bodies 11 2
      ;;
    *x*)
      [ -x "$BUILD/bench/make_frames" ] || {
        echo "no $BUILD/bench/make_frames: cmake --build --preset release --target make_frames" >&2; exit 1; }
      "$BUILD/bench/make_frames" --size "$FRAMES" ${POINTS:+--points "$POINTS"} --count "${FRAME_COUNT:-8}" \
        --out "$W/frames"
      python3 "$ROOT/bench/load/make_bodies.py" "$W/frames" "$W/bodies" "${FRAME_COUNT:-8}" >&2
      ;;
    *) echo "FRAMES: '$FRAMES' is not sim or WIDTHxHEIGHT" >&2; exit 2 ;;
  esac
  BODIES="$W/bodies"
  echo "frames $FRAMES, $KIND bodies of $(du -k "$BODIES"/body-000.$([ "$KIND" = json ] && echo json || echo multipart) | cut -f1) KB (the first)" >&2
fi
# Several slow clients and 80 robots come from one address.
# shellcheck disable=SC2086  # DAEMON_ARGS: several flags
start_daemon ${DAEMON_ARGS:-}
python3 "$ROOT/bench/load/robots.py" "$URL" "$BODIES" --robots 4 --seconds 3 --kind "$KIND" >/dev/null  # warm-up

cpu_ticks() { awk '{print $14 + $15}' "/proc/$DAEMON/stat"; }
HZ_TICKS=$(getconf CLK_TCK)
rows=()
load1() { cut -d' ' -f1 /proc/loadavg; }
run() {  # robots slow
  local t0 t1 l0 l1 line cpus
  l0=$(load1)
  t0=$(cpu_ticks)
  line=$(python3 "$ROOT/bench/load/robots.py" "$URL" "$BODIES" --robots "$1" --hz "$HZ" --seconds "$SECONDS_PER_RUN" \
    --slow "$2" --kind "$KIND")
  t1=$(cpu_ticks)
  l1=$(load1)
  cpus=$(awk -v a="$t0" -v b="$t1" -v hz="$HZ_TICKS" -v d="$SECONDS_PER_RUN" -v s="$2" \
    'BEGIN {printf "%.2f", (b - a) / hz / (d + (s > 0 ? 1 : 0))}')
  line="{\"frames\": \"$LABEL\", \"load_before\": $l0, \"load_after\": $l1, \"daemon_cpus\": $cpus, ${line#\{}"
  echo "$line"
  rows+=("$line")
}
for n in $ROBOTS; do run "$n" 0; done
if [ "$SLOW" -gt 0 ]; then
  for n in $SLOW_ROBOTS; do run "$n" "$SLOW"; done
fi
echo
echo "| frames | robots | slow clients | plans/s offered | min share | mean share | robots < 99% | p50 ms | p99 ms | max ms | 429/503 | errors | slow cut | daemon CPUs | client CPUs | load |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
for r in "${rows[@]}"; do
  python3 -c "import json,sys; d=json.loads(sys.argv[1]); print('| %s | %d | %d | %.0f | %.2f%% | %.2f%% | %d | %s | %s | %s | %d | %d | %d | %s | %s | %s -> %s |' % (d['frames'], d['robots'], d['slow_clients'], d['robots'] * d['hz'], 100 * d['min_share'], 100 * d['mean_share'], d['robots_below_99'], d['p50_ms'], d['p99_ms'], d['max_ms'], d['refused'], d['other'], d['slow_cut'], d['daemon_cpus'], d['client_cpus'], d['load_before'], d['load_after']))" "$r"
done

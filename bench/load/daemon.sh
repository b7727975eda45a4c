# Sourced by the bench/load scripts (not run): the steps they share. Expects ROOT, BUILD,
# MODEL, PORT, URL and the work directory W to be set.

# sim_bodies SEED THREADS: 64 held-out sim frames in $W/frames (olivia sim generate) and
# their plan bodies in $W/bodies (make_bodies.py).
sim_bodies() {
  "$BUILD/client/olivia" sim generate --out "$W/frames" --split test --episodes 8 --frames-per-episode 8 \
    --seed "$1" --threads "$2" >/dev/null 2>&1
  python3 "$ROOT/bench/load/make_bodies.py" "$W/frames" "$W/bodies" 64 >&2
}

# start_daemon [FLAG...]: starts oliviad on $PORT with a fresh data directory $W/data,
# MODEL and the extra flags, logging to $W/daemon.log; sets DAEMON to its pid and waits
# (60 s at most) for /readyz. Exits 1 with the log when it never becomes ready.
start_daemon() {
  "$BUILD/server/oliviad" --listen "127.0.0.1:$PORT" --data "$W/data" --model "$MODEL" --log-level warn \
    "$@" > "$W/daemon.log" 2>&1 &
  DAEMON=$!
  for _ in $(seq 1 600); do
    curl -fs "$URL/readyz" >/dev/null 2>&1 && break
    sleep 0.1
  done
  curl -fs "$URL/readyz" >/dev/null || { echo "oliviad did not become ready" >&2; cat "$W/daemon.log" >&2; exit 1; }
}

#!/usr/bin/env bash
# Container smoke test: build the image, start it with a tokens file, check /healthz,
# /readyz and one authenticated plan request (when the daemon has the route), make a
# simulated frame with the CLI inside the container and plan it (PNG + PCD), stop it.
#   docker/smoke.sh                     build from the working tree (context = repo root)
#   SMOKE_CONTEXT=git docker/smoke.sh   build from `git archive HEAD` (ignores uncommitted work)
#   SMOKE_SKIP_BUILD=1 docker/smoke.sh  reuse an existing image
# Env: CONTAINER (default ../shared/tools/container, else docker), IMAGE (olivia:dev),
#      SMOKE_PORT (18080), SMOKE_READY_TIMEOUT (seconds, 120), JOBS (build parallelism, 2).
# Exit status: 0 all checks passed, 1 a check failed, 2 the image did not build.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
cd "$repo"
CONTAINER=${CONTAINER:-}
if [[ -z "$CONTAINER" ]]; then
  if [[ -x "$repo/../shared/tools/container" ]]; then CONTAINER="$repo/../shared/tools/container"
  else CONTAINER=docker; fi
fi
IMAGE=${IMAGE:-olivia:dev}
PORT=${SMOKE_PORT:-18080}
READY_TIMEOUT=${SMOKE_READY_TIMEOUT:-120}
name="olivia-smoke-$$"
work=$(mktemp -d)
started=0
log() { printf '[smoke %s] %s\n' "$(date -u +%H:%M:%S)" "$*"; }
cleanup() {
  if [[ $started -eq 1 ]]; then
    log "logs of $name (last 20 lines):"
    "$CONTAINER" logs "$name" 2>&1 | tail -n 20 || true
    log "stopping $name"
    "$CONTAINER" stop -t 10 "$name" >/dev/null 2>&1 || true
    "$CONTAINER" rm -f "$name" >/dev/null 2>&1 || true
  fi
  rm -rf "$work"
}
trap cleanup EXIT

# 1. build
if [[ -z "${SMOKE_SKIP_BUILD:-}" ]]; then
  context=$repo
  if [[ "${SMOKE_CONTEXT:-}" == git ]]; then
    context=$work/context
    mkdir -p "$context"
    git -C "$repo" archive HEAD | tar -x -C "$context"
    log "context: git archive of $(git -C "$repo" rev-parse --short HEAD)"
  fi
  log "building $IMAGE (this compiles the project in the container)"
  t0=$(date +%s)
  if ! "$CONTAINER" build --format docker --build-arg JOBS="${JOBS:-2}" -t "$IMAGE" \
         -f "$context/docker/Dockerfile" "$context"; then
    log "FAIL: image build"
    exit 2
  fi
  log "built $IMAGE in $(( $(date +%s) - t0 )) s"
fi
"$CONTAINER" images "$IMAGE" 2>/dev/null || true

# 2. start with a tokens file (the daemon listens on 0.0.0.0, so tokens are required)
token="olv_smoke$(od -An -N16 -tx1 /dev/urandom | tr -d ' \n')"
printf '# role name token\noperator smoke %s\n' "$token" >"$work/tokens"
chmod 0644 "$work/tokens"
mkdir -p "$work/data" && chmod 0777 "$work/data"
log "starting $name on port $PORT"
"$CONTAINER" run -d --name "$name" \
  -e OLIVIA_LISTEN="0.0.0.0:$PORT" \
  -v "$work/tokens:/run/secrets/olivia_tokens:ro" \
  -v "$work/data:/data" \
  "$IMAGE" >/dev/null
started=1
base="http://127.0.0.1:$PORT"
fail=0
check() { if "$@"; then log "PASS: $desc"; else log "FAIL: $desc"; fail=1; fi; }

# 3. liveness, then readiness
code=000
for _ in $(seq 1 60); do
  code=$(curl -s -o /dev/null -w '%{http_code}' "$base/healthz" || true)
  [[ "$code" == 200 ]] && break
  sleep 1
done
desc="GET /healthz -> $code"; check test "$code" = 200
ready=000
for _ in $(seq 1 "$READY_TIMEOUT"); do
  ready=$(curl -s -o "$work/ready.json" -w '%{http_code}' "$base/readyz" || true)
  [[ "$ready" == 200 ]] && break
  sleep 1
done
log "GET /readyz body: $(head -c 300 "$work/ready.json" 2>/dev/null || true)"
desc="GET /readyz -> $ready"; check test "$ready" = 200
desc="HEALTHCHECK probe inside the container (olivia-probe /readyz $PORT)"
check "$CONTAINER" exec "$name" olivia-probe /readyz "$PORT"
desc="the daemon runs as a non-root user"
check test "$("$CONTAINER" exec "$name" id -u)" != 0

# 4. one plan request, when the route exists
# (into a file first: `curl | grep -q` fails under pipefail when grep stops reading early)
curl -sf "$base/v1/openapi.json" -o "$work/openapi.json" || true
if grep -q '"/v1/plan"' "$work/openapi.json" 2>/dev/null; then
  python3 - "$work" <<'PY'
import base64, json, struct, sys, zlib
w, h = 96, 72
raw = b"".join(b"\x00" + b"".join(bytes((x * 2 % 256, y * 3 % 256, 128)) for x in range(w)) for y in range(h))
def chunk(t, d): return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xffffffff)
png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)) \
      + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")
pts = [[2.0 + 0.05 * i, -1.0 + 0.02 * i, 0.1] for i in range(100)]
body = {"image": base64.b64encode(png).decode(), "lidar": {"points": pts},
        "goal": {"x": 4.0, "y": 0.5, "phi": 0.0}, "robot_id": "smoke", "store": False}
json.dump(body, open(sys.argv[1] + "/plan.json", "w"))
PY
  code=$(curl -s -o "$work/plan_noauth.json" -w '%{http_code}' -H 'Content-Type: application/json' \
           --data-binary "@$work/plan.json" "$base/v1/plan" || true)
  desc="POST /v1/plan without a token -> $code (want 401)"; check test "$code" = 401
  code=$(curl -s -o "$work/plan_out.json" -w '%{http_code}' -H "Authorization: Bearer $token" \
           -H 'Content-Type: application/json' --data-binary "@$work/plan.json" "$base/v1/plan" || true)
  log "POST /v1/plan body: $(head -c 400 "$work/plan_out.json")"
  desc="POST /v1/plan with the token -> $code"; check test "$code" = 200
  desc="plan answer has 5 trajectories, a selected index and a control"
  check python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); assert len(d["trajectories"])==5 and 0<=d["selected"]<5 and "v" in d["control"]' "$work/plan_out.json"
else
  log "SKIP: the daemon has no /v1/plan route yet (not in /v1/openapi.json); checked /healthz and /readyz only"
fi

# 5. the CLI in the image: a simulated frame (its PNG written by OpenCV, its LiDAR sweep a
# binary PCD written by PCL), then planned through the daemon (which decodes both)
desc="olivia sim generate inside the container (PNG + PCD)"
check "$CONTAINER" exec "$name" olivia sim generate --out /tmp/smoke-sim --episodes 1 \
  --frames-per-episode 1 --threads 1
if grep -q '"/v1/plan"' "$work/openapi.json" 2>/dev/null; then
  "$CONTAINER" exec -e OLIVIA_TOKEN="$token" "$name" bash -c \
    "olivia plan --server http://127.0.0.1:$PORT --image /tmp/smoke-sim/images/*.png \
       --lidar /tmp/smoke-sim/lidar/*.pcd --goal 4,0 --no-store --json" >"$work/cli_plan.json" 2>&1 || true
  log "olivia plan (PCD) output: $(head -c 300 "$work/cli_plan.json")"
  desc="olivia plan inside the container with that PNG and PCD: 5 trajectories"
  check python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); assert len(d["trajectories"])==5' "$work/cli_plan.json"
fi
"$CONTAINER" exec "$name" du -sh /usr/lib/x86_64-linux-gnu 2>/dev/null | sed 's/^/[smoke] libraries in the image: /' || true

if [[ $fail -eq 0 ]]; then log "ALL CHECKS PASSED"; else log "SOME CHECKS FAILED"; fi
exit $fail

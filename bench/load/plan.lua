-- wrk script: POST /v1/plan with real sim frames, rotating over BODIES_DIR/body-*.json
-- (BODY_KIND=multipart: body-*.multipart, binary parts, no base64 and no JSON parse).
-- Each thread starts at a different body. done() prints one JSON line with the rate,
-- latency percentiles (ms) and the failures (non-2xx and socket errors).
local dir = os.getenv("BODIES_DIR") or "bodies"
local kind = os.getenv("BODY_KIND") or "json"
local content_type = "application/json"
if kind == "multipart" then
  content_type = "multipart/form-data; boundary=olivia-bench-boundary-7e1f"  -- make_bodies.py
elseif kind ~= "json" then
  error("BODY_KIND: json or multipart, not " .. kind)
end
local bodies = {}
for i = 0, 999 do
  local f = io.open(string.format("%s/body-%03d.%s", dir, i, kind), "rb")
  if not f then break end
  bodies[#bodies + 1] = f:read("*a")
  f:close()
end
if #bodies == 0 then error("no bodies in " .. dir) end

-- WRK_DELAY_MS (soak.sh): a pause before each request, for a steady low rate.
local pause = tonumber(os.getenv("WRK_DELAY_MS") or "0")
if pause > 0 then
  function delay()
    return pause
  end
end

local counter = 0
function setup(thread)
  thread:set("offset", counter)
  counter = counter + 1
end

-- The requests are formatted once per thread: wrk shares the daemon's two cores here,
-- and building a ~129 KB request string in Lua for every request was load-generator
-- CPU taken from the daemon (BENCHMARKS.md, "Plan under load").
local n = 0
local requests = {}
function init(args)
  n = offset or 0
  wrk.method = "POST"
  wrk.headers["Content-Type"] = content_type
  for i, body in ipairs(bodies) do
    requests[i] = wrk.format(nil, "/v1/plan", nil, body)
  end
end

function request()
  n = n + 1
  return requests[(n % #requests) + 1]
end

function done(summary, latency, requests)
  local s = summary.duration / 1e6
  io.write(string.format(
    '{"requests": %d, "seconds": %.2f, "rps": %.1f, "p50_ms": %.2f, "p90_ms": %.2f, "p99_ms": %.2f, ' ..
    '"max_ms": %.2f, "non2xx": %d, "socket_errors": %d}\n',
    summary.requests, s, summary.requests / s, latency:percentile(50) / 1000, latency:percentile(90) / 1000,
    latency:percentile(99) / 1000, latency.max / 1000, summary.errors.status,
    summary.errors.connect + summary.errors.read + summary.errors.write + summary.errors.timeout))
end

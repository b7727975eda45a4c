#!/usr/bin/env python3
"""A fleet of robots against a running oliviad, as robots talk to it (BENCHMARKS.md,
"Many robots on keep-alive connections").

  robots.py URL BODIES_DIR [--robots N] [--hz F] [--seconds S] [--slow M] [--kind json|multipart]

Each robot holds one keep-alive connection and sends a plan request every 1/F s (a
control loop: when an answer comes late, the next request goes at once and the missed
ticks are lost, not queued). M slow clients are open beside them: each sends a request
line and then one header byte a second, and reconnects when the daemon cuts it off.
Prints one JSON line: per-robot share of its ticks that got a plan (min and mean), how
many answers were 200, 429/503 or other, latency p50/p99/max over all plans, and how
many times the slow clients were cut off, and the share of a core this client used
(client_cpus). Standard library only (asyncio, one thread),
so the measuring client costs a fraction of a core.
"""
import argparse
import asyncio
import glob
import json
import os
import sys
import time
from urllib.parse import urlparse

BOUNDARY = "olivia-bench-boundary-7e1f"


def load_bodies(d, kind):
    ext = "json" if kind == "json" else "multipart"
    files = sorted(glob.glob(os.path.join(d, "body-*." + ext)))
    if not files:
        sys.exit("no body-*.%s in %s" % (ext, d))
    ctype = "application/json" if kind == "json" else "multipart/form-data; boundary=" + BOUNDARY
    return [open(f, "rb").read() for f in files], ctype


async def read_response(reader):
    """Reads one HTTP/1.1 response; returns (status, headers dict lower-case)."""
    line = await reader.readline()
    if not line:
        raise ConnectionError("closed")
    status = int(line.split()[1])
    headers = {}
    while True:
        h = await reader.readline()
        if h in (b"\r\n", b"\n", b""):
            break
        k, _, v = h.decode("latin-1").partition(":")
        headers[k.strip().lower()] = v.strip()
    if "content-length" in headers:
        await reader.readexactly(int(headers["content-length"]))
    elif headers.get("transfer-encoding", "").lower() == "chunked":
        while True:
            size = int((await reader.readline()).strip(), 16)
            await reader.readexactly(size + 2)
            if size == 0:
                break
    return status, headers


async def robot(i, host, port, bodies, ctype, period, until, out):
    body = bodies[i % len(bodies)]
    head = ("POST /v1/plan HTTP/1.1\r\nHost: %s:%d\r\nContent-Type: %s\r\nContent-Length: %d\r\n"
            "Connection: keep-alive\r\n\r\n" % (host, port, ctype, len(body))).encode()
    r = {"ticks": 0, "planned": 0, "refused": 0, "other": 0, "reconnects": 0, "lat": []}
    reader = writer = None
    nxt = time.monotonic() + period * (i / max(1, out["robots"]))  # spread the robots over one period
    while True:
        now = time.monotonic()
        if nxt >= until:
            break
        if nxt > now:
            await asyncio.sleep(nxt - now)
        t = time.monotonic()
        # Ticks that passed while the last answer was outstanding are lost.
        missed = int((t - nxt) / period)
        r["ticks"] += 1 + missed
        nxt += period * (1 + missed)
        try:
            if writer is None:
                reader, writer = await asyncio.open_connection(host, port)
                r["reconnects"] += 1
            writer.write(head + body)
            await writer.drain()
            status, headers = await read_response(reader)
            r["lat"].append((time.monotonic() - t) * 1000.0)
            if status == 200:
                r["planned"] += 1
            elif status in (429, 503):
                r["refused"] += 1
            else:
                r["other"] += 1
            if headers.get("connection", "").lower() == "close":
                writer.close()
                writer = None
        except (ConnectionError, asyncio.IncompleteReadError, OSError, ValueError, IndexError):
            r["other"] += 1
            if writer is not None:
                writer.close()
            writer = None
    if writer is not None:
        writer.close()
    out["results"][i] = r


async def slow_client(host, port, until, stats):
    while time.monotonic() < until:
        try:
            reader, writer = await asyncio.open_connection(host, port)
            writer.write(b"POST /v1/plan HTTP/1.1\r\nHost: x\r\nX-Slow: ")
            await writer.drain()
            while time.monotonic() < until:
                try:
                    data = await asyncio.wait_for(reader.read(4096), timeout=1.0)
                    if not data:
                        stats["cut"] += 1
                        break
                    continue  # the 408; the close follows
                except asyncio.TimeoutError:
                    pass
                writer.write(b"a")
                await writer.drain()
            writer.close()
        except (ConnectionError, OSError):
            stats["cut"] += 1
            await asyncio.sleep(0.1)


def pct(xs, p):
    if not xs:
        return None
    xs = sorted(xs)
    return round(xs[min(len(xs) - 1, int(p / 100.0 * len(xs)))], 1)


async def main_async(a):
    u = urlparse(a.url)
    host, port = u.hostname, u.port or 80
    bodies, ctype = load_bodies(a.bodies, a.kind)
    out = {"robots": a.robots, "results": [None] * a.robots}
    stats = {"cut": 0}
    start = time.monotonic()
    cpu0 = time.process_time()
    until = start + a.seconds
    slow = [asyncio.ensure_future(slow_client(host, port, until, stats)) for _ in range(a.slow)]
    if a.slow:
        await asyncio.sleep(1.0)  # the slow clients are open before the robots start
        until += 1.0
    await asyncio.gather(*(robot(i, host, port, bodies, ctype, 1.0 / a.hz, until, out) for i in range(a.robots)))
    for s in slow:
        s.cancel()
    res = out["results"]
    lat = [x for r in res for x in r["lat"]]
    shares = [r["planned"] / r["ticks"] if r["ticks"] else 0.0 for r in res]
    print(json.dumps({
        "robots": a.robots, "hz": a.hz, "seconds": a.seconds, "slow_clients": a.slow, "kind": a.kind,
        "ticks": sum(r["ticks"] for r in res), "planned": sum(r["planned"] for r in res),
        "refused": sum(r["refused"] for r in res), "other": sum(r["other"] for r in res),
        "min_share": round(min(shares), 4), "mean_share": round(sum(shares) / len(shares), 4),
        "robots_below_99": sum(1 for s in shares if s < 0.99),
        "p50_ms": pct(lat, 50), "p99_ms": pct(lat, 99), "max_ms": round(max(lat), 1) if lat else None,
        "reconnects": sum(r["reconnects"] for r in res) - a.robots, "slow_cut": stats["cut"],
        "client_cpus": round((time.process_time() - cpu0) / (time.monotonic() - start), 2),
    }))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("url")
    p.add_argument("bodies")
    p.add_argument("--robots", type=int, default=10)
    p.add_argument("--hz", type=float, default=5.0)
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--slow", type=int, default=0)
    p.add_argument("--kind", choices=["json", "multipart"], default="json")
    asyncio.run(main_async(p.parse_args()))


if __name__ == "__main__":
    main()

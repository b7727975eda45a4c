#!/usr/bin/env python3
"""The Python client (client/python, issue 17 item 4), installed and run for real.

1. Installs client/python with pip into a temporary directory (from a copy of the
   folder: setuptools builds in the tree) and imports olivia_client from there.
2. Starts the real oliviad with the committed model on a free loopback port (a temp
   --data directory, robot / operator / admin tokens) and calls it through the client:
   service and identity (env defaults, token_file), plan with a PNG and LiDAR
   (points, bytes, a PCD file), retrieve and embeddings, images and captions (upload,
   add, JSONL import and export, review), Idempotency-Key round trips (a repeat is
   answered with the first answer where the served spec documents the header), an
   llu_update job followed to its end with progress (it also makes the second model
   version), models (list, activate, rollback), and error answers mapped to OliviaError.
3. The retry rules against a small local http.server that answers from a script and
   counts requests: 503/429 with Retry-After then 200, the jitter's bounds, the
   backoff cap, a POST without a key not retried and one with a key retried (same
   uuid4 on each try), idempotent POSTs retried without a key, timeouts, refused
   connections, and a keep-alive connection the server closed.

    python_client_test.py --oliviad build/release/server/oliviad --model model/default \
                          --package client/python [-v]

Exit 0 on success, 1 on a failure, 77 (ctest's SKIP_RETURN_CODE) only when pip or
setuptools is not available to /usr/bin/python3 (Debian: python3-pip,
python3-setuptools; scripts/bootstrap installs them).
"""
import argparse
import http.server
import importlib
import importlib.metadata
import json
import math
import os
import random
import secrets
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
import unittest
import uuid
import zlib
from datetime import datetime, timedelta, timezone
from email.utils import format_datetime

ARGS = None
WORKDIR = None
oc = None  # the installed olivia_client module


# ---- install ------------------------------------------------------------------------

def install_package(package_dir, workdir):
    """pip install --target; returns the imported module. Exits 77 without pip."""
    probe = subprocess.run([sys.executable, "-c", "import setuptools, pip"], capture_output=True)
    if probe.returncode != 0:
        print("python_client_test: skipped: pip or setuptools is missing for "
              f"{sys.executable} (python3-pip, python3-setuptools; scripts/bootstrap)")
        sys.exit(77)
    src = os.path.join(workdir, "src")
    site = os.path.join(workdir, "site")
    shutil.copytree(package_dir, src, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    cmd = [sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index",
           "--no-cache-dir", "--disable-pip-version-check", "--root-user-action=ignore", "--quiet",
           "--target", site, src]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        raise RuntimeError(f"pip install failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
    sys.path.insert(0, site)
    mod = importlib.import_module("olivia_client")
    if not os.path.abspath(mod.__file__).startswith(os.path.abspath(site) + os.sep):
        raise RuntimeError(f"olivia_client was imported from {mod.__file__}, not from {site}")
    return mod


# ---- inputs -------------------------------------------------------------------------

def png(w, h, seed):
    """An RGB PNG built by hand (zlib): a gradient and a block that depend on seed."""
    rows = bytearray()
    for y in range(h):
        rows.append(0)
        for x in range(w):
            block = 30 + seed % 25 <= x < 55 + seed % 25 and 15 + seed % 10 <= y < 45
            rows += bytes(((x * 3 + seed * 53) % 256, (y * 5 + seed * 29) % 256,
                           (seed * 71) % 256 if block else (x + y + seed) % 256))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)) +
            chunk(b"IDAT", zlib.compress(bytes(rows))) + chunk(b"IEND", b""))


def ring(n, r=3.0):
    """n LiDAR points on a circle of radius r around the robot, 0.2 m up."""
    return [(r * math.cos(2 * math.pi * i / n), r * math.sin(2 * math.pi * i / n), 0.2) for i in range(n)]


def pcd_ascii(points):
    head = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
            f"WIDTH {len(points)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(points)}\nDATA ascii\n")
    return (head + "".join(f"{x:.4f} {y:.4f} {z:.4f}\n" for x, y, z in points)).encode()


# ---- the daemon ---------------------------------------------------------------------

class Daemon:
    def __init__(self, oliviad, model, workdir):
        self.tokens = {role: "olv_" + secrets.token_hex(24) for role in ("robot", "operator", "admin")}
        tokens_path = os.path.join(workdir, "tokens")
        with open(tokens_path, "w") as f:
            for role, tok in self.tokens.items():
                f.write(f"{role} py-{role} {tok}\n")
        self.log_path = os.path.join(workdir, "oliviad.log")
        self.log = open(self.log_path, "w")
        self.proc = subprocess.Popen(
            [oliviad, "--listen", "127.0.0.1:0", "--data", os.path.join(workdir, "var"), "--model", model,
             "--tokens", tokens_path, "--drain", "1", "--access-log", "errors"],
            stdout=subprocess.DEVNULL, stderr=self.log)
        self.port = None
        deadline = time.time() + 60
        while time.time() < deadline and self.port is None:
            if self.proc.poll() is not None:
                raise RuntimeError(f"oliviad exited with {self.proc.returncode}:\n{self.log_text()}")
            for line in self.log_text().splitlines():
                if '"listening"' in line:
                    self.port = json.loads(line)["port"]
            time.sleep(0.05)
        if self.port is None:
            raise RuntimeError("oliviad did not start:\n" + self.log_text())
        self.url = f"http://127.0.0.1:{self.port}"

    def log_text(self):
        with open(self.log_path) as f:
            return f.read()

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()


class DaemonTest(unittest.TestCase):
    """Against the real oliviad. Tests run in name order and share what they made."""

    d = None
    made = {}

    @classmethod
    def setUpClass(cls):
        cls.d = Daemon(ARGS.oliviad, ARGS.model, WORKDIR)
        cls.op = cls.client("operator")
        cls.robot = cls.client("robot")
        cls.admin = cls.client("admin")
        cls.op.wait_ready(timeout=60)

    @classmethod
    def tearDownClass(cls):
        if cls.d is not None:
            cls.d.stop()

    @classmethod
    def client(cls, role, **kw):
        return oc.Client(cls.d.url, cls.d.tokens[role], **kw)

    def assertError(self, status, type_, fn, *args, **kw):
        with self.assertRaises(oc.OliviaError) as cm:
            fn(*args, **kw)
        e = cm.exception
        self.assertEqual((e.status, e.type), (status, type_), str(e))
        self.assertTrue(e.message, "an error without a message")
        return e

    # ---- service, identity, configuration

    def test_10_service_and_identity(self):
        h = self.op.health()
        self.assertEqual(h.status, "ok")
        self.assertEqual(self.op.version(), oc.__version__,
                         "olivia_client.__version__ (client/python/olivia_client/client.py) is not the daemon's "
                         "version (CMakeLists.txt project VERSION)")
        self.assertEqual(importlib.metadata.version("olivia_client"), oc.__version__)  # what pip installed
        r = self.op.ready()
        self.assertEqual((r.status, r.store), ("ready", "ok"))
        self.assertTrue(r.model_version)
        for role in ("robot", "operator", "admin"):
            me = self.client(role).whoami()
            self.assertEqual((me.role, me.token, me.auth), (role, f"py-{role}", "tokens"))
        self.assertEqual(self.op.openapi()["info"]["title"], "oliviad REST API")
        self.assertIn("olivia_", self.op.metrics())

    def test_11_env_defaults_and_token_file(self):
        saved = {k: os.environ.get(k) for k in (oc.ENV_SERVER, oc.ENV_TOKEN)}
        self.assertEqual((oc.ENV_SERVER, oc.ENV_TOKEN), ("OLIVIA_SERVER", "OLIVIA_TOKEN"))
        try:
            os.environ[oc.ENV_SERVER] = self.d.url
            os.environ[oc.ENV_TOKEN] = self.d.tokens["operator"]
            c = oc.Client()
            self.assertEqual(c.server, self.d.url)
            self.assertEqual(c.whoami().role, "operator")
            self.assertEqual(oc.Client(token=self.d.tokens["robot"]).whoami().role, "robot")  # an argument wins
            self.assertError(401, "unauthorized", oc.Client(token="").whoami)  # "" sends none
            path = os.path.join(WORKDIR, "admin.token")
            with open(path, "w") as f:
                f.write(f"# the admin token\n\n  {self.d.tokens['admin']}  \n")
            self.assertEqual(oc.Client(token_file=path).whoami().role, "admin")  # the file wins over the env
            with open(path, "w") as f:
                f.write(f"admin py-admin {self.d.tokens['admin']}\n")  # the daemon's --tokens format
            with self.assertRaises(ValueError):
                oc.Client(token_file=path)
            with self.assertRaises(ValueError):
                oc.Client(token="x", token_file=path)
            self.assertNotIn(self.d.tokens["operator"], repr(c))
            del os.environ[oc.ENV_SERVER], os.environ[oc.ENV_TOKEN]
            bare = oc.Client()
            self.assertEqual((bare.server, bare.transport.token), (oc.DEFAULT_SERVER, None))
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v

    # ---- planning and embeddings

    def test_20_plan(self):
        frame = png(96, 72, 1)
        p = self.robot.plan(frame, goal=(4.0, 0.5, 0.0), lidar=ring(64), velocity=(0.3, 0.05),
                            robot_id="py-bot", store=True)
        self.assertEqual(p.model_version, self.op.ready().model_version)
        self.assertGreaterEqual(len(p.trajectories), 2)
        self.assertTrue(0 <= p.selected < len(p.trajectories))
        self.assertIs(p.selected_trajectory, p.trajectories[p.selected])
        for t in p.trajectories:
            self.assertTrue(t.poses)
            self.assertTrue(all(math.isfinite(v) for q in t.poses for v in (q.x, q.y, q.phi, q.t)))
            self.assertEqual([q.t for q in t.poses], sorted(q.t for q in t.poses))
        self.assertAlmostEqual(sum(t.score for t in p.trajectories), 1.0, places=3)
        self.assertTrue(math.isfinite(p.v) and math.isfinite(p.omega))
        self.assertEqual(p.lidar_points, 64)
        self.assertIn(p.buffer, ("queued", "sampled_out", "queue_full"))
        self.assertIn(p.goal["mode"], ("track", "turn_to_goal", "align", "reached"))
        self.assertTrue(p.shield["enabled"])
        self.assertEqual(len(p.image_sha256), 64)
        self.assertIn("total", p.timing_ms)
        self.assertIsNotNone(p.context)  # the committed model has a bank
        self.assertEqual(p.raw["control"], {"v": p.v, "omega": p.omega})

        # The same scan as float32 bytes, as a PCD file (format from the extension), and
        # the frame from a file; store off, shield off, at rest, no heading at the goal.
        raw = struct.pack("<192f", *[c for pt in ring(64) for c in pt])
        q = self.robot.plan(frame, goal=oc.Goal(4.0, 0.5), lidar=raw, store=False, shield=False)
        self.assertEqual((q.buffer, q.lidar_points, q.shield["enabled"]), ("off", 64, False))
        img_path = os.path.join(WORKDIR, "frame.png")
        pcd_path = os.path.join(WORKDIR, "scan.pcd")
        with open(img_path, "wb") as f:
            f.write(frame)
        with open(pcd_path, "wb") as f:
            f.write(pcd_ascii(ring(32)))
        q = self.robot.plan(img_path, goal={"x": 2.0, "y": -1.0}, lidar=pcd_path, velocity=oc.Velocity(0.2),
                            store=False)
        self.assertEqual(q.lidar_points, 32)
        self.assertEqual(oc.lidar_json(pcd_path)["format"], "pcd")
        self.assertError(400, "invalid_request", self.robot.plan, frame, goal=(1.0, 0.0), lidar=b"\x00" * 13)

    def test_30_retrieve_and_embed(self):
        frame = png(96, 72, 2)
        r = self.robot.retrieve(frame, k=3)
        self.assertEqual(len(r.results), 3)
        self.assertGreater(r.bank_size, 3)
        sims = [h.similarity for h in r.results]
        self.assertEqual(sims, sorted(sims, reverse=True))
        self.assertTrue(all(h.caption for h in r.results))
        e = self.robot.embed_images([frame, png(80, 60, 3)])
        t = self.robot.embed_texts(["a corridor with two people walking", "an open hall"])
        self.assertEqual((len(e.embeddings), len(t.embeddings)), (2, 2))
        self.assertEqual(e.dim, t.dim)
        for row in e.embeddings + t.embeddings:
            self.assertEqual(len(row), e.dim)
            self.assertAlmostEqual(math.sqrt(sum(x * x for x in row)), 1.0, places=3)
        # retrieve's best caption is the nearest text of the bank to the frame's E_I
        best = self.robot.embed_texts([r.results[0].caption]).embeddings[0]
        cos = sum(a * b for a, b in zip(self.robot.embed_images(frame).embeddings[0], best))
        self.assertAlmostEqual(cos, r.results[0].similarity, places=3)

    # ---- images and captions

    def test_40_images_and_captions(self):
        frames = [png(96, 72, 10 + i) for i in range(6)]
        up = self.op.upload_images(frames, robot_id="py-bot")
        self.assertEqual([im.created for im in up], [True] * 6)
        again = self.op.upload_images(frames[0])
        self.assertEqual((again[0].id, again[0].created), (up[0].id, False))  # dedup by sha256
        ids = [im.id for im in up]
        self.assertEqual(self.op.get_image_content(ids[0]), frames[0])
        listed = self.op.list_images(robot_id="py-bot", limit=2)
        self.assertEqual(len(listed), 2)
        self.assertIsNotNone(listed.next_cursor)
        self.assertTrue(set(ids) <= {im.id for im in self.op.iter_images(robot_id="py-bot", page_size=2)})

        # Operator captions (accepted) on the first four: the llu_update batch below.
        texts = ["a man walks toward the robot on the left", "two nurses talk in the middle of the hall",
                 "a wet floor sign stands on the right", "a child runs across the corridor"]
        caps = [self.op.add_caption(i, long=t, short=t) for i, t in zip(ids[:4], texts)]
        self.assertEqual({c.status for c in caps}, {"accepted"})
        self.assertEqual(caps[0].source, "operator:py-operator")

        # Teacher captions by JSONL import (pending), one bad line, then the same again.
        lines = [{"image_id": ids[4], "long": "An open hall, nobody near.", "short": "open hall",
                  "source": "teacher:gpt-4o"},
                 {"image_sha256": up[5].sha256, "long": "A lift lobby with a queue.", "short": "lift queue",
                  "source": "teacher:gpt-4o"},
                 {"image_id": 999999, "long": "x", "short": "y", "source": "teacher:gpt-4o"}]
        res = self.op.import_captions(lines)
        self.assertEqual((res.lines, res.ok, res.created, res.failed), (3, 2, 2, 1))
        self.assertEqual([x.ok for x in res.results], [True, True, False])
        self.assertEqual(res.results[2].error["type"], "not_found")
        self.assertEqual(res.results[1].image_id, ids[5])
        jsonl_path = os.path.join(WORKDIR, "captions.jsonl")
        with open(jsonl_path, "w") as f:
            f.write("".join(json.dumps(x) + "\n" for x in lines[:2]))
        res2 = self.op.import_captions_file(jsonl_path)
        self.assertEqual((res2.ok, res2.created), (2, 0))  # idempotent
        pending = [x.caption_id for x in res.results[:2]]

        # Review: accept one, reject the other; the revisions say so.
        self.assertEqual(self.op.accept_caption(pending[0]).status, "accepted")
        rej = self.op.reject_caption(pending[1])
        self.assertEqual(rej.status, "rejected")
        self.assertEqual(rej.reviewer, "py-operator")
        edited = self.op.update_caption(caps[0].id, short="a man, left")
        self.assertEqual(edited.short, "a man, left")
        got = self.op.get_caption(caps[0].id)
        self.assertEqual(got.revision, 2)
        self.assertEqual(len(got.revisions), 2)
        self.assertEqual(self.op.list_captions(status="rejected").items[0].id, pending[1])

        # Export: every caption with its image's sha256; JSONL text and parsed.
        exported = {c.id: c for c in self.op.export_captions()}
        self.assertTrue({c.id for c in caps} | set(pending) <= set(exported))
        self.assertEqual(exported[pending[0]].image_sha256, up[4].sha256)
        self.assertEqual(exported[caps[0].id].revision_count, 2)
        accepted = self.op.export_captions_jsonl(status="accepted").splitlines()
        self.assertEqual(len(accepted), 5)
        self.assertTrue(all(json.loads(x)["status"] == "accepted" for x in accepted))
        DaemonTest.made["batch"] = ids[:4]

    def test_45_idempotency_keys_reach_the_daemon(self):
        # The daemon takes the client's keys (uuid4, or the caller's own) on every POST that
        # creates something. Where its spec documents the header (issue 17, item 10), a
        # repeat with the same key must be answered with the first answer.
        spec = self.op.openapi()
        honoured = any(p.get("$ref", "").endswith("/IdempotencyKey") or p.get("name") == "Idempotency-Key"
                       for p in spec["paths"]["/v1/jobs"]["post"].get("parameters", []))
        key = "py-client-" + secrets.token_hex(8)
        first = self.op.rebuild_bank(idempotency_key=key)
        again = self.op.rebuild_bank(idempotency_key=key) if honoured else None
        if honoured:
            self.assertEqual(again.id, first.id, "a repeat with the same Idempotency-Key made a second job")
        self.assertTrue(self.op.wait_job(first.id, timeout=60).succeeded)
        self.op.rebuild_bank()  # a fresh uuid4 key: a new job
        for j in self.op.iter_jobs(state="queued"):
            self.op.wait_job(j.id, timeout=60)
        for j in self.op.iter_jobs(state="running"):
            self.op.wait_job(j.id, timeout=60)

    # ---- a job with progress, then models

    def test_50_llu_update_job_with_progress(self):
        ids = DaemonTest.made.get("batch")
        self.assertIsNotNone(ids, "test_40 made no batch")
        before = self.op.ready().model_version
        job = self.op.create_job("llu_update", {"image_ids": ids, "steps": 6, "lr": 1e-3})
        self.assertEqual(job.kind, "llu_update")
        self.assertIn(job.state, ("queued", "running"))
        seen = []
        done = self.op.wait_job(job.id, on_progress=seen.append, timeout=90)
        self.assertEqual(done.state, "succeeded", f"{done.error} {done.metrics}")
        self.assertTrue(seen, "on_progress was never called")
        self.assertEqual(seen[-1].state, "succeeded")
        fractions = [j.progress.fraction for j in seen]
        self.assertEqual(fractions, sorted(fractions))
        self.assertGreaterEqual(len({j.progress.step for j in seen}), 2, [j.progress for j in seen])
        self.assertTrue(done.metrics.get("activated"), done.metrics)
        new = done.metrics["model_version"]
        self.assertNotEqual(new, before)
        self.assertEqual(self.op.ready().model_version, new)
        # Polling (no stream) on a finished job returns at once.
        self.assertEqual(self.op.wait_job(job.id, stream=False, timeout=5).state, "succeeded")
        self.assertIn(job.id, [j.id for j in self.op.list_jobs(kind="llu_update").items])
        self.assertError(409, "conflict", self.op.cancel_job, job.id)  # it already finished
        DaemonTest.made["versions"] = (before, new)

    def test_60_models_activate_and_rollback(self):
        versions = DaemonTest.made.get("versions")
        self.assertIsNotNone(versions, "test_50 made no new version")
        parent, child = versions
        models = {m.version: m for m in self.robot.list_models()}
        self.assertTrue(models[child].serving and models[child].active)
        self.assertEqual(models[child].parent, parent)
        self.assertEqual(self.robot.get_model(child).version, child)

        back = self.op.rollback()  # to the served version's parent
        self.assertEqual((back.version, back.previous), (parent, child))
        self.assertTrue(back.serving)
        self.assertEqual(self.robot.plan(png(96, 72, 1), goal=(3.0, 0.0), store=False).model_version, parent)
        e = self.assertError(0, "conflict", self.op.rollback)  # the bundled model has no parent
        self.assertIn(parent, e.message)
        again = self.op.activate_model(child)
        self.assertEqual((again.version, again.previous), (child, parent))
        self.assertEqual(self.op.activate_model(child).version, child)  # idempotent
        self.assertEqual(self.op.rollback(to=parent).version, parent)
        self.assertError(404, "not_found", self.op.activate_model, "no-such-version")

    # ---- errors

    def test_70_errors(self):
        e = self.assertError(404, "not_found", self.op.get_job, 999999)
        self.assertTrue(e.request_id)
        self.assertIn("404 not_found", str(e))
        self.assertError(403, "forbidden", self.robot.list_images)
        self.assertError(401, "unauthorized", oc.Client(self.d.url, "olv_" + "0" * 48).whoami)
        self.assertError(400, "invalid_request", self.robot.retrieve, png(64, 48, 4), k=0)
        self.assertError(415, "unsupported_media_type", self.op.upload_images, b"not an image")
        self.assertError(400, "invalid_request", self.op.create_job, "bogus")
        self.assertError(404, "not_found", self.op.get_caption, 999999)
        made = self.admin.create_token("robot", "py-extra")
        self.assertEqual((made["name"], made["role"]), ("py-extra", "robot"))
        self.assertEqual(oc.Client(self.d.url, made["token"]).whoami().token, "py-extra")
        self.assertError(409, "conflict", self.admin.create_token, "robot", "py-extra")  # the name exists
        self.assertIn("py-extra", [t.name for t in self.admin.list_tokens()])
        self.admin.revoke_token("py-extra")
        self.assertError(401, "unauthorized", oc.Client(self.d.url, made["token"]).whoami)
        self.assertError(403, "forbidden", self.op.list_tokens)
        with self.assertRaises(ValueError):
            self.op.get_job(0)  # refused before any request
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()
        self.assertError(0, "unreachable", oc.Client(f"http://127.0.0.1:{port}", "x", retry=0).health)


# ---- the retry rules, against a scripted local server ---------------------------------

class Scripted(http.server.ThreadingHTTPServer):
    """Answers each path from a list of (status, headers, body, action); the last entry
    repeats. Records every request: (method, path, headers, client port, body)."""

    daemon_threads = True

    def __init__(self):
        super().__init__(("127.0.0.1", 0), Handler)
        self.script = {}
        self.seen = []
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
        self.thread.start()
        self.url = f"http://127.0.0.1:{self.server_address[1]}"

    def answer(self, path, *entries):
        self.script[path] = list(entries)

    def next_for(self, path):
        with self.lock:
            entries = self.script.get(path) or [(404, {}, {"error": {"code": 404, "type": "not_found",
                                                                     "message": "no script for " + path}}, None)]
            return entries.pop(0) if len(entries) > 1 else entries[0]

    def requests(self, path=None):
        with self.lock:
            return [s for s in self.seen if path is None or s[1] == path]

    def handle_error(self, request, client_address):
        if not isinstance(sys.exc_info()[1], ConnectionError):  # a client that timed out and left
            super().handle_error(request, client_address)

    def stop(self):
        self.shutdown()
        self.server_close()


class Handler(http.server.BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"

    def log_message(self, *a):
        pass

    def handle_any(self):
        n = int(self.headers.get("Content-Length") or 0)
        body = self.rfile.read(n) if n else b""
        path = self.path.split("?")[0]
        with self.server.lock:
            self.server.seen.append((self.command, path, dict(self.headers), self.client_address[1], body))
        status, headers, body, action = self.server.next_for(path)
        if action == "slow":
            time.sleep(1.0)
        data = json.dumps(body).encode() if not isinstance(body, bytes) else body
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        for k, v in headers.items():
            self.send_header(k, v)
        self.end_headers()
        self.wfile.write(data)
        if action == "drop":
            self.close_connection = True  # closed without "Connection: close": looks alive to the client

    do_GET = do_POST = do_PATCH = do_DELETE = handle_any


HEALTH = {"status": "ok", "version": "0.0.0", "commit": "test"}
JOB = {"id": 7, "kind": "rebuild_bank", "state": "queued", "params": {}, "progress": {"fraction": 0, "step": 0,
       "loss": None}, "metrics": {}, "error": None, "attempts": 0, "cancel_requested": False, "heartbeat_at": None,
       "created_at": "2026-01-01T00:00:00.000Z", "started_at": None, "finished_at": None}


def overloaded(status=503, retry_after=None):
    h = {} if retry_after is None else {"Retry-After": str(retry_after)}
    return (status, h, {"error": {"code": status, "type": "overloaded", "message": "busy"}}, None)


class RetryTest(unittest.TestCase):
    def setUp(self):
        self.s = Scripted()
        self.events = []
        self.clients = []

    def tearDown(self):
        for c in self.clients:
            c.close()
        self.s.stop()

    def client(self, **kw):
        kw.setdefault("retry", oc.RetryPolicy(max_retries=3, backoff=0.01, jitter=0.25))
        c = oc.Client(self.s.url, "tok", on_retry=self.events.append, **kw)
        self.clients.append(c)
        return c

    def test_retry_after_is_honoured_then_200(self):
        self.s.answer("/healthz", overloaded(503, 1), (200, {}, HEALTH, None))
        t0 = time.monotonic()
        h = self.client().health()
        took = time.monotonic() - t0
        self.assertEqual(h.status, "ok")
        self.assertEqual(len(self.s.requests("/healthz")), 2)
        self.assertEqual(len(self.events), 1)
        ev = self.events[0]
        self.assertEqual((ev.attempt, ev.status, ev.retry_after, ev.method), (0, 503, 1.0, "GET"))
        self.assertTrue(1.0 <= ev.wait <= 1.25, ev.wait)  # Retry-After, lengthened by at most the jitter
        self.assertGreaterEqual(took, 1.0)
        self.assertEqual(self.s.requests()[0][2].get("Authorization"), "Bearer tok")

    def test_backoff_doubles_with_bounded_jitter(self):
        self.s.answer("/v1/jobs/7", overloaded(503), overloaded(429), overloaded(503, 0), overloaded(429),
                      (200, {}, JOB, None))
        job = self.client(retry=oc.RetryPolicy(max_retries=4, backoff=0.02, jitter=0.5)).get_job(7)
        self.assertEqual((job.id, job.state), (7, "queued"))
        self.assertEqual(len(self.s.requests()), 5)
        self.assertEqual([e.status for e in self.events], [503, 429, 503, 429])
        for e in self.events:
            base = 0.02 * 2 ** e.attempt
            self.assertTrue(base <= e.wait <= base * 1.5, (e.attempt, e.wait))
        # The jitter spreads the waits over [d, d * (1 + jitter)] (a seeded draw of many).
        rng = random.Random(1)
        p = oc.RetryPolicy(backoff=1.0, jitter=0.25)
        fractions = [p.wait(0, None, rng) - 1.0 for _ in range(400)]
        self.assertTrue(all(0.0 <= f <= 0.25 for f in fractions))
        self.assertLess(min(fractions), 0.025)
        self.assertGreater(max(fractions), 0.225)
        self.assertEqual(oc.RetryPolicy(jitter=0.0).wait(2, None, rng), 0.4)

    def test_long_retry_after_is_capped_and_retries_run_out(self):
        self.s.answer("/healthz", overloaded(503, 30))
        with self.assertRaises(oc.OliviaError) as cm:
            self.client(retry=oc.RetryPolicy(max_retries=2, backoff=0.01, max_backoff=0.05, jitter=0.2)).health()
        e = cm.exception
        self.assertEqual((e.status, e.type, e.retry_after), (503, "overloaded", 30.0))
        self.assertEqual(len(self.s.requests()), 3)
        self.assertTrue(all(0.05 <= ev.wait <= 0.06 for ev in self.events), [ev.wait for ev in self.events])

    def test_post_without_key_is_not_retried(self):
        self.s.answer("/v1/jobs", overloaded(503, 0), (201, {}, JOB, None))
        with self.assertRaises(oc.OliviaError) as cm:
            self.client(idempotency_keys=False).create_job("rebuild_bank")
        self.assertEqual((cm.exception.status, cm.exception.retry_after), (503, 0.0))
        seen = self.s.requests("/v1/jobs")
        self.assertEqual(len(seen), 1)
        self.assertNotIn("Idempotency-Key", seen[0][2])
        self.assertEqual(self.events, [])
        # A caption edit is never keyed, so never retried either.
        self.s.answer("/v1/captions/5", overloaded(503, 0), (200, {}, {"id": 5}, None))
        with self.assertRaises(oc.OliviaError):
            self.client().update_caption(5, long="new text")
        self.assertEqual(len(self.s.requests("/v1/captions/5")), 1)

    def test_post_with_key_is_retried_with_the_same_key(self):
        self.s.answer("/v1/jobs", overloaded(503, 0), overloaded(429, 0), (201, {}, JOB, None))
        job = self.client().create_job("rebuild_bank")
        self.assertEqual(job.id, 7)
        seen = self.s.requests("/v1/jobs")
        self.assertEqual(len(seen), 3)
        keys = {s[2].get("Idempotency-Key") for s in seen}
        self.assertEqual(len(keys), 1, keys)
        key = keys.pop()
        self.assertEqual(uuid.UUID(key).version, 4)
        self.assertEqual([json.loads(x[4]) for x in seen], [{"kind": "rebuild_bank"}] * 3)
        # Each call gets its own key; an explicit key is sent as given.
        self.s.answer("/v1/jobs", (201, {}, JOB, None))
        self.client().create_job("rebuild_bank")
        self.client().create_job("rebuild_bank", idempotency_key="nightly-rebuild-42")
        later = [s[2].get("Idempotency-Key") for s in self.s.requests("/v1/jobs")[3:]]
        self.assertNotEqual(later[0], key)
        self.assertEqual(later[1], "nightly-rebuild-42")
        # 409 idempotency_key_in_progress (the first try still runs) is retried when keyed;
        # any other 409 is an answer.
        busy = (409, {"Retry-After": "0"}, {"error": {"code": 409, "type": "idempotency_key_in_progress",
                                                      "message": "the first request with this key still runs"}}, None)
        self.s.answer("/v1/bank:rebuild", busy, (202, {}, {"job": JOB}, None))
        self.assertEqual(self.client().rebuild_bank().id, 7)
        self.assertEqual(len(self.s.requests("/v1/bank:rebuild")), 2)
        self.s.answer("/v1/jobs/7/cancel", (409, {}, {"error": {"code": 409, "type": "conflict",
                                                                "message": "job 7 already succeeded"}}, None))
        with self.assertRaises(oc.OliviaError) as cm:
            self.client().cancel_job(7)
        self.assertEqual(cm.exception.type, "conflict")
        self.assertEqual(len(self.s.requests("/v1/jobs/7/cancel")), 1)

    def test_idempotent_post_is_retried_without_a_key(self):
        plan = {"model_version": "v", "trajectories": [{"poses": [[0, 0, 0, 0], [1, 0, 0, 0.4]], "score": 1.0}],
                "selected": 0, "control": {"v": 0.1, "omega": 0.0}, "goal": {}, "shield": {"enabled": True},
                "context": None, "image_id": None, "image_sha256": "0" * 64, "buffer": "off", "lidar_points": 0,
                "timing_ms": {"total": 1.0}}
        self.s.answer("/v1/plan", overloaded(503, 0), (200, {}, plan, None))
        p = self.client(idempotency_keys=False).plan(png(8, 8, 0), goal=(1.0, 0.0))
        self.assertEqual((p.v, p.selected_trajectory.poses[1].t), (0.1, 0.4))
        seen = self.s.requests("/v1/plan")
        self.assertEqual(len(seen), 2)
        self.assertNotIn("Idempotency-Key", seen[0][2])
        self.assertEqual(seen[0][2].get("Content-Type"), "application/json")
        sent = json.loads(seen[0][4])
        self.assertEqual((sent["goal"], sent["image"][:8]), ({"x": 1.0, "y": 0.0}, "iVBORw0K"))

    def test_timeouts(self):
        self.s.answer("/v1/jobs", (201, {}, JOB, "slow"))
        with self.assertRaises(oc.OliviaError) as cm:
            self.client(timeout=0.3, idempotency_keys=False).create_job("rebuild_bank")
        self.assertEqual((cm.exception.status, cm.exception.type), (0, "unreachable"))
        self.assertEqual(len(self.s.requests("/v1/jobs")), 1)  # it may have run: not sent again
        with self.assertRaises(oc.OliviaError):
            self.client(timeout=0.3, retry=oc.RetryPolicy(max_retries=1, backoff=0.01)).create_job("rebuild_bank")
        self.assertEqual(len(self.s.requests("/v1/jobs")), 3)  # keyed: sent twice

    def test_refused_connection_is_retried_for_any_request(self):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()
        c = oc.Client(f"http://127.0.0.1:{port}", retry=oc.RetryPolicy(max_retries=2, backoff=0.01),
                      idempotency_keys=False, on_retry=self.events.append)
        with self.assertRaises(oc.OliviaError) as cm:
            c.create_job("rebuild_bank")
        self.assertEqual((cm.exception.status, cm.exception.type), (0, "unreachable"))
        self.assertEqual([(e.status, type(e.error).__name__) for e in self.events],
                         [(0, "ConnectionRefusedError")] * 2)

    def test_a_closed_keep_alive_connection_is_replaced(self):
        self.s.answer("/healthz", (200, {}, HEALTH, "drop"), (200, {}, HEALTH, None))
        c = self.client()
        self.assertEqual(c.health().status, "ok")
        self.assertEqual(c.health().status, "ok")
        self.assertEqual(c.health().status, "ok")
        seen = self.s.requests("/healthz")
        self.assertEqual(len(seen), 3)
        self.assertEqual(self.events, [])  # not a retry: the request had not reached anyone
        self.assertNotEqual(seen[0][3], seen[1][3])  # a new connection after the drop
        self.assertEqual(seen[1][3], seen[2][3])     # then kept alive

    def test_parse_retry_after(self):
        now = datetime(2026, 1, 1, 12, 0, 0, tzinfo=timezone.utc)
        p = oc.parse_retry_after
        self.assertEqual(p("120"), 120.0)
        self.assertEqual(p(" 0 "), 0.0)
        self.assertEqual(p("99999"), 3600.0)
        self.assertIsNone(p("-1"))
        self.assertIsNone(p("soon"))
        self.assertIsNone(p(None))
        self.assertEqual(p(format_datetime(now + timedelta(seconds=30), usegmt=True), now=now), 30.0)
        self.assertEqual(p(format_datetime(now - timedelta(seconds=30), usegmt=True), now=now), 0.0)

    def test_wait_job_reads_events_and_polls_when_refused(self):
        running = dict(JOB, state="running", progress={"fraction": 0.5, "step": 3, "loss": 0.7})
        done = dict(JOB, state="succeeded", progress={"fraction": 1.0, "step": 6, "loss": 0.4})
        sse = (f"event: progress\ndata: {json.dumps(running)}\n\n: keep-alive\n\n"
               f"event: progress\ndata: {json.dumps(done)}\n\nevent: end\ndata: {json.dumps(done)}\n\n").encode()
        self.s.answer("/v1/jobs/7/events", (200, {}, sse, None))
        self.s.answer("/v1/jobs/7", (200, {}, done, None))
        seen = []
        job = self.client().wait_job(7, on_progress=seen.append, timeout=5)
        self.assertEqual(job.state, "succeeded")
        self.assertEqual([(j.state, j.progress.step) for j in seen], [("running", 3), ("succeeded", 6)])
        events = list(self.client().job_events(7))
        self.assertEqual([e.event for e in events], ["progress", "progress", "end"])
        self.assertEqual(events[2].job.progress.loss, 0.4)
        # The daemon caps open streams (429): poll at once, without retrying the stream.
        self.s.answer("/v1/jobs/8/events", overloaded(429))
        self.s.answer("/v1/jobs/8", (200, {}, dict(running, id=8), None), (200, {}, dict(done, id=8), None))
        seen = []
        job = self.client().wait_job(8, on_progress=seen.append, poll_interval=0.01, timeout=5)
        self.assertEqual([j.state for j in seen], ["running", "succeeded"])
        self.assertEqual(len(self.s.requests("/v1/jobs/8/events")), 1)
        self.assertEqual(self.events, [])
        self.s.answer("/v1/jobs/9/events", overloaded(429))
        self.s.answer("/v1/jobs/9", (200, {}, dict(running, id=9), None))
        with self.assertRaises(oc.OliviaError) as cm:
            self.client().wait_job(9, poll_interval=0.01, timeout=0.1)
        self.assertEqual((cm.exception.status, cm.exception.type), (0, "timeout"))

    def test_error_bodies(self):
        self.s.answer("/v1/jobs/9", (500, {"X-Request-Id": "abc-1"}, b"<html>proxy error</html>", None))
        with self.assertRaises(oc.OliviaError) as cm:
            self.client().get_job(9)
        e = cm.exception
        self.assertEqual((e.status, e.type, e.request_id), (500, "http_500", "abc-1"))
        self.assertIn("proxy error", e.message)
        self.s.answer("/v1/jobs/10", (200, {}, b"not json", None))
        with self.assertRaises(oc.OliviaError) as cm:
            self.client().get_job(10)
        self.assertEqual(cm.exception.type, "bad_response")


def main():
    global ARGS, WORKDIR, oc
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--oliviad", required=True)
    ap.add_argument("--model", required=True)
    ap.add_argument("--package", required=True, help="client/python")
    ap.add_argument("-v", "--verbose", action="store_true")
    ARGS, rest = ap.parse_known_args()
    t0 = time.time()
    WORKDIR = tempfile.mkdtemp(prefix="olivia-pyclient-")
    try:
        oc = install_package(ARGS.package, WORKDIR)
        print(f"python_client_test: installed olivia_client {oc.__version__} into {WORKDIR}/site "
              f"in {time.time() - t0:.1f} s")
        prog = unittest.main(argv=[sys.argv[0]] + rest, exit=False, verbosity=2 if ARGS.verbose else 1)
        ok = prog.result.wasSuccessful()
        if not ok and DaemonTest.d is not None:
            print("---- oliviad log (tail) ----\n" + "\n".join(DaemonTest.d.log_text().splitlines()[-40:]))
        print(f"python_client_test: {'ok' if ok else 'FAIL'} in {time.time() - t0:.1f} s")
        return 0 if ok else 1
    finally:
        shutil.rmtree(WORKDIR, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())

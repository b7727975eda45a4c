#!/usr/bin/env python3
"""The API contract (issue 17, item 3): server/api/openapi.json against itself and
against the real daemon.

1. The document: OpenAPI 3.0 structure, a unique camelCase operationId (a verb first)
   on every operation, a schema on every JSON answer, every $ref resolving, every
   schema a valid JSON Schema whose `required` names exist, path templates matching
   their parameters, roles (x-role) matching security.
2. The daemon: starts the real oliviad with the committed model and three tokens,
   calls every operation (success, and errors: no token, a lesser role, a foreign Host,
   bad input, unknown ids), and validates every answer against the schema the spec
   gives for its route, status and media type. Objects are checked strictly (a field
   the spec does not name fails), nullable is honoured, error bodies must carry
   code == HTTP status; JSONL lines (x-ndjson-item) and server-sent events
   (x-event-data) are validated too.

    contract_test.py --oliviad build/release/server/oliviad --model model/default \
                     --spec server/api/openapi.json [-v]

Exit 0 on success, 1 on a contract violation, 77 (ctest's SKIP_RETURN_CODE) only when
the jsonschema module (Debian: python3-jsonschema) is not importable.
"""
import argparse
import base64
import copy
import http.client
import json
import math
import os
import re
import secrets
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
import zlib

try:
    import jsonschema
except ImportError:
    print("contract_test: skipped: python3-jsonschema is not installed (scripts/bootstrap)")
    sys.exit(77)

METHODS = ("get", "put", "post", "delete", "options", "head", "patch", "trace")
# First word of an operationId.
VERBS = {"get", "list", "create", "update", "delete", "upload", "import", "export", "plan", "retrieve", "embed",
         "run", "rebuild", "stream", "cancel", "activate", "revoke"}
ROLES = ("none", "robot", "operator", "admin")


class Violations:
    def __init__(self):
        self.items = []

    def add(self, where, what):
        self.items.append(f"{where}: {what}")


# ---- the document ----------------------------------------------------------------

def resolve(spec, ref):
    if not ref.startswith("#/"):
        raise KeyError(f"non-local $ref {ref}")
    node = spec
    for part in ref[2:].split("/"):
        part = part.replace("~1", "/").replace("~0", "~")
        node = node[part]
    return node


def deref(spec, node):
    seen = set()
    while isinstance(node, dict) and "$ref" in node:
        if node["$ref"] in seen:
            raise KeyError(f"$ref cycle at {node['$ref']}")
        seen.add(node["$ref"])
        node = resolve(spec, node["$ref"])
    return node


def walk(node, path=""):
    """Yields (json-pointer-ish path, dict) for every object in the document."""
    if isinstance(node, dict):
        yield path, node
        for k, v in node.items():
            yield from walk(v, f"{path}/{k}")
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from walk(v, f"{path}/{i}")


def walk_schemas(schema, path=""):
    """Yields (path, schema object) for a schema and every schema inside it."""
    if not isinstance(schema, dict):
        return
    yield path, schema
    for name, sub in schema.get("properties", {}).items():
        yield from walk_schemas(sub, f"{path}/properties/{name}")
    for k in ("items", "additionalProperties", "not"):
        if isinstance(schema.get(k), dict):
            yield from walk_schemas(schema[k], f"{path}/{k}")
    for k in ("allOf", "oneOf", "anyOf"):
        for i, sub in enumerate(schema.get(k, [])):
            yield from walk_schemas(sub, f"{path}/{k}/{i}")


def json_schema(spec, schema, strict, depth=0):
    """An OpenAPI 3.0 schema object as plain JSON Schema (draft 4): $refs inlined,
    allOf of objects merged, nullable as a "null" type; strict: objects with properties
    get additionalProperties false (the spec names every field the daemon sends)."""
    if depth > 64:
        raise ValueError("schema nesting too deep (a recursive $ref?)")
    schema = deref(spec, schema)
    if not isinstance(schema, dict):
        return schema
    s = {}
    for k, v in schema.items():
        if k in ("properties",):
            s[k] = {n: json_schema(spec, p, strict, depth + 1) for n, p in v.items()}
        elif k in ("items", "not") or (k == "additionalProperties" and isinstance(v, dict)):
            s[k] = json_schema(spec, v, strict, depth + 1)
        elif k in ("allOf", "oneOf", "anyOf"):
            s[k] = [json_schema(spec, p, strict, depth + 1) for p in v]
        elif k.startswith("x-") or k in ("nullable", "example", "externalDocs", "xml", "discriminator",
                                          "readOnly", "writeOnly", "deprecated"):
            continue
        else:
            s[k] = copy.deepcopy(v)
    # allOf of object schemas: one object (so that strictness sees every property).
    parts = s.get("allOf")
    if parts and all(p.get("type", "object") == "object" and set(p) <= {"type", "properties", "required",
                                                                        "description", "additionalProperties"}
                     for p in parts):
        del s["allOf"]
        props, req = dict(s.get("properties", {})), list(s.get("required", []))
        for p in parts:
            props.update(p.get("properties", {}))
            req += [r for r in p.get("required", []) if r not in req]
        s["type"] = "object"
        s["properties"] = props
        if req:
            s["required"] = req
    if strict and s.get("type") == "object" and "properties" in s and "additionalProperties" not in s:
        s["additionalProperties"] = False
    if schema.get("nullable") is True and "type" in s:
        s["type"] = [s["type"], "null"]
        if "enum" in s:
            s["enum"] = s["enum"] + [None]
    return s


def check_schema_object(spec, where, schema, v):
    """OpenAPI 3.0 rules JSON Schema does not know, then the draft 4 metaschema."""
    for p, node in walk_schemas(schema):
        if "$ref" in node:
            continue
        t = node.get("type")
        if t is not None and not isinstance(t, str):
            v.add(where + p, "type must be one string in OpenAPI 3.0 (use nullable)")
        if "nullable" in node and "type" not in node:
            v.add(where + p, "nullable without type is ignored by OpenAPI 3.0.3")
        if node.get("type") == "array" and "items" not in node:
            v.add(where + p, "an array schema needs items")
    try:
        flat = json_schema(spec, schema, strict=False)
    except (KeyError, ValueError) as e:
        v.add(where, f"cannot resolve: {e}")
        return
    try:
        jsonschema.Draft4Validator.check_schema(flat)
    except jsonschema.SchemaError as e:
        v.add(where, f"not a valid schema: {e.message}")
    for p, node in walk_schemas(flat):
        if isinstance(node.get("required"), list) and isinstance(node.get("properties"), dict):
            for name in node["required"]:
                if name not in node["properties"]:
                    v.add(where + p, f"required '{name}' is not among its properties")


def check_spec(spec):
    v = Violations()
    if not re.fullmatch(r"3\.0\.\d+", str(spec.get("openapi", ""))):
        v.add("openapi", f"expected 3.0.x, got {spec.get('openapi')!r}")
    info = spec.get("info", {})
    for k in ("title", "version"):
        if not isinstance(info.get(k), str):
            v.add("info", f"missing {k}")
    if not isinstance(spec.get("paths"), dict) or not spec["paths"]:
        v.add("paths", "missing or empty")
        return v
    for p, node in walk(spec):
        if "$ref" in node:
            try:
                resolve(spec, node["$ref"])
            except (KeyError, IndexError, TypeError) as e:
                v.add(p, f"$ref {node['$ref']} does not resolve ({e})")
    schemes = spec.get("components", {}).get("securitySchemes", {})
    op_ids = {}
    for path, item in spec["paths"].items():
        if not path.startswith("/"):
            v.add(path, "a path must start with /")
        unknown = set(item) - set(METHODS) - {"parameters", "summary", "description", "servers", "$ref"}
        if unknown:
            v.add(path, f"unknown keys {sorted(unknown)}")
        template = set(re.findall(r"\{([^}]+)\}", path))
        for method in METHODS:
            if method not in item:
                continue
            op = item[method]
            where = f"{method.upper()} {path}"
            oid = op.get("operationId")
            if not oid:
                v.add(where, "no operationId")
            else:
                if not re.fullmatch(r"[a-z]+(?:[A-Z][a-z0-9]*)*", oid):
                    v.add(where, f"operationId {oid!r} is not camelCase")
                elif re.match(r"[a-z]+", oid).group(0) not in VERBS:
                    v.add(where, f"operationId {oid!r} does not start with a verb ({', '.join(sorted(VERBS))})")
                if oid in op_ids:
                    v.add(where, f"operationId {oid!r} also names {op_ids[oid]}")
                op_ids[oid] = where
            params = [deref(spec, x) for x in item.get("parameters", []) + op.get("parameters", [])]
            in_path = {x.get("name") for x in params if x.get("in") == "path"}
            for x in params:
                if x.get("in") not in ("path", "query", "header", "cookie") or not x.get("name"):
                    v.add(where, f"bad parameter {x}")
                if x.get("in") == "path" and x.get("required") is not True:
                    v.add(where, f"path parameter {x.get('name')} must be required")
                if "schema" in x:
                    check_schema_object(spec, f"{where} parameter {x.get('name')}", x["schema"], v)
            if in_path != template:
                v.add(where, f"path parameters {sorted(in_path)} do not match the template {sorted(template)}")
            role = op.get("x-role")
            if role not in ROLES:
                v.add(where, f"x-role {role!r} is not one of {ROLES}")
            security = op.get("security", spec.get("security", []))
            for req in security:
                for name in req:
                    if name not in schemes:
                        v.add(where, f"security scheme {name!r} is not in components.securitySchemes")
            if (role == "none") != (not security):
                v.add(where, f"x-role {role} but security {security}")
            body = op.get("requestBody")
            if body is not None:
                body = deref(spec, body)
                for media, m in body.get("content", {}).items():
                    if "schema" in m:
                        check_schema_object(spec, f"{where} request {media}", m["schema"], v)
            responses = op.get("responses")
            if not isinstance(responses, dict) or not responses:
                v.add(where, "no responses")
                continue
            if not any(s.startswith("2") or s.startswith("3") for s in responses):
                v.add(where, "no success response")
            for status, r in responses.items():
                rw = f"{where} {status}"
                if status != "default" and not re.fullmatch(r"[1-5](?:\d\d|XX)", status):
                    v.add(rw, "not a status code")
                r = deref(spec, r)
                if not isinstance(r.get("description"), str):
                    v.add(rw, "no description")
                if status.startswith("2") and status != "204" and not r.get("content"):
                    v.add(rw, "a success without content: say what the body is")
                for media, m in r.get("content", {}).items():
                    json_media = media == "application/json" or media.endswith("+json")
                    if json_media and "schema" not in m:
                        v.add(rw, f"{media} without a schema")
                    if "schema" in m:
                        check_schema_object(spec, f"{rw} {media}", m["schema"], v)
                    for k in ("x-ndjson-item",):
                        if k in m:
                            check_schema_object(spec, f"{rw} {media} {k}", m[k], v)
                    for event, es in m.get("x-event-data", {}).items():
                        check_schema_object(spec, f"{rw} {media} event {event}", es, v)
    for name, s in spec.get("components", {}).get("schemas", {}).items():
        check_schema_object(spec, f"components.schemas.{name}", s, v)
    return v


# ---- the daemon ------------------------------------------------------------------

def png(w, h, seed):
    """An RGB PNG, stdlib only: a gradient and a block that depend on seed."""
    rows = bytearray()
    for y in range(h):
        rows.append(0)
        for x in range(w):
            block = 40 <= x + seed % 20 < 60 and 20 <= y < 50
            rows += bytes(((x * 3 + seed * 53) % 256, (y * 5 + seed * 29) % 256, 200 if block else (x + y) % 256))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)) +
            chunk(b"IDAT", zlib.compress(bytes(rows))) + chunk(b"IEND", b""))


def b64(data):
    return base64.b64encode(data).decode()


def ring(n, r=3.0):
    pts = []
    for i in range(n):
        a = 2 * math.pi * i / n
        pts += [r * math.cos(a), r * math.sin(a), 0.2]
    return struct.pack(f"<{len(pts)}f", *pts)


class Daemon:
    def __init__(self, oliviad, model, workdir):
        self.workdir = workdir
        self.tokens = {role: "olv_" + secrets.token_hex(24) for role in ("robot", "operator", "admin")}
        with open(os.path.join(workdir, "tokens"), "w") as f:
            for role, tok in self.tokens.items():
                f.write(f"{role} contract-{role} {tok}\n")
        self.log_path = os.path.join(workdir, "oliviad.log")
        self.log = open(self.log_path, "w")
        self.proc = subprocess.Popen(
            [oliviad, "--listen", "127.0.0.1:0", "--data", os.path.join(workdir, "var"), "--model", model,
             "--tokens", os.path.join(workdir, "tokens"), "--check-host", "on", "--drain", "2",
             "--access-log", "errors",
             # A teacher that is never reached (teacher:run is only asked to caption nothing).
             "--teacher-url", "http://127.0.0.1:9/v1/chat/completions"],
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
        while time.time() < deadline:
            status, _, _ = self.request("GET", "/readyz")
            if status == 200:
                return
            time.sleep(0.1)
        raise RuntimeError("oliviad did not become ready:\n" + self.log_text())

    def log_text(self):
        with open(self.log_path) as f:
            return f.read()

    def request(self, method, path, body=None, content_type=None, token=None, headers=None, timeout=30):
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=timeout)
        try:
            h = dict(headers or {})
            skip_host = "Host" in h
            conn.putrequest(method, path, skip_host=skip_host, skip_accept_encoding=True)
            if token:
                conn.putheader("Authorization", "Bearer " + token)
            if body is not None:
                if isinstance(body, (dict, list)):
                    body = json.dumps(body)
                    content_type = content_type or "application/json"
                if isinstance(body, str):
                    body = body.encode()
                conn.putheader("Content-Type", content_type or "application/octet-stream")
                conn.putheader("Content-Length", str(len(body)))
            for k, val in h.items():
                conn.putheader(k, val)
            conn.endheaders(body)
            r = conn.getresponse()
            data = r.read()
            return r.status, {k.lower(): val for k, val in r.getheaders()}, data
        finally:
            conn.close()

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()


class Contract:
    """Matches answers to operations and validates them."""

    def __init__(self, spec, daemon, verbose):
        self.spec = spec
        self.d = daemon
        self.verbose = verbose
        self.v = Violations()
        self.seen = {}  # operationId -> set of statuses
        self.ops = []   # (method, regex, path template, operation)
        for path, item in spec["paths"].items():
            rx = "^" + re.sub(r"\\\{[^}]+\\\}", "[^/]+", re.escape(path)) + "$"
            for method in METHODS:
                if method in item:
                    self.ops.append((method.upper(), re.compile(rx), path, item[method]))
        self.validators = {}

    def operation(self, method, path):
        bare = path.split("?", 1)[0]
        for m, rx, template, op in self.ops:
            if m == method and rx.match(bare):
                return template, op
        return None, None

    def validator(self, schema):
        key = json.dumps(schema, sort_keys=True)
        if key not in self.validators:
            self.validators[key] = jsonschema.Draft4Validator(json_schema(self.spec, schema, strict=True))
        return self.validators[key]

    def validate(self, where, schema, instance):
        for e in sorted(self.validator(schema).iter_errors(instance), key=lambda e: list(e.path)):
            self.v.add(where, f"{'/'.join(map(str, e.path)) or '(root)'}: {e.message[:300]}")

    def validate_answer(self, where, response, status, headers, body):
        """`response` is the spec's response object for this status."""
        if "x-request-id" not in headers:
            self.v.add(where, "no X-Request-Id header")
        content = response.get("content")
        if not content:
            if body:
                self.v.add(where, f"the spec has no content for this status, the daemon sent {len(body)} bytes")
            return
        ctype = headers.get("content-type", "").split(";")[0].strip().lower()
        media = None
        for name in content:
            if name == ctype or name == "*/*" or (name.endswith("/*") and ctype.startswith(name[:-1])):
                media = name
                break
        if media is None:
            self.v.add(where, f"Content-Type {ctype!r} is not one of {sorted(content)}")
            return
        m = content[media]
        if media == "application/json" or media.endswith("+json"):
            try:
                doc = json.loads(body)
            except ValueError as e:
                self.v.add(where, f"the body is not JSON ({e}): {body[:200]!r}")
                return
            self.validate(where, m["schema"], doc)
            if status >= 400 and isinstance(doc, dict) and isinstance(doc.get("error"), dict):
                if doc["error"].get("code") != status:
                    self.v.add(where, f"error.code {doc['error'].get('code')} is not the HTTP status {status}")
        if "x-ndjson-item" in m:
            for i, line in enumerate(body.decode().splitlines()):
                if line.strip():
                    self.validate(f"{where} line {i + 1}", m["x-ndjson-item"], json.loads(line))
        if "x-event-data" in m:
            for event, data in parse_sse(body.decode()):
                if event not in m["x-event-data"]:
                    self.v.add(where, f"undocumented event {event!r}")
                else:
                    self.validate(f"{where} event {event}", m["x-event-data"][event], json.loads(data))

    def call(self, method, path, expect, body=None, content_type=None, token="admin", headers=None, timeout=30):
        """One request; checks the status against `expect` (an int or a set) and the
        answer against the spec. Returns (status, parsed JSON or raw bytes, headers)."""
        tok = self.d.tokens.get(token, token) if token else None
        status, h, data = self.d.request(method, path, body, content_type, tok, headers, timeout)
        where = f"{method} {path} -> {status}"
        if self.verbose:
            print(where, file=sys.stderr)
        expected = {expect} if isinstance(expect, int) else set(expect)
        if status not in expected:
            self.v.add(where, f"expected {sorted(expected)}: {data[:300]!r}")
        template, op = self.operation(method, path)
        if op is None:
            # Not an operation (404 for no route, 405): still the error schema.
            self.validate_answer(where, deref(self.spec, {"$ref": "#/components/responses/Error"}), status, h, data)
        else:
            self.seen.setdefault(op["operationId"], set()).add(status)
            responses = op["responses"]
            r = responses.get(str(status)) or responses.get(f"{status // 100}XX")
            if r is None and status >= 400:
                r = responses.get("default")
            if r is None:
                self.v.add(where, f"status {status} is not documented for {method} {template}"
                                  + (" (a success must be listed; default covers errors only)" if status < 400 else ""))
            else:
                self.validate_answer(where, deref(self.spec, r), status, h, data)
        try:
            parsed = json.loads(data) if h.get("content-type", "").startswith("application/json") else data
        except ValueError:
            parsed = data
        return status, parsed, h

    def wait_jobs_idle(self, timeout=30):
        deadline = time.time() + timeout
        while time.time() < deadline:
            _, q, _ = self.call("GET", "/v1/jobs?state=queued", 200)
            _, r, _ = self.call("GET", "/v1/jobs?state=running", 200)
            if not q["jobs"] and not r["jobs"]:
                return
            time.sleep(0.05)
        self.v.add("jobs", "still queued or running after 30 s")

    def wait_job_finished(self, job_id, timeout=30):
        deadline = time.time() + timeout
        while time.time() < deadline:
            _, j, _ = self.call("GET", f"/v1/jobs/{job_id}", 200)
            if j["state"] in ("succeeded", "failed", "cancelled"):
                return j
            time.sleep(0.05)
        self.v.add(f"job {job_id}", "did not finish within 30 s")
        return None


def parse_sse(text):
    events, event, data = [], "message", []
    for line in text.split("\n"):
        if line == "":
            if data:
                events.append((event, "\n".join(data)))
            event, data = "message", []
        elif line.startswith(":"):
            continue
        elif line.startswith("event:"):
            event = line[6:].strip()
        elif line.startswith("data:"):
            data.append(line[5:].lstrip())
    return events


def sample_path(template):
    return (template.replace("{id}", "1").replace("{version}", "default").replace("{name}", "nobody")
            .replace("{file}", "app.js"))


def exercise(c, spec_text):
    png1, png2, png3, png4 = png(96, 72, 1), png(96, 72, 2), png(80, 60, 3), png(64, 48, 4)

    # Every operation: a foreign Host (421, --check-host on), no token (401), a lesser role (403).
    for method, _, template, op in c.ops:
        path = sample_path(template)
        c.call(method, path, 421, token=None, headers={"Host": "evil.example"})
        role = op["x-role"]
        if role != "none":
            c.call(method, path, 401, token=None)
            if role in ("operator", "admin"):
                c.call(method, path, 403, token="robot")
            if role == "admin":
                c.call(method, path, 403, token="operator")

    # Service.
    c.call("GET", "/healthz", 200, token=None)
    c.call("GET", "/readyz", 200, token=None)
    c.call("GET", "/metrics", 200, token=None)
    _, served, _ = c.call("GET", "/v1/openapi.json", 200, token=None)
    if served != json.loads(spec_text):
        c.v.add("GET /v1/openapi.json", "the served document is not server/api/openapi.json (rebuild oliviad)")
    for path in ("/", "/web/app.js"):
        _, _, h = c.call("GET", path, 200, token=None)
        c.call("GET", path, 304, token=None, headers={"If-None-Match": h.get("etag", "")})
    c.call("GET", "/web/.env", 400, token=None)
    c.call("GET", "/web/no-such-file.js", 404, token=None)
    c.call("GET", "/v1/no-such-route", 404)
    c.call("DELETE", "/healthz", 405)

    # Planning and embeddings (robot).
    plan = {"image": b64(png1), "lidar": {"format": "xyz_f32", "data": b64(ring(64))},
            "goal": {"x": 4.0, "y": 0.5, "phi": 0.0}, "velocity": {"v": 0.3, "omega": 0.0},
            "robot_id": "contract-bot", "store": True}
    c.call("POST", "/v1/plan", 200, plan, token="robot")
    c.call("POST", "/v1/plan", 200, {"image": b64(png2), "lidar": {"points": [[1.0, 0.5, 0.2], [2.0, -1.0, 0.1]]},
                                     "goal": [3.0, 0.0], "store": False, "shield": False}, token="robot")
    c.call("POST", "/v1/plan", 400, {"image": b64(png1)}, token="robot")
    c.call("POST", "/v1/plan", 415, json.dumps(plan), "text/plain", token="robot")
    c.call("POST", "/v1/retrieve", 200, {"image": b64(png1), "k": 3}, token="robot")
    c.call("POST", "/v1/retrieve", 400, {"image": b64(png1), "k": 0}, token="robot")
    c.call("POST", "/v1/embed/image", 200, {"images": [b64(png1), b64(png2)]}, token="robot")
    c.call("POST", "/v1/embed/image", 400, {"images": []}, token="robot")
    c.call("POST", "/v1/embed/text", 200, {"texts": ["a corridor with two people walking", "an open hall"]},
           token="robot")
    c.call("POST", "/v1/embed/text", 200, {"token_ids": [[1, 2, 3]]}, token="robot")
    c.call("POST", "/v1/embed/text", 400, {}, token="robot")
    c.call("POST", "/v1/embed/text", 413, {"texts": ["x"] * 65}, token="robot")

    # Images and captions (operator).
    op = "operator"
    _, up, _ = c.call("POST", "/v1/images", 201, {"image": b64(png4), "robot_id": "contract-bot"}, token=op)
    c.call("POST", "/v1/images", 200, {"image": b64(png1)}, token=op)  # the plan above buffered it
    _, up2, _ = c.call("POST", "/v1/images", 201, {"images": [b64(png2), b64(png3)]}, token=op)
    c.call("POST", "/v1/images", 400, {"images": "not-a-list"}, token=op)
    c.call("POST", "/v1/images", 415, {"image": b64(b"not an image")}, token=op)
    image_id = up["images"][0]["id"]
    spare_id = up2["images"][1]["id"]
    c.call("GET", "/v1/images", 200, token=op)
    _, page, _ = c.call("GET", "/v1/images?limit=1", 200, token=op)
    if page["next_cursor"] is not None:
        c.call("GET", f"/v1/images?limit=1&cursor={page['next_cursor']}", 200, token=op)
    c.call("GET", "/v1/images?status=bogus", 400, token=op)
    c.call("GET", f"/v1/images/{image_id}", 200, token=op)
    c.call("GET", "/v1/images/999999", 404, token=op)
    c.call("GET", f"/v1/images/{image_id}/content", 200, token=op)
    c.call("GET", "/v1/images/999999/content", 404, token=op)
    _, cap, _ = c.call("POST", f"/v1/images/{image_id}/captions", 201,
                       {"long": "A corridor; two people walk towards the robot on its left.",
                        "short": "corridor, two people"}, token=op)
    c.call("POST", f"/v1/images/{image_id}/captions", 400, {"long": "", "short": "x"}, token=op)
    c.call("POST", f"/v1/images/{image_id}/captions", 403,
           {"long": "x", "short": "y", "source": "operator:someone-else"}, token=op)
    c.call("POST", "/v1/images/999999/captions", 404, {"long": "x", "short": "y"}, token=op)
    c.call("POST", f"/v1/images/{image_id}/captions", 415, "long=x", "application/x-www-form-urlencoded", token=op)
    lines = "\n".join([
        json.dumps({"image_id": spare_id, "long": "An open hall, nobody near.", "short": "open hall",
                    "source": "teacher:gpt-4o"}),
        "{not json",
        json.dumps({"image_id": 999999, "long": "x", "short": "y", "source": "teacher:gpt-4o"}),
    ]) + "\n"
    c.call("POST", "/v1/captions:import", 201, lines, "application/x-ndjson", token=op)
    c.call("POST", "/v1/captions:import", 200, lines, "application/x-ndjson", token=op)
    c.call("POST", "/v1/captions:import", 400, "", "application/x-ndjson", token=op)
    c.call("GET", "/v1/captions", 200, token=op)
    c.call("GET", f"/v1/captions?status=pending&image_id={spare_id}", 200, token=op)
    c.call("GET", "/v1/captions?status=bogus", 400, token=op)
    c.call("GET", "/v1/captions:export", 200, token=op)
    c.call("GET", "/v1/captions:export?status=bogus", 400, token=op)
    c.call("GET", f"/v1/captions/{cap['id']}", 200, token=op)
    c.call("GET", "/v1/captions/999999", 404, token=op)
    c.call("PATCH", f"/v1/captions/{cap['id']}", 200, {"short": "corridor, two walkers"}, token=op)
    c.call("PATCH", f"/v1/captions/{cap['id']}", 200, {"action": "accept"}, token=op)
    c.call("PATCH", f"/v1/captions/{cap['id']}", 400, {}, token=op)
    c.call("PATCH", "/v1/captions/999999", 404, {"action": "reject"}, token=op)
    c.call("POST", "/v1/teacher:run", 202, {"image_ids": []}, token=op)
    c.call("POST", "/v1/teacher:run", 400, {"image_ids": "x"}, token=op)
    c.call("POST", "/v1/teacher:run", 404, {"image_ids": [999999]}, token=op)
    c.call("GET", "/v1/bank", 200, token=op)

    # Jobs.
    c.wait_jobs_idle()
    _, rb, _ = c.call("POST", "/v1/bank:rebuild", 202, token=op)
    c.call("POST", "/v1/bank:rebuild", {202, 409}, token=op)  # 409 while the first is pending
    c.wait_job_finished(rb["job"]["id"])
    c.wait_jobs_idle()
    _, job, _ = c.call("POST", "/v1/jobs", 201, {"kind": "rebuild_bank"}, token=op)
    c.call("POST", "/v1/jobs", {201, 409}, {"kind": "rebuild_bank"}, token=op)
    c.call("POST", "/v1/jobs", 400, {"kind": "bogus"}, token=op)
    c.call("POST", "/v1/jobs", 415, '{"kind": "rebuild_bank"}', "text/plain", token=op)
    c.call("GET", "/v1/jobs", 200, token=op)
    c.call("GET", "/v1/jobs?kind=rebuild_bank&limit=1", 200, token=op)
    c.call("GET", "/v1/jobs?state=bogus", 400, token=op)
    c.call("GET", f"/v1/jobs/{job['id']}", 200, token=op)
    c.call("GET", "/v1/jobs/999999", 404, token=op)
    finished = c.wait_job_finished(job["id"])
    c.call("GET", f"/v1/jobs/{job['id']}/events", 200, token=op)  # a finished job: progress, end, close
    c.call("GET", "/v1/jobs/999999/events", 404, token=op)
    if finished:
        c.call("POST", f"/v1/jobs/{job['id']}/cancel", 409, token=op)
    c.call("POST", "/v1/jobs/999999/cancel", 404, token=op)
    # A cancel that lands: an llu_update queued behind a rebuild and a teacher run (or,
    # if it already started, a cancel requested). Both are quick now (the bank's seed
    # rows come from the version's cache) and the update fails fast on its own (no
    # batch), so try again when it finished before the cancel arrived.
    for _ in range(20):
        c.wait_jobs_idle()
        c.call("POST", "/v1/jobs", 201, {"kind": "rebuild_bank"}, token=op)
        c.call("POST", "/v1/teacher:run", {202, 409}, {"image_ids": []}, token=op)
        _, llu, _ = c.call("POST", "/v1/jobs", 201, {"kind": "llu_update", "params": {"image_ids": []}}, token=op)
        status, _, _ = c.call("POST", f"/v1/jobs/{llu['id']}/cancel", {200, 202, 409}, token=op)
        if status in (200, 202):
            break
    c.wait_jobs_idle()

    # Models, tokens, audit.
    c.call("GET", "/v1/models", 200, token="robot")
    c.call("GET", "/v1/models/default", 200, token="robot")
    c.call("GET", "/v1/models/no-such-version", 404, token="robot")
    c.call("POST", "/v1/models/default/activate", 200, token=op)
    c.call("POST", "/v1/models/no-such-version/activate", 404, token=op)
    c.call("GET", "/v1/tokens", 200)
    c.call("POST", "/v1/tokens", 201, {"role": "robot", "name": "contract-extra"})
    c.call("POST", "/v1/tokens", 409, {"role": "robot", "name": "contract-extra"})
    c.call("POST", "/v1/tokens", 400, {"role": "king", "name": "x"})
    c.call("GET", "/v1/tokens", 200)
    c.call("DELETE", "/v1/tokens/contract-extra", 200)
    c.call("DELETE", "/v1/tokens/contract-extra", 404)
    c.call("GET", "/v1/audit", 200, token=op)
    # Who the caller is: each role's token is named back with its role.
    for role in ("robot", "operator", "admin"):
        _, me, _ = c.call("GET", "/v1/whoami", 200, token=role)
        if me != {"role": role, "token": f"contract-{role}", "auth": "tokens"}:
            c.v.add("GET /v1/whoami", f"the {role} token was answered {me}")
    c.call("GET", "/v1/whoami", 401, token="olv_" + "0123456789abcdef" * 3)
    c.call("GET", "/v1/audit?limit=2", 200, token=op)
    c.call("GET", "/v1/audit?limit=abc", 400, token=op)
    c.call("DELETE", f"/v1/images/{spare_id}", 200, token=op)
    c.call("DELETE", f"/v1/images/{spare_id}", 404, token=op)

    # Draining (after SIGTERM, --drain 2): /readyz answers 503 while in-flight work ends.
    c.d.proc.send_signal(signal.SIGTERM)
    deadline = time.time() + 1.5
    status = None
    while time.time() < deadline and status != 503:
        try:
            status, _, _ = c.call("GET", "/readyz", {200, 503}, token=None)
        except OSError:
            break
        time.sleep(0.05)
    if status != 503:
        c.v.add("GET /readyz", "no 503 while draining")


def self_check(spec):
    """The checks must reject known-bad documents and answers (a check that passes
    everything proves nothing). Returns what they failed to reject."""
    missed = []

    def mutated(change):
        s = copy.deepcopy(spec)
        change(s)
        return check_spec(s).items

    ops = [(p, m) for p, item in spec["paths"].items() for m in METHODS if m in item]
    (p0, m0), (p1, m1) = ops[0], ops[1]
    cases = {
        "an operation without operationId": lambda s: s["paths"][p0][m0].pop("operationId"),
        "a duplicate operationId": lambda s: s["paths"][p1][m1].update(operationId=s["paths"][p0][m0]["operationId"]),
        "a snake_case operationId": lambda s: s["paths"][p0][m0].update(operationId="get_thing"),
        "an operationId without a verb": lambda s: s["paths"][p0][m0].update(operationId="healthStatus"),
        "a $ref that does not resolve": lambda s: s["components"]["schemas"].update(
            Broken={"type": "object", "properties": {"x": {"$ref": "#/components/schemas/Nowhere"}}}),
        "JSON content without a schema": lambda s: s["paths"]["/healthz"]["get"]["responses"]["200"].update(
            content={"application/json": {}}),
        "a success without content": lambda s: s["paths"]["/healthz"]["get"]["responses"]["200"].pop("content"),
        "a required field that is not a property": lambda s: s["components"]["schemas"]["Health"]["required"].append(
            "uptime"),
        "a type list (OpenAPI 3.1 style)": lambda s: s["components"]["schemas"]["Health"]["properties"].update(
            status={"type": ["string", "null"]}),
        "a path parameter missing from the template": lambda s: s["paths"]["/healthz"]["get"].update(
            parameters=[{"name": "id", "in": "path", "required": True, "schema": {"type": "integer"}}]),
        "a role without security": lambda s: s["paths"]["/v1/jobs"]["get"].pop("security"),
    }
    for what, change in cases.items():
        if not mutated(change):
            missed.append(f"spec check accepted {what}")

    def rejects(schema_name, instance):
        v = jsonschema.Draft4Validator(json_schema(spec, {"$ref": "#/components/schemas/" + schema_name}, True))
        return any(True for _ in v.iter_errors(instance))

    good = {"status": "ok", "version": "1.0.0", "commit": "abc"}
    if rejects("Health", good):
        missed.append("validator refused a good Health answer")
    for what, bad in {"an undocumented field": dict(good, uptime=3), "a missing field": {"status": "ok", "version": "1"},
                      "a wrong type": dict(good, version=1), "null where not nullable": dict(good, commit=None)}.items():
        if not rejects("Health", bad):
            missed.append(f"validator accepted a Health answer with {what}")
    err = {"error": {"code": 404, "type": "not_found", "message": "no"}}
    if rejects("Error", err) or not rejects("Error", {"error": dict(err["error"], type="oops")}):
        missed.append("validator of Error")
    hit = {"caption_id": None, "bank_entry_id": 3, "caption": "a hall", "similarity": 0.5}
    if rejects("BankHit", hit) or not rejects("BankHit", dict(hit, caption_id="3")):
        missed.append("validator of a nullable field (BankHit.caption_id)")
    return missed


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--oliviad", required=True)
    ap.add_argument("--model", required=True)
    ap.add_argument("--spec", required=True)
    ap.add_argument("-v", "--verbose", action="store_true")
    a = ap.parse_args()
    t0 = time.time()
    with open(a.spec) as f:
        spec_text = f.read()
    spec = json.loads(spec_text)
    v = check_spec(spec)
    for item in v.items:
        print("spec:", item)
    if v.items:
        print(f"contract_test: FAIL: {len(v.items)} problem(s) in {a.spec}")
        return 1
    missed = self_check(spec)
    for item in missed:
        print("self-check:", item)
    if missed:
        print("contract_test: FAIL: the checks let known-bad input through")
        return 1
    n_ops = sum(1 for item in spec["paths"].values() for m in METHODS if m in item)
    print(f"contract_test: the document: {n_ops} operations, {len(spec['components']['schemas'])} schemas: ok")

    workdir = tempfile.mkdtemp(prefix="olivia-contract-")
    d = None
    try:
        d = Daemon(a.oliviad, a.model, workdir)
        c = Contract(spec, d, a.verbose)
        exercise(c, spec_text)
        for method, _, template, op in c.ops:
            statuses = c.seen.get(op["operationId"], set())
            if not any(s < 400 for s in statuses):
                c.v.add(f"{method} {template}", f"no successful answer was checked (saw {sorted(statuses)})")
            if not any(s >= 400 for s in statuses):
                c.v.add(f"{method} {template}", f"no error answer was checked (saw {sorted(statuses)})")
        answers = sum(len(s) for s in c.seen.values())
        for item in c.v.items:
            print("daemon:", item)
        if c.v.items:
            print(f"contract_test: FAIL: {len(c.v.items)} answer(s) break the contract; daemon log: {d.log_path}")
            d.stop()
            d = None
            keep = workdir + "-failed"
            shutil.copytree(workdir, keep, dirs_exist_ok=True, ignore=shutil.ignore_patterns("var"))
            print(f"contract_test: the daemon's log is kept in {keep}")
            return 1
        print(f"contract_test: the daemon: {n_ops} operations, {answers} (operation, status) pairs validated in "
              f"{time.time() - t0:.1f} s: ok")
        return 0
    finally:
        if d is not None:
            d.stop()
        shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())

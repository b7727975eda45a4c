#!/usr/bin/env python3
"""The llu_update phase of the load test, against a running oliviad.

  llu_phase.py import URL CAPTIONS_JSONL N   uploads N frames and accepts their captions
                                             (the daemon then queues an llu_update by
                                             itself when N >= --llu-batch); prints the job id
  llu_phase.py wait URL JOB_ID STATE         waits until the job reaches STATE or ends;
                                             prints the job JSON
"""
import base64
import json
import sys
import time
import urllib.request


def call(url, method="GET", body=None, ctype="application/json"):
    data = body.encode() if isinstance(body, str) else body
    req = urllib.request.Request(url, data=data, method=method, headers={"Content-Type": ctype})
    with urllib.request.urlopen(req, timeout=60) as r:
        return json.loads(r.read() or b"{}")


def do_import(url, captions, n):
    rows = [json.loads(line) for line in open(captions)][:n]
    if len(rows) < n:
        raise SystemExit("only %d captions in %s" % (len(rows), captions))
    lines = []
    for i in range(0, n, 10):
        chunk = rows[i:i + 10]
        imgs = [base64.b64encode(open(r["image"], "rb").read()).decode() for r in chunk]
        up = call(url + "/v1/images", "POST", json.dumps({"images": imgs}))
        for r, img in zip(chunk, up["images"]):
            lines.append(json.dumps({"image_sha256": img["sha256"], "long": r["long"], "short": r["short"],
                                     "source": "operator:bench"}))
    res = call(url + "/v1/captions:import", "POST", "\n".join(lines) + "\n", "application/x-ndjson")
    if res.get("failed"):
        raise SystemExit("caption import failed: %s" % json.dumps(res)[:500])
    deadline = time.time() + 30
    while time.time() < deadline:
        jobs = call(url + "/v1/jobs?kind=llu_update")["jobs"]
        live = [j for j in jobs if j["state"] in ("queued", "running")]
        if live:
            print(live[0]["id"])
            return 0
        time.sleep(0.2)
    raise SystemExit("no llu_update job was queued")


def do_wait(url, job, state):
    while True:
        j = call("%s/v1/jobs/%s" % (url, job))
        if j["state"] == state or j["state"] in ("succeeded", "failed", "cancelled"):
            print(json.dumps(j))
            return 0
        time.sleep(0.1)


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "import":
        sys.exit(do_import(sys.argv[2], sys.argv[3], int(sys.argv[4])))
    if len(sys.argv) == 5 and sys.argv[1] == "wait":
        sys.exit(do_wait(sys.argv[2], sys.argv[3], sys.argv[4]))
    print(__doc__, file=sys.stderr)
    sys.exit(2)

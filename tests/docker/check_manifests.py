#!/usr/bin/python3
"""Checks docker/k8s/*.yaml, docker/compose.yaml, docker/Dockerfile and .dockerignore
against each other and against what oliviad needs: probes, ports, volumes, tokens,
non-root, one replica; compose's CPU and memory limits and log rotation; a runtime image
that copies the binaries' library closure instead of installing Debian packages.

  check_manifests.py REPO             exit 0 when every check passes, else 1 (lists problems)
  check_manifests.py REPO --self-test also breaks copies of the manifests in memory and
                                      asserts each breakage is caught
"""
import copy
import pathlib
import re
import sys

import yaml


def load(repo):
    docs = []
    for path in sorted((repo / "docker" / "k8s").glob("*.yaml")):
        for d in yaml.safe_load_all(path.read_text()):
            if d:
                d.setdefault("_file", path.name)
                docs.append(d)
    compose = yaml.safe_load((repo / "docker" / "compose.yaml").read_text())
    dockerfile = (repo / "docker" / "Dockerfile").read_text()
    dockerignore = (repo / ".dockerignore").read_text()
    return docs, compose, dockerfile, dockerignore


def by_kind(docs, kind):
    return [d for d in docs if d.get("kind") == kind]


def to_bytes(v, k8s=False):
    """A memory size in bytes, or None. compose (docker's units): 6g, 512m, 512MB, bytes, all
    powers of 1024 in any case; Kubernetes: 6Gi, 512Mi (powers of 1024), 6G, 512M (of 1000)."""
    m = re.fullmatch(r"\s*([0-9]+(?:\.[0-9]+)?)\s*([kmgt]?)(i?)(b?)\s*", str(v), re.I)
    if not m:
        return None
    num, unit, binary, _ = m.groups()
    if not unit:
        return int(float(num))
    base = 1024 if binary or not k8s else 1000
    return int(float(num) * base ** ("kmgt".index(unit.lower()) + 1))


def stages(dockerfile):
    """The Dockerfile's stages: [(name or index, text from its FROM to the next)]."""
    parts = re.split(r"^(?=FROM\s)", dockerfile, flags=re.M | re.I)
    out = []
    for i, part in enumerate(p for p in parts if re.match(r"FROM\s", p, re.I)):
        m = re.match(r"FROM\s+\S+(?:\s+AS\s+(\S+))?", part, re.I)
        out.append(((m.group(1) or str(i)).lower(), part))
    return out


def check(docs, compose, dockerfile, dockerignore):
    problems = []

    def need(cond, msg):
        if not cond:
            problems.append(msg)
        return cond

    kinds = {d.get("kind") for d in docs if d.get("kind") != "Kustomization"}
    for k in ("Deployment", "Service", "PersistentVolumeClaim", "Secret"):
        need(k in kinds, f"no {k} manifest")
    for d in docs:
        need("apiVersion" in d, f"{d.get('_file')}: {d.get('kind')} without apiVersion")
    deps = by_kind(docs, "Deployment")
    if not need(len(deps) == 1, "expected exactly one Deployment"):
        return problems
    dep = deps[0]
    spec = dep.get("spec", {})
    pod = spec.get("template", {}).get("spec", {})
    labels = spec.get("template", {}).get("metadata", {}).get("labels", {})
    need(spec.get("selector", {}).get("matchLabels", {}).items() <= labels.items(),
         "Deployment selector does not match its pod labels")
    # The SQLite store has one writer: one replica, never two pods at once.
    need(spec.get("replicas", 1) == 1, "Deployment replicas must be 1 (single SQLite writer)")
    need(spec.get("strategy", {}).get("type") == "Recreate",
         "Deployment strategy must be Recreate (a rolling update would open the store twice)")
    containers = pod.get("containers", [])
    if not need(len(containers) == 1, "expected one container"):
        return problems
    c = containers[0]
    ports = {p.get("name"): p.get("containerPort") for p in c.get("ports", [])}
    need(8080 in ports.values(), "container does not expose 8080")

    def port_ok(port):
        return port in ports or port in ports.values()

    for probe, path in (("readinessProbe", "/readyz"), ("livenessProbe", "/healthz")):
        p = c.get(probe, {}).get("httpGet", {})
        need(p.get("path") == path, f"{probe} must GET {path}, has {p.get('path')}")
        need(port_ok(p.get("port")), f"{probe} port {p.get('port')} is not a container port")
    # security
    psc, csc = pod.get("securityContext", {}), c.get("securityContext", {})
    need(psc.get("runAsNonRoot") is True or csc.get("runAsNonRoot") is True, "runAsNonRoot is not true")
    uid = csc.get("runAsUser", psc.get("runAsUser"))
    need(uid not in (None, 0), f"runAsUser must be a non-zero uid, is {uid}")
    need(csc.get("allowPrivilegeEscalation") is False, "allowPrivilegeEscalation must be false")
    m = re.search(r"^USER\s+(\d+)", dockerfile, re.M)
    need(m is not None and uid is not None and int(m.group(1).split(":")[0]) == uid,
         "Dockerfile USER uid differs from the pod's runAsUser")
    # volumes: the PVC at /data, the tokens secret where OLIVIA_TOKENS points
    vols = {v["name"]: v for v in pod.get("volumes", [])}
    mounts = {m["mountPath"]: m["name"] for m in c.get("volumeMounts", [])}
    pvcs = {p["metadata"]["name"] for p in by_kind(docs, "PersistentVolumeClaim")}
    data = vols.get(mounts.get("/data"), {})
    need(data.get("persistentVolumeClaim", {}).get("claimName") in pvcs, "no PersistentVolumeClaim mounted at /data")
    env = {e["name"]: e.get("value") for e in c.get("env", [])}
    need(env.get("OLIVIA_DATA", "/data") == "/data", "OLIVIA_DATA is not /data")
    listen = env.get("OLIVIA_LISTEN", "0.0.0.0:8080")
    need(listen.startswith("0.0.0.0:") and int(listen.rsplit(":", 1)[1]) in ports.values(),
         f"OLIVIA_LISTEN {listen} does not listen on all interfaces at the container port")
    tokens = env.get("OLIVIA_TOKENS", "/run/secrets/olivia_tokens")
    secrets = {s["metadata"]["name"]: s for s in by_kind(docs, "Secret")}
    tdir, tname = tokens.rsplit("/", 1)
    tvol = vols.get(mounts.get(tdir), {})
    sname = tvol.get("secret", {}).get("secretName")
    if need(sname in secrets, f"no Secret mounted at {tdir} for OLIVIA_TOKENS={tokens}"):
        items = {i["path"]: i["key"] for i in tvol["secret"].get("items", [])}
        key = items.get(tname, tname)
        sec = secrets[sname]
        need(key in sec.get("stringData", {}) or key in sec.get("data", {}),
             f"Secret {sname} has no key {key} for {tokens}")
    # the Service
    svcs = by_kind(docs, "Service")
    if need(len(svcs) >= 1, "no Service"):
        svc = svcs[0]["spec"]
        need(svc.get("selector", {}).items() <= labels.items(), "Service selector does not match the pod labels")
        for p in svc.get("ports", []):
            need(port_ok(p.get("targetPort", p.get("port"))),
                 f"Service targetPort {p.get('targetPort')} is not a container port")
    # compose agrees with the manifests and the Dockerfile
    svc = next(iter(compose.get("services", {}).values()), {})
    need(svc.get("image") == c.get("image"), f"compose image {svc.get('image')} != Deployment image {c.get('image')}")
    need(any(str(v).split(":")[1:2] == ["/data"] for v in svc.get("volumes", [])), "compose mounts no volume at /data")
    need(any(str(p).split(":")[-1] == "8080" for p in svc.get("ports", [])), "compose does not publish 8080")
    need("olivia_tokens" in [s if isinstance(s, str) else s.get("source") for s in svc.get("secrets", [])],
         "compose gives the daemon no olivia_tokens secret")
    need("OLIVIA_TEACHER_URL" in (svc.get("environment") or {}), "compose has no optional OLIVIA_TEACHER_URL")
    # compose: CPU and memory limits (service-level or deploy.resources.limits), the
    # memory limit the Deployment's, and rotated json-file logs
    dlim = ((svc.get("deploy") or {}).get("resources") or {}).get("limits") or {}
    cpus = svc.get("cpus", dlim.get("cpus"))
    try:
        cpus_ok = cpus is not None and float(cpus) > 0
    except (TypeError, ValueError):
        cpus_ok = False
    need(cpus_ok, f"compose sets no CPU limit (cpus or deploy.resources.limits.cpus), has {cpus!r}")
    mem = svc.get("mem_limit", dlim.get("memory"))
    kmem = c.get("resources", {}).get("limits", {}).get("memory")
    if need(mem is not None and to_bytes(mem), f"compose sets no memory limit (mem_limit), has {mem!r}"):
        need(kmem is None or to_bytes(mem) == to_bytes(kmem, k8s=True),
             f"compose mem_limit {mem} differs from the Deployment's memory limit {kmem}")
    logging = svc.get("logging") or {}
    opts = logging.get("options") or {}
    need(logging.get("driver") in ("json-file", "local"),
         f"compose logging driver must be json-file or local (rotated), has {logging.get('driver')!r}")
    need(to_bytes(opts.get("max-size", "")) is not None and str(opts.get("max-file", "")).isdigit()
         and int(opts.get("max-file")) >= 1,
         f"compose logs are not rotated (logging.options max-size and max-file), has {opts}")
    # Dockerfile
    need(re.search(r"^FROM debian:bookworm-slim AS build", dockerfile, re.M | re.I) is not None, "no bookworm-slim build stage")
    need(len(re.findall(r"^FROM ", dockerfile, re.M)) >= 2, "Dockerfile is not multi-stage")
    need(re.search(r"^EXPOSE 8080", dockerfile, re.M) is not None, "Dockerfile does not EXPOSE 8080")
    need(re.search(r"^HEALTHCHECK .*/readyz", dockerfile, re.M) is not None, "HEALTHCHECK does not probe /readyz")
    need(re.search(r"^VOLUME .*/data", dockerfile, re.M) is not None, "no /data VOLUME")
    need(re.search(r"OLIVIA_BUILD_TESTS=OFF", dockerfile) is not None, "the image build does not turn tests off")
    # The runtime stages install no packages: they copy the binaries' library closure
    # (docker/runtime-closure.sh in the build stage writes /runtime-root).
    later = [(n, t) for n, t in stages(dockerfile) if n != "build"]
    for name, text in later:
        body = re.sub(r"^\s*#.*$", "", text, flags=re.M)
        need(re.search(r"\bapt(-get)?\s+(-\S+\s+)*install\b", body) is None,
             f"Dockerfile stage {name} installs packages (apt-get install); copy the library closure instead")
        need(re.search(r"\blib[a-z0-9.+-]*-dev\b", body) is None, f"Dockerfile stage {name} names a -dev package")
        need("runtime-packages" not in body, f"Dockerfile stage {name} installs the ldd owners' packages")
    need(any(re.search(r"^COPY\s+--from=build\s+/runtime-root\s+/\s*$", t, re.M) for _, t in later),
         "no runtime stage copies the library closure (COPY --from=build /runtime-root /)")
    need(re.search(r"runtime-closure\.sh", dict(stages(dockerfile)).get("build", "")) is not None,
         "the build stage does not collect the library closure (docker/runtime-closure.sh)")
    ignored = {l.strip() for l in dockerignore.splitlines()}
    for p in ("build/", "var/", "node_modules/"):
        need(p in ignored, f".dockerignore does not exclude {p}")
    return problems


def self_test(docs, compose, dockerfile, dockerignore):
    """Each breakage must be caught; returns the breakages that were not."""
    def dep(ds):
        return by_kind(ds, "Deployment")[0]

    def cont(ds):
        return dep(ds)["spec"]["template"]["spec"]["containers"][0]

    breakages = {
        "readiness on /healthz": lambda ds, cp: cont(ds)["readinessProbe"]["httpGet"].update(path="/healthz"),
        "liveness on a wrong port": lambda ds, cp: cont(ds)["livenessProbe"]["httpGet"].update(port=9999),
        "root user": lambda ds, cp: dep(ds)["spec"]["template"]["spec"]["securityContext"].update(runAsUser=0),
        "two replicas": lambda ds, cp: dep(ds)["spec"].update(replicas=2),
        "no /data mount": lambda ds, cp: cont(ds)["volumeMounts"].pop(0),
        "service to a wrong port": lambda ds, cp: by_kind(ds, "Service")[0]["spec"]["ports"][0].update(targetPort=81),
        "compose image differs": lambda ds, cp: next(iter(cp["services"].values())).update(image="other:1"),
        "no Secret": lambda ds, cp: ds.remove(by_kind(ds, "Secret")[0]),
        "compose without a memory limit": lambda ds, cp: next(iter(cp["services"].values())).pop("mem_limit", None),
        "compose memory limit differs": lambda ds, cp: next(iter(cp["services"].values())).update(mem_limit="1g"),
        "compose without a CPU limit": lambda ds, cp: next(iter(cp["services"].values())).pop("cpus", None),
        "compose logs not rotated": lambda ds, cp: next(iter(cp["services"].values()))["logging"]["options"].pop("max-file"),
    }
    # Dockerfile breakages: the final stage goes back to installing Debian packages.
    last_from = list(re.finditer(r"^FROM .*$", dockerfile, re.M))[-1]

    def after_last_from(line):
        return dockerfile[:last_from.end()] + "\n" + line + dockerfile[last_from.end():]

    docker_breakages = {
        "runtime installs the -dev closure": after_last_from(
            "RUN apt-get update && apt-get install -y --no-install-recommends libopencv-dev libpcl-dev"),
        "runtime installs the ldd owners' packages": after_last_from(
            "RUN apt-get update && xargs -a /tmp/runtime-packages.txt apt-get install -y"),
        "no closure copied": re.sub(r"^COPY\s+--from=build\s+/runtime-root\s+/\s*$", "", dockerfile, flags=re.M),
    }
    missed = []
    for name, breaker in breakages.items():
        ds, cp = copy.deepcopy(docs), copy.deepcopy(compose)
        breaker(ds, cp)
        if not check(ds, cp, dockerfile, dockerignore):
            missed.append(name)
    for name, broken in docker_breakages.items():
        if not check(docs, compose, broken, dockerignore):
            missed.append(name)
    return missed


def main():
    repo = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".").resolve()
    docs, compose, dockerfile, dockerignore = load(repo)
    problems = check(docs, compose, dockerfile, dockerignore)
    for p in problems:
        print("FAIL:", p)
    if "--self-test" in sys.argv:
        missed = self_test(docs, compose, dockerfile, dockerignore)
        for m in missed:
            print("FAIL: self-test breakage not caught:", m)
        problems += missed
    if not problems:
        print(f"ok: {len(docs)} Kubernetes documents, compose.yaml, Dockerfile and .dockerignore agree")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())

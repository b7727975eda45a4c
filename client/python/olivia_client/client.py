"""Client: one typed method per operation of the oliviad REST API v1
(server/api/openapi.json; ../shared/design/API.md), on top of Transport (token,
timeouts, retries). Every method raises OliviaError when the daemon says no or cannot
be reached.

    from olivia_client import Client
    c = Client("http://10.0.0.5:8080", token_file="~/.config/olivia/token")
    plan = c.plan("frame.png", goal=(4.0, 0.5), lidar="scan.pcd", velocity=(0.3, 0.0))
    print(plan.v, plan.omega, plan.selected_trajectory.poses[-1])
"""
from __future__ import annotations

import base64
import http.client
import json
import os
import struct
import time
import urllib.parse
import uuid
from dataclasses import dataclass
from typing import (Any, Callable, Dict, Iterable, Iterator, List, Mapping, Optional, Sequence, Tuple, TypeVar,
                    Union)

from .errors import OliviaError
from .transport import Response, RetryEvent, RetryPolicy, Transport
from .api_types import (Bank, Caption, Embeddings, Goal, Health, Image, ImportResult, Job, Model, Page,
                    PlanResult, Ready, RetrieveResult, Token, Velocity, WhoAmI)

__version__ = "0.6.0"  # the project version (CMakeLists.txt project VERSION); pyproject.toml reads it

DEFAULT_SERVER = "http://127.0.0.1:8080"
ENV_SERVER = "OLIVIA_SERVER"  # the same variables as the `olivia` CLI (client/cli/remote.cpp)
ENV_TOKEN = "OLIVIA_TOKEN"

PathLike = Union[str, "os.PathLike[str]"]
# An image: its JPEG or PNG bytes, or the path of a file holding them.
ImageInput = Union[bytes, bytearray, memoryview, PathLike]
# LiDAR: encoded bytes (with lidar_format), a file (.pcd, .json, else float32 xyz), an
# (N, 3) array-like of points, or the API's own {"format", "data"} / {"points"} object.
LidarInput = Union[bytes, bytearray, memoryview, PathLike, Sequence[Sequence[float]], Mapping[str, Any], Any]
GoalInput = Union[Goal, Tuple[float, float], Tuple[float, float, float], Sequence[float], Mapping[str, float]]
VelocityInput = Union[Velocity, Tuple[float, float], Sequence[float], Mapping[str, float], float]

T = TypeVar("T")
_NO_BODY = object()


def read_token_file(path: PathLike) -> str:
    """The token a file holds: its first line that is neither blank nor a # comment,
    trimmed. A line with spaces is refused (the daemon's --tokens file, one 'role name
    token' a line, is not a client token file)."""
    with open(os.path.expanduser(os.fspath(path)), encoding="utf-8") as f:
        for line in f:
            t = line.strip()
            if not t or t.startswith("#"):
                continue
            if any(ch.isspace() for ch in t):
                raise ValueError(f"{path}: expected one token on a line, got several words")
            return t
    raise ValueError(f"{path}: no token in the file")


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def _read_bytes(what: str, value: Any) -> bytes:
    if isinstance(value, (bytes, bytearray, memoryview)):
        return bytes(value)
    if isinstance(value, (str, os.PathLike)):
        with open(os.path.expanduser(os.fspath(value)), "rb") as f:
            return f.read()
    raise TypeError(f"{what}: expected bytes or a file path, got {type(value).__name__}")


def _goal_json(goal: GoalInput) -> Dict[str, float]:
    if isinstance(goal, Goal):
        return goal.to_json()
    if isinstance(goal, Mapping):
        return Goal(goal["x"], goal["y"], goal.get("phi")).to_json()
    g = list(goal)
    if len(g) not in (2, 3):
        raise ValueError(f"goal: expected (x, y) or (x, y, phi), got {len(g)} numbers")
    return Goal(g[0], g[1], g[2] if len(g) == 3 else None).to_json()


def _velocity_json(velocity: VelocityInput) -> Dict[str, float]:
    if isinstance(velocity, Velocity):
        return velocity.to_json()
    if isinstance(velocity, Mapping):
        return Velocity(velocity["v"], velocity.get("omega", 0.0)).to_json()
    if isinstance(velocity, (int, float)):
        return Velocity(float(velocity)).to_json()
    v = list(velocity)
    if len(v) not in (1, 2):
        raise ValueError(f"velocity: expected (v, omega), got {len(v)} numbers")
    return Velocity(*v).to_json()


def lidar_json(lidar: LidarInput, lidar_format: Optional[str] = None) -> Dict[str, Any]:
    """The plan request's ``lidar`` object. Bytes go as ``{"format", "data"}``
    (``lidar_format`` xyz_f32 by default, or any the daemon accepts: pcd, json,
    xyzi_f32, ...); a path's format follows its extension (.pcd, .json, else xyz_f32)
    unless given; points (a sequence of (x, y, z), or an (N, 3) array with
    ``astype``/``tobytes``, such as numpy's) are packed as little-endian float32 xyz;
    a mapping is the API's object itself, sent as it is."""
    if isinstance(lidar, Mapping):
        return dict(lidar)
    if isinstance(lidar, (str, os.PathLike)):
        path = os.fspath(lidar)
        if lidar_format is None:
            ext = os.path.splitext(path)[1].lower()
            lidar_format = {".pcd": "pcd", ".json": "json"}.get(ext, "xyz_f32")
        return {"format": lidar_format, "data": _b64(_read_bytes("lidar", path))}
    if isinstance(lidar, (bytes, bytearray, memoryview)):
        return {"format": lidar_format or "xyz_f32", "data": _b64(bytes(lidar))}
    if hasattr(lidar, "astype") and hasattr(lidar, "shape"):  # an array: no copy through Python floats
        shape = tuple(lidar.shape)
        if len(shape) != 2 or shape[1] != 3:
            raise ValueError(f"lidar: expected an (N, 3) array, got shape {shape}")
        return {"format": "xyz_f32", "data": _b64(lidar.astype("<f4").tobytes())}
    flat: List[float] = []
    for i, p in enumerate(lidar):
        xyz = list(p)
        if len(xyz) != 3:
            raise ValueError(f"lidar: point {i} has {len(xyz)} coordinates, expected 3")
        flat.extend(float(c) for c in xyz)
    return {"format": "xyz_f32", "data": _b64(struct.pack(f"<{len(flat)}f", *flat))}


def _query(**params: Any) -> str:
    items = []
    for k, v in params.items():
        if v is None:
            continue
        items.append((k, ("true" if v else "false") if isinstance(v, bool) else str(v)))
    return "?" + urllib.parse.urlencode(items) if items else ""


def _id(value: int, what: str) -> str:
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise ValueError(f"{what}: expected a positive integer id, got {value!r}")
    return str(value)


def _seg(value: str) -> str:
    return urllib.parse.quote(str(value), safe="")


@dataclass
class JobEvent:
    """One server-sent event of GET /v1/jobs/{id}/events: ``progress`` with the job
    each time it changes, then ``end`` with the finished job (or ``{"reason"}`` when the
    stream ends for another reason: the daemon shutting down, a time limit)."""

    event: str
    data: Any
    job: Optional[Job]


class Client:
    """A client of one oliviad.

    server: ``http://HOST:PORT`` (a path prefix is kept, for a proxy); default
        ``$OLIVIA_SERVER``, else http://127.0.0.1:8080.
    token: the bearer token; default the one ``token_file`` holds, else ``$OLIVIA_TOKEN``,
        else none (a loopback daemon without tokens). ``token=""`` sends none.
    timeout / connect_timeout: seconds to wait for an answer / a connection.
    retry: a RetryPolicy, or the number of retries (3) on 429, 503 and connection
        failures; see olivia_client.transport for which requests are retried.
    idempotency_keys: send a fresh uuid4 ``Idempotency-Key`` with each POST that
        creates something (a job, a caption, a teacher run, a bank rebuild, an upload,
        an import) so that it may be retried; False: send none, and never retry those
        that are not idempotent by themselves (a job, a caption, a teacher run, a
        rebuild). Each such method also takes an explicit ``idempotency_key``.
    on_retry: called with a RetryEvent before each wait (for logs and metrics).
    """

    def __init__(self, server: Optional[str] = None, token: Optional[str] = None, *,
                 token_file: Optional[PathLike] = None, timeout: float = 30.0, connect_timeout: float = 2.0,
                 stream_timeout: float = 60.0, retry: Union[int, RetryPolicy, None] = None,
                 idempotency_keys: bool = True, on_retry: Optional[Callable[[RetryEvent], None]] = None,
                 ssl_context: Any = None, user_agent: Optional[str] = None):
        if token is not None and token_file is not None:
            raise ValueError("give token or token_file, not both")
        if token_file is not None:
            token = read_token_file(token_file)
        elif token is None:
            token = os.environ.get(ENV_TOKEN) or None
        server = server or os.environ.get(ENV_SERVER) or DEFAULT_SERVER
        if retry is None:
            policy = RetryPolicy()
        elif isinstance(retry, RetryPolicy):
            policy = retry
        else:
            policy = RetryPolicy(max_retries=int(retry))
        self.idempotency_keys = idempotency_keys
        self.transport = Transport(server, token or None, timeout=timeout, connect_timeout=connect_timeout,
                                   stream_timeout=stream_timeout, retry=policy,
                                   user_agent=user_agent or f"olivia-python/{__version__}",
                                   ssl_context=ssl_context, on_retry=on_retry)

    @property
    def server(self) -> str:
        return self.transport.server

    def __repr__(self) -> str:
        return f"Client(server={self.server!r}, token={'set' if self.transport.token else None})"

    def close(self) -> None:
        self.transport.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- plumbing -----------------------------------------------------------------

    def request(self, method: str, path: str, *, json_body: Any = _NO_BODY, body: Optional[bytes] = None,
                content_type: Optional[str] = None, idempotent: Optional[bool] = None, keyed: bool = False,
                idempotency_key: Optional[str] = None, retries: Optional[int] = None,
                headers: Optional[Mapping[str, str]] = None) -> Response:
        """One call of any route; raises OliviaError unless the answer is 2xx.
        ``keyed``: an operation that is not idempotent by itself; it gets
        ``idempotency_key`` or, with ``idempotency_keys`` on, a fresh uuid4."""
        h = dict(headers or {})
        if json_body is not _NO_BODY:
            body = json.dumps(json_body, separators=(",", ":")).encode("utf-8")
            content_type = "application/json"
        if idempotency_key is not None:
            h["Idempotency-Key"] = idempotency_key
        elif keyed and self.idempotency_keys:
            h["Idempotency-Key"] = str(uuid.uuid4())
        r = self.transport.request(method, path, body=body, content_type=content_type, headers=h,
                                   idempotent=idempotent, retries=retries)
        return r.raise_for_error()

    def _get(self, path: str, **kw: Any) -> Any:
        return self.request("GET", path, **kw).json()

    def _post(self, path: str, body: Any = None, *, idempotent: bool = False, keyed: bool = False,
              idempotency_key: Optional[str] = None, **kw: Any) -> Any:
        return self.request("POST", path, json_body={} if body is None else body, idempotent=idempotent,
                            keyed=keyed, idempotency_key=idempotency_key, **kw).json()

    def _pages(self, fetch: Callable[[Optional[str]], Page[T]]) -> Iterator[T]:
        cursor: Optional[str] = None
        while True:
            page = fetch(cursor)
            yield from page.items
            if not page.next_cursor:
                return
            cursor = page.next_cursor

    @staticmethod
    def _page(j: Any, key: str, parse: Callable[[Any], T]) -> Page[T]:
        if not isinstance(j, dict) or not isinstance(j.get(key), list):
            raise OliviaError(200, "bad_response", f"list: no {key!r} list in the answer")
        return Page([parse(x) for x in j[key]], j.get("next_cursor"), j)

    # ---- service ------------------------------------------------------------------

    def health(self) -> Health:
        """GET /healthz: the process answers (status, version, commit)."""
        return Health.from_json(self._get("/healthz"))

    def version(self) -> str:
        """The daemon's version (GET /healthz)."""
        return self.health().version

    def ready(self) -> Ready:
        """GET /readyz, tried once: raises OliviaError(503) while a model loads or the
        daemon drains."""
        return Ready.from_json(self._get("/readyz", retries=0))

    def wait_ready(self, timeout: float = 60.0, interval: float = 0.2) -> Ready:
        """Polls /readyz until it answers 200; OliviaError(0, "timeout") after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        last: Optional[OliviaError] = None
        while True:
            try:
                return self.ready()
            except OliviaError as e:
                if e.status not in (0, 503):
                    raise
                last = e
            if time.monotonic() >= deadline:
                raise OliviaError(0, "timeout", f"{self.server} not ready after {timeout} s ({last})")
            time.sleep(interval)

    def whoami(self) -> WhoAmI:
        """GET /v1/whoami: the caller's role and token name."""
        return WhoAmI.from_json(self._get("/v1/whoami"))

    def openapi(self) -> Dict[str, Any]:
        """GET /v1/openapi.json: the API spec."""
        return self._get("/v1/openapi.json")

    def metrics(self) -> str:
        """GET /metrics: the Prometheus text exposition."""
        return self.request("GET", "/metrics").body.decode("utf-8")

    # ---- planning and embeddings (role robot) -------------------------------------

    def plan(self, image: ImageInput, goal: GoalInput, *, lidar: Optional[LidarInput] = None,
             lidar_format: Optional[str] = None, velocity: Optional[VelocityInput] = None,
             robot_id: Optional[str] = None, store: Optional[bool] = None,
             shield: Optional[bool] = None) -> PlanResult:
        """POST /v1/plan: K trajectories, the selected one and the (v, omega) command.

        image: JPEG/PNG bytes or a path. goal: (x, y), (x, y, phi), a Goal or a dict,
        in the robot frame (m, m, rad). lidar: see lidar_json (absent: no points).
        velocity: the robot's odometry (v, omega) in m/s and rad/s (absent: at rest).
        store: keep the frame in the LLU buffer (the daemon's default: yes). shield:
        the safety shield for this plan (the daemon's default: on)."""
        body: Dict[str, Any] = {"image": _b64(_read_bytes("image", image)), "goal": _goal_json(goal)}
        if lidar is not None:
            body["lidar"] = lidar_json(lidar, lidar_format)
        if velocity is not None:
            body["velocity"] = _velocity_json(velocity)
        if robot_id is not None:
            body["robot_id"] = robot_id
        if store is not None:
            body["store"] = bool(store)
        if shield is not None:
            body["shield"] = bool(shield)
        # A repeat plans again on the same frame; the LLU buffer dedups it by sha256.
        return PlanResult.from_json(self._post("/v1/plan", body, idempotent=True))

    def retrieve(self, image: ImageInput, k: Optional[int] = None) -> RetrieveResult:
        """POST /v1/retrieve: the k nearest captions of D_T to an image (exact cosine)."""
        body: Dict[str, Any] = {"image": _b64(_read_bytes("image", image))}
        if k is not None:
            body["k"] = int(k)
        return RetrieveResult.from_json(self._post("/v1/retrieve", body, idempotent=True))

    def embed_images(self, images: Iterable[ImageInput]) -> Embeddings:
        """POST /v1/embed/image: an L2-normalised E_I per image."""
        if isinstance(images, (bytes, bytearray, memoryview, str, os.PathLike)):
            images = [images]
        body = {"images": [_b64(_read_bytes("images", im)) for im in images]}
        return Embeddings.from_json(self._post("/v1/embed/image", body, idempotent=True))

    def embed_texts(self, texts: Optional[Iterable[str]] = None, *,
                    token_ids: Optional[Iterable[Iterable[int]]] = None) -> Embeddings:
        """POST /v1/embed/text: an L2-normalised E_T per text (or per row of BPE ids)."""
        if (texts is None) == (token_ids is None):
            raise ValueError("embed_texts: give texts or token_ids")
        if isinstance(texts, str):
            texts = [texts]
        body = {"texts": list(texts)} if texts is not None else {"token_ids": [list(r) for r in token_ids or []]}
        return Embeddings.from_json(self._post("/v1/embed/text", body, idempotent=True))

    # ---- images (role operator) ---------------------------------------------------

    def upload_images(self, images: Union[ImageInput, Iterable[ImageInput]], robot_id: Optional[str] = None, *,
                      idempotency_key: Optional[str] = None) -> List[Image]:
        """POST /v1/images: stores images (deduplicated by sha256; Image.created False
        for one already stored)."""
        if isinstance(images, (bytes, bytearray, memoryview, str, os.PathLike)):
            images = [images]
        body: Dict[str, Any] = {"images": [_b64(_read_bytes("images", im)) for im in images]}
        if robot_id is not None:
            body["robot_id"] = robot_id
        j = self._post("/v1/images", body, idempotent=True, keyed=True, idempotency_key=idempotency_key)
        return self._page(j, "images", Image.from_json).items

    def list_images(self, *, status: Optional[str] = None, robot_id: Optional[str] = None,
                    limit: Optional[int] = None, cursor: Optional[str] = None) -> Page[Image]:
        """GET /v1/images: a page of images (status buffered | captioned | trained | rejected)."""
        j = self._get("/v1/images" + _query(status=status, robot_id=robot_id, limit=limit, cursor=cursor))
        return self._page(j, "images", Image.from_json)

    def iter_images(self, *, status: Optional[str] = None, robot_id: Optional[str] = None,
                    page_size: Optional[int] = None) -> Iterator[Image]:
        """Every image, page after page."""
        return self._pages(lambda c: self.list_images(status=status, robot_id=robot_id, limit=page_size, cursor=c))

    def get_image(self, image_id: int) -> Image:
        """GET /v1/images/{id}: metadata with its captions."""
        return Image.from_json(self._get("/v1/images/" + _id(image_id, "image_id")))

    def get_image_content(self, image_id: int) -> bytes:
        """GET /v1/images/{id}/content: the stored bytes."""
        return self.request("GET", f"/v1/images/{_id(image_id, 'image_id')}/content").body

    def delete_image(self, image_id: int) -> None:
        """DELETE /v1/images/{id}: the image, its captions and its blob."""
        self.request("DELETE", "/v1/images/" + _id(image_id, "image_id"))

    # ---- captions (role operator) -------------------------------------------------

    def add_caption(self, image_id: int, long: str, short: str, *, source: Optional[str] = None,
                    status: Optional[str] = None, idempotency_key: Optional[str] = None) -> Caption:
        """POST /v1/images/{id}/captions: T_l and T_s for an image. source
        operator:NAME (default: the token's name; accepted) or teacher:MODEL (pending)."""
        body: Dict[str, Any] = {"long": long, "short": short}
        if source is not None:
            body["source"] = source
        if status is not None:
            body["status"] = status
        return Caption.from_json(self._post(f"/v1/images/{_id(image_id, 'image_id')}/captions", body, keyed=True,
                                            idempotency_key=idempotency_key))

    def import_captions(self, lines: Union[str, bytes, Iterable[Mapping[str, Any]]], *,
                        idempotency_key: Optional[str] = None) -> ImportResult:
        """POST /v1/captions:import: JSONL text, or caption objects ({"image_id" or
        "image_sha256", "long", "short", "source"}), one a line. Idempotent; per-line
        results (a bad line does not stop the others)."""
        if isinstance(lines, str):
            data = lines.encode("utf-8")
        elif isinstance(lines, (bytes, bytearray, memoryview)):
            data = bytes(lines)
        else:
            data = "".join(json.dumps(dict(x), separators=(",", ":")) + "\n" for x in lines).encode("utf-8")
        r = self.request("POST", "/v1/captions:import", body=data, content_type="application/x-ndjson",
                         idempotent=True, keyed=True, idempotency_key=idempotency_key)
        return ImportResult.from_json(r.json())

    def import_captions_file(self, path: PathLike) -> ImportResult:
        """import_captions with the lines of a JSONL file."""
        return self.import_captions(_read_bytes("path", path))

    def export_captions_jsonl(self, *, status: Optional[str] = None, source: Optional[str] = None) -> str:
        """GET /v1/captions:export: the captions as JSONL with provenance (image_sha256)."""
        return self.request("GET", "/v1/captions:export" + _query(status=status, source=source)).body.decode("utf-8")

    def export_captions(self, *, status: Optional[str] = None, source: Optional[str] = None) -> List[Caption]:
        """export_captions_jsonl, parsed: one Caption a line (image_sha256 and
        revision_count set)."""
        out = []
        for n, line in enumerate(self.export_captions_jsonl(status=status, source=source).splitlines(), 1):
            if line.strip():
                try:
                    out.append(Caption.from_json(json.loads(line)))
                except ValueError as e:
                    raise OliviaError(200, "bad_response", f"captions:export line {n}: {e}") from e
        return out

    def list_captions(self, *, status: Optional[str] = None, source: Optional[str] = None,
                      image_id: Optional[int] = None, limit: Optional[int] = None,
                      cursor: Optional[str] = None) -> Page[Caption]:
        """GET /v1/captions: a page of the review queue (status pending | accepted | rejected)."""
        j = self._get("/v1/captions" + _query(status=status, source=source, image_id=image_id, limit=limit,
                                              cursor=cursor))
        return self._page(j, "captions", Caption.from_json)

    def iter_captions(self, *, status: Optional[str] = None, source: Optional[str] = None,
                      image_id: Optional[int] = None, page_size: Optional[int] = None) -> Iterator[Caption]:
        """Every caption, page after page."""
        return self._pages(lambda c: self.list_captions(status=status, source=source, image_id=image_id,
                                                        limit=page_size, cursor=c))

    def get_caption(self, caption_id: int) -> Caption:
        """GET /v1/captions/{id}: one caption with its revisions."""
        return Caption.from_json(self._get("/v1/captions/" + _id(caption_id, "caption_id")))

    def update_caption(self, caption_id: int, *, long: Optional[str] = None, short: Optional[str] = None,
                       status: Optional[str] = None, action: Optional[str] = None) -> Caption:
        """PATCH /v1/captions/{id}: edit T_l / T_s (a new revision), set the status, or
        ``action`` accept | reject. Returns the caption with its revisions. An accept
        or reject alone is retried; an edit is not (a repeat would add a revision)."""
        body = {k: v for k, v in (("long", long), ("short", short), ("status", status), ("action", action))
                if v is not None}
        if not body:
            raise ValueError("update_caption: nothing to change")
        review_only = set(body) == {"action"} or set(body) == {"status"}
        r = self.request("PATCH", "/v1/captions/" + _id(caption_id, "caption_id"), json_body=body,
                         idempotent=review_only)
        return Caption.from_json(r.json())

    def accept_caption(self, caption_id: int) -> Caption:
        """Review: accept a caption (it joins D_T at the next rebuild and feeds the LLU)."""
        return self.update_caption(caption_id, action="accept")

    def reject_caption(self, caption_id: int) -> Caption:
        """Review: reject a caption."""
        return self.update_caption(caption_id, action="reject")

    def run_teacher(self, image_ids: Optional[Sequence[int]] = None, limit: Optional[int] = None, *,
                    idempotency_key: Optional[str] = None) -> Job:
        """POST /v1/teacher:run: a teacher_run job that asks the teacher VLM to caption
        buffered images (these, or up to ``limit``); follow it with wait_job."""
        body: Dict[str, Any] = {}
        if image_ids is not None:
            body["image_ids"] = [int(i) for i in image_ids]
        if limit is not None:
            body["limit"] = int(limit)
        return Job.from_json(self._post("/v1/teacher:run", body, keyed=True, idempotency_key=idempotency_key))

    def bank(self) -> Bank:
        """GET /v1/bank: D_T's size and versions."""
        return Bank.from_json(self._get("/v1/bank"))

    def rebuild_bank(self, *, idempotency_key: Optional[str] = None) -> Job:
        """POST /v1/bank:rebuild: a rebuild_bank job (D_T embedded with the served F_T)."""
        return Job.from_json(self._post("/v1/bank:rebuild", {}, keyed=True, idempotency_key=idempotency_key))

    # ---- jobs (role operator) -----------------------------------------------------

    def create_job(self, kind: str, params: Optional[Mapping[str, Any]] = None, *,
                   idempotency_key: Optional[str] = None) -> Job:
        """POST /v1/jobs: queue llu_update (Eq. 4 on a batch: params image_ids, steps,
        lr), train (Eq. 3 on every curated image) or rebuild_bank."""
        body: Dict[str, Any] = {"kind": kind}
        if params is not None:
            body["params"] = dict(params)
        return Job.from_json(self._post("/v1/jobs", body, keyed=True, idempotency_key=idempotency_key))

    def get_job(self, job_id: int) -> Job:
        """GET /v1/jobs/{id}: state, progress, metrics, error."""
        return Job.from_json(self._get("/v1/jobs/" + _id(job_id, "job_id")))

    def list_jobs(self, *, state: Optional[str] = None, kind: Optional[str] = None, limit: Optional[int] = None,
                  cursor: Optional[str] = None) -> Page[Job]:
        """GET /v1/jobs: a page of jobs."""
        j = self._get("/v1/jobs" + _query(state=state, kind=kind, limit=limit, cursor=cursor))
        return self._page(j, "jobs", Job.from_json)

    def iter_jobs(self, *, state: Optional[str] = None, kind: Optional[str] = None,
                  page_size: Optional[int] = None) -> Iterator[Job]:
        """Every job, page after page."""
        return self._pages(lambda c: self.list_jobs(state=state, kind=kind, limit=page_size, cursor=c))

    def cancel_job(self, job_id: int) -> Job:
        """POST /v1/jobs/{id}/cancel: Job.cancel is done (it was queued) or requested
        (it is running and stops at its next step). 409 when it already finished (so
        also when a retry follows a cancel whose answer was lost)."""
        return Job.from_json(self._post(f"/v1/jobs/{_id(job_id, 'job_id')}/cancel", {}, idempotent=True))

    def job_events(self, job_id: int, *, timeout: Optional[float] = None,
                   retries: Optional[int] = None) -> Iterator[JobEvent]:
        """GET /v1/jobs/{id}/events: the job's server-sent events as they arrive, until
        the stream ends. ``timeout``: the longest silence (default stream_timeout; the
        daemon sends a keep-alive every ~10 s). Close the iterator to stop early."""
        stream = self.transport.open_stream(f"/v1/jobs/{_id(job_id, 'job_id')}/events", timeout=timeout,
                                            retries=retries)
        if isinstance(stream, Response):
            raise stream.error()
        with stream:
            event, data = "message", []  # type: str, List[str]
            for line in stream.lines():
                if line == "":
                    if data:
                        yield _job_event(event, "\n".join(data))
                    event, data = "message", []
                elif line.startswith(":"):
                    continue  # a keep-alive comment
                else:
                    name, _, value = line.partition(":")
                    value = value[1:] if value.startswith(" ") else value
                    if name == "event":
                        event = value
                    elif name == "data":
                        data.append(value)
            if data:
                yield _job_event(event, "\n".join(data))

    def wait_job(self, job_id: int, on_progress: Optional[Callable[[Job], None]] = None, *,
                 timeout: Optional[float] = None, poll_interval: float = 0.5, stream: bool = True) -> Job:
        """Waits until the job finishes and returns it (check Job.state: succeeded,
        failed or cancelled). ``on_progress(job)`` is called each time its state or
        progress changes. Follows the event stream, and polls GET /v1/jobs/{id} every
        ``poll_interval`` s when there is none (the daemon caps open streams: 429) or it
        drops. OliviaError(0, "timeout") after ``timeout`` s."""
        deadline = None if timeout is None else time.monotonic() + timeout
        last: List[Any] = [None]

        def report(job: Job) -> None:
            key = (job.state, job.progress.fraction, job.progress.step, job.progress.loss)
            if key != last[0]:
                last[0] = key
                if on_progress is not None:
                    on_progress(job)

        def remaining() -> Optional[float]:
            return None if deadline is None else max(0.0, deadline - time.monotonic())

        if stream:
            silence = self.transport.stream_timeout
            left = remaining()
            # No retries: a refused stream (429, the daemon caps them) is polled at once.
            events = self.job_events(job_id, timeout=silence if left is None else max(0.05, min(silence, left)),
                                     retries=0)
            try:
                for ev in events:
                    if ev.job is not None:
                        report(ev.job)
                    if ev.event == "end" or (ev.job is not None and ev.job.finished):
                        break
                    if deadline is not None and time.monotonic() >= deadline:
                        break
            except OliviaError as e:
                if e.status not in (0, 429, 503):
                    raise  # 404 and the like: polling would say the same
            except (OSError, http.client.HTTPException):
                pass  # the stream dropped or went silent: poll
            finally:
                events.close()
        while True:
            job = self.get_job(job_id)
            report(job)
            if job.finished:
                return job
            left = remaining()
            if left is not None and left <= 0:
                raise OliviaError(0, "timeout", f"job {job_id} is still {job.state} after {timeout} s")
            time.sleep(poll_interval if left is None else min(poll_interval, left))

    # ---- models (robot reads, operator activates) ---------------------------------

    def list_models(self) -> List[Model]:
        """GET /v1/models: every version with parent, card, metrics, active and serving."""
        out: List[Model] = []
        cursor: Optional[str] = None
        while True:
            page = self._page(self._get("/v1/models" + _query(cursor=cursor)), "models", Model.from_json)
            out.extend(page.items)
            if not page.next_cursor:
                return out
            cursor = page.next_cursor

    def get_model(self, version: str) -> Model:
        """GET /v1/models/{version}."""
        return Model.from_json(self._get("/v1/models/" + _seg(version)))

    def activate_model(self, version: str) -> Model:
        """POST /v1/models/{version}/activate: hot swap (in-flight plans finish on the
        old model). Model.previous names the version served before."""
        return Model.from_json(self._post(f"/v1/models/{_seg(version)}/activate", {}, idempotent=True))

    def rollback(self, to: Optional[str] = None) -> Model:
        """Activates ``to``, or by default the parent of the version being served (the
        one its fine-tune started from). OliviaError(0, "conflict") when the served
        version has no parent."""
        if to is None:
            models = self.list_models()
            current = next((m for m in models if m.serving), None) or next((m for m in models if m.active), None)
            if current is None or not current.parent:
                name = current.version if current else "no version"
                raise OliviaError(0, "conflict", f"{name} has no parent version to roll back to")
            to = current.parent
        return self.activate_model(to)

    # ---- tokens (role admin) and the audit log (operator) -------------------------

    def list_tokens(self) -> List[Token]:
        """GET /v1/tokens: names and roles (never the tokens)."""
        return self._page(self._get("/v1/tokens"), "tokens", Token.from_json).items

    def create_token(self, role: str, name: str) -> Dict[str, Any]:
        """POST /v1/tokens: {name, role, token, note}; the token is shown only once
        (never retried: the secret of a token made by a lost try cannot be read back)."""
        return self._post("/v1/tokens", {"role": role, "name": name})

    def revoke_token(self, name: str) -> None:
        """DELETE /v1/tokens/{name}."""
        self.request("DELETE", "/v1/tokens/" + _seg(name))

    def list_audit(self, *, limit: Optional[int] = None, cursor: Optional[str] = None) -> Page[Dict[str, Any]]:
        """GET /v1/audit: a page of audit entries (id, at, actor, action, subject, detail), oldest first."""
        return self._page(self._get("/v1/audit" + _query(limit=limit, cursor=cursor)), "entries", dict)


def _job_event(event: str, data: str) -> JobEvent:
    try:
        parsed: Any = json.loads(data)
    except ValueError:
        parsed = data
    job = Job.from_json(parsed) if isinstance(parsed, dict) and "state" in parsed else None
    return JobEvent(event, parsed, job)


__all__ = ["Client", "JobEvent", "lidar_json", "read_token_file", "DEFAULT_SERVER", "ENV_SERVER", "ENV_TOKEN"]

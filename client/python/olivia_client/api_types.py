"""Typed answers of the oliviad REST API v1 (server/api/openapi.json, components.schemas).

Each dataclass is built with ``from_json`` and keeps the answer it came from in
``raw``, so a field the daemon adds later is reachable without a client change.
Inputs (Goal, Velocity) are small dataclasses too; plain tuples and dicts work as well.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Generic, List, Optional, TypeVar

from .errors import OliviaError

T = TypeVar("T")
JsonObject = Dict[str, Any]


def _obj(j: Any, what: str) -> JsonObject:
    if not isinstance(j, dict):
        raise OliviaError(200, "bad_response", f"{what}: expected a JSON object, got {type(j).__name__}")
    return j


def _list(j: JsonObject, key: str, what: str) -> List[Any]:
    v = j.get(key)
    if not isinstance(v, list):
        raise OliviaError(200, "bad_response", f"{what}: no {key!r} list in the answer")
    return v


# ---- inputs -----------------------------------------------------------------------

@dataclass(frozen=True)
class Goal:
    """The goal in the robot frame (REP 103: x forward, y left; m, m, rad). ``phi``
    given: arrive with that heading; None: any heading."""

    x: float
    y: float
    phi: Optional[float] = None

    def to_json(self) -> JsonObject:
        g: JsonObject = {"x": float(self.x), "y": float(self.y)}
        if self.phi is not None:
            g["phi"] = float(self.phi)
        return g


@dataclass(frozen=True)
class Velocity:
    """The robot's odometry twist in its own frame: v (m/s), omega (rad/s)."""

    v: float
    omega: float = 0.0

    def to_json(self) -> JsonObject:
        return {"v": float(self.v), "omega": float(self.omega)}


# ---- service ----------------------------------------------------------------------

@dataclass
class Health:
    status: str
    version: str
    commit: str
    raw: JsonObject = field(default_factory=dict, repr=False)

    @classmethod
    def from_json(cls, j: Any) -> "Health":
        j = _obj(j, "health")
        return cls(str(j.get("status", "")), str(j.get("version", "")), str(j.get("commit", "")), j)


@dataclass
class Ready:
    status: str
    model_version: str
    store: str                    # ok | full (writes answer 507 until space is freed)
    store_message: Optional[str] = None
    raw: JsonObject = field(default_factory=dict, repr=False)

    @classmethod
    def from_json(cls, j: Any) -> "Ready":
        j = _obj(j, "readiness")
        return cls(str(j.get("status", "")), str(j.get("model_version", "")), str(j.get("store", "")),
                   j.get("store_message"), j)


@dataclass
class WhoAmI:
    role: str             # robot | operator | admin
    token: Optional[str]  # the token's name; None on a daemon without tokens
    auth: str             # tokens | none
    raw: JsonObject = field(default_factory=dict, repr=False)

    @classmethod
    def from_json(cls, j: Any) -> "WhoAmI":
        j = _obj(j, "whoami")
        return cls(str(j.get("role", "")), j.get("token"), str(j.get("auth", "")), j)


# ---- planning and embeddings ------------------------------------------------------

@dataclass
class BankHit:
    """One caption of D_T: the accepted caption it came from (None for a seed caption),
    its bank entry, T_l and the cosine of E_I and E_T."""

    caption_id: Optional[int]
    bank_entry_id: int
    caption: str
    similarity: float
    raw: JsonObject = field(default_factory=dict, repr=False)

    @classmethod
    def from_json(cls, j: Any) -> "BankHit":
        j = _obj(j, "bank hit")
        return cls(j.get("caption_id"), int(j.get("bank_entry_id", 0)), str(j.get("caption", "")),
                   float(j.get("similarity", 0.0)), j)


@dataclass(frozen=True)
class Pose:
    """A trajectory point in the request's robot frame (m, m, rad) at t s from the plan."""

    x: float
    y: float
    phi: float
    t: float


@dataclass
class Trajectory:
    poses: List[Pose]
    score: float  # softmax probability of the TSM over the K trajectories

    @classmethod
    def from_json(cls, j: Any) -> "Trajectory":
        j = _obj(j, "trajectory")
        poses = []
        for p in j.get("poses", []):
            x, y, phi, *rest = (list(p) + [0.0, 0.0, 0.0, 0.0])[:4]
            poses.append(Pose(float(x), float(y), float(phi), float(rest[0])))
        return cls(poses, float(j.get("score", 0.0)))


@dataclass
class PlanResult:
    """The answer of POST /v1/plan: K trajectories, the one selected (after the safety
    shield) and the velocity command (``v``, ``omega``)."""

    model_version: str
    trajectories: List[Trajectory]
    selected: int
    v: float
    omega: float
    goal: JsonObject      # distance, bearing, mode (track | turn_to_goal | align | reached), reached
    shield: JsonObject    # enabled, action (none | replaced | stop), original, unsafe
    context: Optional[BankHit]  # the retrieved caption T_l; None with an empty bank
    image_id: Optional[int]     # the buffered frame, once the LLU buffer stored it
    image_sha256: str
    buffer: str                 # off | queued | sampled_out | queue_full
    lidar_points: int
    timing_ms: Dict[str, float]
    raw: JsonObject = field(default_factory=dict, repr=False)

    @property
    def selected_trajectory(self) -> Trajectory:
        return self.trajectories[self.selected]

    @property
    def goal_reached(self) -> bool:
        return bool(self.goal.get("reached", False))

    @classmethod
    def from_json(cls, j: Any) -> "PlanResult":
        j = _obj(j, "plan")
        control = _obj(j.get("control", {}), "plan.control")
        ctx = j.get("context")
        return cls(str(j.get("model_version", "")), [Trajectory.from_json(t) for t in _list(j, "trajectories", "plan")],
                   int(j.get("selected", -1)), float(control.get("v", 0.0)), float(control.get("omega", 0.0)),
                   dict(j.get("goal") or {}), dict(j.get("shield") or {}),
                   BankHit.from_json(ctx) if isinstance(ctx, dict) else None, j.get("image_id"),
                   str(j.get("image_sha256", "")), str(j.get("buffer", "")), int(j.get("lidar_points", 0)),
                   {k: float(v) for k, v in (j.get("timing_ms") or {}).items()}, j)


@dataclass
class RetrieveResult:
    model_version: str
    bank_size: int
    results: List[BankHit]  # most similar first
    raw: JsonObject = field(default_factory=dict, repr=False)

    @classmethod
    def from_json(cls, j: Any) -> "RetrieveResult":
        j = _obj(j, "retrieve")
        return cls(str(j.get("model_version", "")), int(j.get("bank_size", 0)),
                   [BankHit.from_json(h) for h in _list(j, "results", "retrieve")], j)


@dataclass
class Embeddings:
    """One L2-normalised row of ``dim`` numbers per input, in input order."""

    model_version: str
    dim: int
    embeddings: List[List[float]]
    raw: JsonObject = field(default_factory=dict, repr=False)

    @classmethod
    def from_json(cls, j: Any) -> "Embeddings":
        j = _obj(j, "embeddings")
        return cls(str(j.get("model_version", "")), int(j.get("dim", 0)),
                   [[float(x) for x in row] for row in _list(j, "embeddings", "embeddings")], j)


# ---- curation ---------------------------------------------------------------------

@dataclass
class Caption:
    """A caption (T_l ``long``, T_s ``short``) with its provenance and review state.
    ``revisions`` is filled by get_caption and update_caption (oldest first);
    ``image_sha256`` and ``revision_count`` by export_captions."""

    id: int
    image_id: int
    long: str
    short: str
    source: str          # operator:NAME or teacher:MODEL
    status: str          # pending | accepted | rejected
    reviewer: Optional[str]
    revision: int
    created_at: str
    updated_at: str
    revisions: List[JsonObject] = field(default_factory=list)
    image_sha256: Optional[str] = None
    revision_count: Optional[int] = None
    raw: JsonObject = field(default_factory=dict, repr=False)

    @classmethod
    def from_json(cls, j: Any) -> "Caption":
        j = _obj(j, "caption")
        revs = j.get("revisions")
        return cls(int(j.get("id", 0)), int(j.get("image_id", 0)), str(j.get("long", "")), str(j.get("short", "")),
                   str(j.get("source", "")), str(j.get("status", "")), j.get("reviewer"), int(j.get("revision", 1)),
                   str(j.get("created_at", "")), str(j.get("updated_at", "")),
                   list(revs) if isinstance(revs, list) else [], j.get("image_sha256"),
                   revs if isinstance(revs, int) and not isinstance(revs, bool) else None, j)


@dataclass
class Image:
    """An image of the LLU buffer or an upload. ``created`` is set by upload_images
    (False: the same bytes were already stored); ``captions`` by get_image."""

    id: int
    sha256: str
    mime: str
    width: int
    height: int
    bytes: int
    robot_id: Optional[str]
    origin: str          # plan | upload
    status: str          # buffered | captioned | trained | rejected
    created_at: str
    created: Optional[bool] = None
    captions: List[Caption] = field(default_factory=list)
    raw: JsonObject = field(default_factory=dict, repr=False)

    @classmethod
    def from_json(cls, j: Any) -> "Image":
        j = _obj(j, "image")
        return cls(int(j.get("id", 0)), str(j.get("sha256", "")), str(j.get("mime", "")), int(j.get("width", 0)),
                   int(j.get("height", 0)), int(j.get("bytes", 0)), j.get("robot_id"), str(j.get("origin", "")),
                   str(j.get("status", "")), str(j.get("created_at", "")), j.get("created"),
                   [Caption.from_json(c) for c in j.get("captions", []) or []], j)


@dataclass
class ImportLine:
    """One line of a caption import: ok with caption_id, image_id, created, status;
    else ``error`` (the daemon's error object for that line)."""

    line: int
    ok: bool
    caption_id: Optional[int] = None
    image_id: Optional[int] = None
    created: Optional[bool] = None
    status: Optional[str] = None
    error: Optional[JsonObject] = None

    @classmethod
    def from_json(cls, j: Any) -> "ImportLine":
        j = _obj(j, "import line")
        return cls(int(j.get("line", 0)), bool(j.get("ok", False)), j.get("caption_id"), j.get("image_id"),
                   j.get("created"), j.get("status"), j.get("error"))


@dataclass
class ImportResult:
    lines: int
    ok: int
    created: int
    failed: int
    results: List[ImportLine]
    raw: JsonObject = field(default_factory=dict, repr=False)

    @classmethod
    def from_json(cls, j: Any) -> "ImportResult":
        j = _obj(j, "import")
        return cls(int(j.get("lines", 0)), int(j.get("ok", 0)), int(j.get("created", 0)), int(j.get("failed", 0)),
                   [ImportLine.from_json(x) for x in _list(j, "results", "import")], j)


@dataclass
class Bank:
    """D_T: the served version, the version whose F_T embedded it, its size (seed
    plus accepted captions) and the embedding dimension."""

    model_version: str
    bank_version: str
    size: int
    seed: int
    accepted: int
    dim: int
    raw: JsonObject = field(default_factory=dict, repr=False)

    @classmethod
    def from_json(cls, j: Any) -> "Bank":
        j = _obj(j, "bank")
        return cls(str(j.get("model_version", "")), str(j.get("bank_version", "")), int(j.get("size", 0)),
                   int(j.get("seed", 0)), int(j.get("accepted", 0)), int(j.get("dim", 0)), j)


# ---- jobs and models --------------------------------------------------------------

FINISHED_STATES = frozenset({"succeeded", "failed", "cancelled"})


@dataclass
class JobProgress:
    fraction: float         # 0..1
    step: int
    loss: Optional[float]


@dataclass
class Job:
    """A job (llu_update, train, rebuild_bank, teacher_run). ``cancel`` is set by
    cancel_job: done (it was queued and is cancelled) or requested (it is running and
    stops at its next step)."""

    id: int
    kind: str               # llu_update | train | rebuild_bank | teacher_run
    state: str              # queued | running | succeeded | failed | cancelled
    progress: JobProgress
    params: JsonObject
    metrics: JsonObject
    error: Optional[str]
    attempts: int
    cancel_requested: bool
    created_at: str
    started_at: Optional[str]
    finished_at: Optional[str]
    heartbeat_at: Optional[float] = None
    cancel: Optional[str] = None
    raw: JsonObject = field(default_factory=dict, repr=False)

    @property
    def finished(self) -> bool:
        return self.state in FINISHED_STATES

    @property
    def succeeded(self) -> bool:
        return self.state == "succeeded"

    @classmethod
    def from_json(cls, j: Any) -> "Job":
        j = _obj(j, "job")
        if "id" not in j and isinstance(j.get("job"), dict):  # POST /v1/bank:rebuild wraps it
            j = j["job"]
        p = j.get("progress") or {}
        loss = p.get("loss")
        return cls(int(j.get("id", 0)), str(j.get("kind", "")), str(j.get("state", "")),
                   JobProgress(float(p.get("fraction", 0.0)), int(p.get("step", 0)),
                               float(loss) if loss is not None else None),
                   dict(j.get("params") or {}), dict(j.get("metrics") or {}), j.get("error"),
                   int(j.get("attempts", 0)), bool(j.get("cancel_requested", False)), str(j.get("created_at", "")),
                   j.get("started_at"), j.get("finished_at"), j.get("heartbeat_at"), j.get("cancel"), j)


@dataclass
class Model:
    """A model version. ``active``: the store's active version; ``serving``: the one
    this daemon serves. ``bank_size`` only for the served version; ``previous`` (the
    version served before) only in activate_model's answer."""

    version: str
    parent: Optional[str]
    active: bool
    serving: bool
    created_at: str
    card: JsonObject
    metrics: JsonObject
    bank_size: Optional[int] = None
    previous: Optional[str] = None
    raw: JsonObject = field(default_factory=dict, repr=False)

    @classmethod
    def from_json(cls, j: Any) -> "Model":
        j = _obj(j, "model")
        return cls(str(j.get("version", "")), j.get("parent"), bool(j.get("active", False)),
                   bool(j.get("serving", False)), str(j.get("created_at", "")), dict(j.get("card") or {}),
                   dict(j.get("metrics") or {}), j.get("bank_size"), j.get("previous"), j)


@dataclass
class Token:
    id: int
    name: str
    role: str
    created_at: str
    revoked_at: Optional[str]
    raw: JsonObject = field(default_factory=dict, repr=False)

    @classmethod
    def from_json(cls, j: Any) -> "Token":
        j = _obj(j, "token")
        return cls(int(j.get("id", 0)), str(j.get("name", "")), str(j.get("role", "")), str(j.get("created_at", "")),
                   j.get("revoked_at"), j)


@dataclass
class Page(Generic[T]):
    """A page of a list route; pass ``next_cursor`` as ``cursor`` for the next one
    (None on the last page)."""

    items: List[T]
    next_cursor: Optional[str]
    raw: JsonObject = field(default_factory=dict, repr=False)

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(self.items)

    def __len__(self) -> int:
        return len(self.items)

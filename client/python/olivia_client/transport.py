"""The HTTP layer of olivia_client: the bearer token, timeouts, one keep-alive
connection per thread, and retries with jittered exponential backoff.

Which requests are retried (on 429 and 503, honouring Retry-After, and on connection
failures), mirroring client/src/client.cpp with these refinements:

* GET, HEAD, OPTIONS, PUT and DELETE are retried (idempotent by HTTP's definition).
* POST and PATCH are retried only when the caller says the operation is idempotent
  (``idempotent=True``; in the typed client: plan, retrieve, embed, image upload,
  caption import, a cancel, a review's accept or reject, a model activation) or when
  the request carries an ``Idempotency-Key`` header. The typed client sends a fresh
  uuid4 key, the same on each try of one call, with the POSTs that create things (a
  job, a caption, a teacher run, a bank rebuild, an upload, an import). A daemon that
  honours the key answers a repeat with the first answer and does nothing twice; one
  that does not yet may apply a request twice when a try reached it but its answer was
  lost (a dropped connection, a timeout). 429 and 503 answers are refusals, so their
  repeats are safe either way. A keyed request is also retried on 409
  ``idempotency_key_in_progress`` (the first try still runs). The other POSTs and
  PATCHes (a caption edit, a new token) are never retried.
* A connection that could not be opened sent nothing, so that is retried for every
  request; a request that may not be retried never rides on a reused keep-alive
  connection, so a connection the daemon had closed cannot be mistaken for a failure.

The wait before try n+1 (n = 0, 1, ...) is ``d = min(max_backoff, max(backoff * 2**n,
Retry-After))`` lengthened by a random fraction: uniform in ``[d, d * (1 + jitter)]``.
The jitter only adds, so Retry-After is always honoured, and clients refused together
do not come back together.
"""
from __future__ import annotations

import email.utils
import http.client
import json
import random
import ssl
import threading
import time
import urllib.parse
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Any, Callable, Dict, Iterator, Mapping, Optional

from .errors import OliviaError

IDEMPOTENT_METHODS = frozenset({"GET", "HEAD", "OPTIONS", "PUT", "DELETE"})
RETRY_STATUSES = frozenset({429, 503})
IN_PROGRESS = "idempotency_key_in_progress"  # 409 type: a keyed request whose first try still runs
RETRY_AFTER_CAP = 3600.0  # seconds; a longer Retry-After is read as this


@dataclass(frozen=True)
class RetryPolicy:
    """How often and how long to wait. ``max_retries`` tries after the first; ``backoff``
    (s) is doubled each retry; ``max_backoff`` (s) caps one wait before the jitter,
    Retry-After included; ``jitter`` lengthens each wait by up to that fraction."""

    max_retries: int = 3
    backoff: float = 0.1
    max_backoff: float = 30.0
    jitter: float = 0.25

    def __post_init__(self) -> None:
        if self.max_retries < 0 or self.backoff < 0 or self.max_backoff < 0 or self.jitter < 0:
            raise ValueError(f"RetryPolicy: negative value in {self}")

    def wait(self, attempt: int, retry_after: Optional[float], rng: random.Random) -> float:
        """Seconds to sleep before try ``attempt + 1`` (``attempt`` counts from 0)."""
        base = self.backoff * (2.0 ** attempt)
        if retry_after is not None:
            base = max(base, retry_after)
        base = min(base, self.max_backoff)
        return base * (1.0 + self.jitter * rng.random())


@dataclass(frozen=True)
class RetryEvent:
    """What ``on_retry`` is told before each wait: the try that failed (0 = the first),
    the wait chosen (s), the request, and why: the answer's status (429, 503) or the
    connection error (status 0)."""

    attempt: int
    wait: float
    method: str
    path: str
    status: int
    retry_after: Optional[float] = None
    error: Optional[BaseException] = None


def parse_retry_after(value: Optional[str], now: Optional[datetime] = None) -> Optional[float]:
    """Retry-After as seconds: delta-seconds or an HTTP-date (RFC 9110, 10.2.3); None
    when absent or unreadable; capped at an hour."""
    if value is None or not value.strip():
        return None
    text = value.strip()
    try:
        seconds = float(text)
    except ValueError:
        try:
            when = email.utils.parsedate_to_datetime(text)
        except (TypeError, ValueError, IndexError):
            return None
        if when is None:
            return None
        if when.tzinfo is None:
            when = when.replace(tzinfo=timezone.utc)
        seconds = (when - (now or datetime.now(timezone.utc))).total_seconds()
        return min(max(0.0, seconds), RETRY_AFTER_CAP)
    if seconds != seconds or seconds < 0:  # NaN or negative
        return None
    return min(seconds, RETRY_AFTER_CAP)


@dataclass
class Response:
    """One HTTP answer: status, headers (lower-case names) and body."""

    status: int
    headers: Dict[str, str]
    body: bytes

    @property
    def ok(self) -> bool:
        return 200 <= self.status < 300

    @property
    def request_id(self) -> Optional[str]:
        return self.headers.get("x-request-id")

    def error(self) -> OliviaError:
        return OliviaError.from_answer(self.status, self.body, self.request_id,
                                       parse_retry_after(self.headers.get("retry-after")))

    def raise_for_error(self) -> "Response":
        if not self.ok:
            raise self.error()
        return self

    def json(self) -> Any:
        """The body as JSON; OliviaError(status, "bad_response") when it is not."""
        try:
            return json.loads(self.body.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as e:
            raise OliviaError(self.status, "bad_response", f"the answer is not JSON ({e}): {self.body[:200]!r}",
                              request_id=self.request_id) from e


class StreamResponse:
    """A streaming answer (server-sent events) read line by line; close() when done."""

    def __init__(self, conn: http.client.HTTPConnection, resp: http.client.HTTPResponse):
        self._conn = conn
        self._resp = resp
        self.status = resp.status
        self.headers = {k.lower(): v for k, v in resp.getheaders()}

    def lines(self) -> Iterator[str]:
        """The body's lines without their line ends, as they arrive."""
        while True:
            raw = self._resp.readline()
            if not raw:
                return
            yield raw.decode("utf-8", "replace").rstrip("\r\n")

    def close(self) -> None:
        self._resp.close()
        self._conn.close()

    def __enter__(self) -> "StreamResponse":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _ConnectFailed(Exception):
    """The connection could not be opened: nothing was sent."""


# A reused keep-alive connection fails with one of these when the daemon closed it
# while it was idle; the request is then sent once more on a new connection.
_STALE = (http.client.RemoteDisconnected, ConnectionResetError, BrokenPipeError, ConnectionAbortedError)


@dataclass
class Transport:
    """Sends requests to one daemon. Thread-safe: each thread keeps its own connection."""

    server: str
    token: Optional[str] = None
    timeout: float = 30.0          # s: the longest wait for an answer (each socket read)
    connect_timeout: float = 2.0   # s: opening the connection (and the TLS handshake)
    stream_timeout: float = 60.0   # s: the longest silence on an event stream
    retry: RetryPolicy = field(default_factory=RetryPolicy)
    user_agent: str = "olivia-python"
    ssl_context: Optional[ssl.SSLContext] = None
    on_retry: Optional[Callable[[RetryEvent], None]] = None
    rng: random.Random = field(default_factory=random.Random)
    sleep: Callable[[float], None] = time.sleep

    def __post_init__(self) -> None:
        url = self.server if "://" in self.server else "http://" + self.server
        parts = urllib.parse.urlsplit(url)
        if parts.scheme not in ("http", "https") or not parts.hostname:
            raise ValueError(f"server: expected http://HOST[:PORT][/PREFIX], got {self.server!r}")
        if parts.query or parts.fragment:
            raise ValueError(f"server: {self.server!r} has a query or a fragment")
        self._https = parts.scheme == "https"
        self._host = parts.hostname
        self._port = parts.port or (443 if self._https else 80)
        self._prefix = parts.path.rstrip("/")
        self.server = f"{parts.scheme}://{parts.netloc}{self._prefix}"
        self._local = threading.local()
        self._kept: "set[http.client.HTTPConnection]" = set()  # every thread's keep-alive connection
        self._kept_lock = threading.Lock()

    def __repr__(self) -> str:  # never the token
        return f"Transport(server={self.server!r}, token={'set' if self.token else None})"

    # ---- connections ------------------------------------------------------------

    def _connect(self, timeout: float) -> http.client.HTTPConnection:
        conn: http.client.HTTPConnection
        if self._https:
            conn = http.client.HTTPSConnection(self._host, self._port, timeout=self.connect_timeout,
                                               context=self.ssl_context or ssl.create_default_context())
        else:
            conn = http.client.HTTPConnection(self._host, self._port, timeout=self.connect_timeout)
        try:
            conn.connect()
        except (OSError, http.client.HTTPException) as e:
            conn.close()
            raise _ConnectFailed(e) from e
        conn.sock.settimeout(timeout)
        return conn

    def _keep(self, conn: http.client.HTTPConnection) -> None:
        self._local.conn = conn
        with self._kept_lock:
            self._kept.add(conn)

    def _forget(self, conn: http.client.HTTPConnection) -> None:
        conn.close()
        if getattr(self._local, "conn", None) is conn:
            self._local.conn = None
        with self._kept_lock:
            self._kept.discard(conn)

    def close(self) -> None:
        """Closes the keep-alive connections of every thread (call it when no request
        is in flight); the next request opens a new one."""
        with self._kept_lock:
            kept, self._kept = self._kept, set()
        for conn in kept:
            conn.close()
        self._local = threading.local()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: nothing left to do
            pass

    def _headers(self, extra: Optional[Mapping[str, str]], body: Optional[bytes],
                 content_type: Optional[str]) -> Dict[str, str]:
        h = {"User-Agent": self.user_agent, "Accept": "application/json"}
        if self.token:
            h["Authorization"] = "Bearer " + self.token
        if body is not None:
            h["Content-Type"] = content_type or "application/octet-stream"
        if extra:
            h.update(extra)
        return h

    def _send_once(self, method: str, target: str, body: Optional[bytes], headers: Dict[str, str],
                   reuse: bool, timeout: float) -> Response:
        """One try. Raises _ConnectFailed when no connection opened, OSError or
        HTTPException when the exchange failed after it had begun."""
        cached = getattr(self._local, "conn", None) if reuse else None
        for conn in ((cached, None) if cached is not None and cached.sock is not None else (None,)):
            fresh = conn is None
            if fresh:
                conn = self._connect(timeout)
            else:
                conn.sock.settimeout(timeout)
            try:
                conn.request(method, target, body=body, headers=headers)
                r = conn.getresponse()
                data = r.read()
            except _STALE:
                self._forget(conn)
                if not fresh:
                    continue  # the daemon had closed the idle connection: once more on a new one
                raise
            except BaseException:
                self._forget(conn)
                raise
            resp = Response(r.status, {k.lower(): v for k, v in r.getheaders()}, data)
            if r.will_close or not reuse:
                self._forget(conn)
            else:
                self._keep(conn)
            return resp
        raise AssertionError("unreachable")  # pragma: no cover

    # ---- requests ---------------------------------------------------------------

    def request(self, method: str, path: str, *, body: Optional[bytes] = None, content_type: Optional[str] = None,
                headers: Optional[Mapping[str, str]] = None, idempotent: Optional[bool] = None,
                retries: Optional[int] = None, timeout: Optional[float] = None) -> Response:
        """Sends ``method path`` and returns the answer, whatever its status, after the
        retries the module docstring describes. Raises OliviaError(0, "unreachable")
        when no answer came."""
        method = method.upper()
        hdrs = self._headers(headers, body, content_type)
        keyed = any(k.lower() == "idempotency-key" for k in hdrs)
        retriable = keyed or (method in IDEMPOTENT_METHODS if idempotent is None else idempotent)
        max_retries = self.retry.max_retries if retries is None else retries
        target = self._prefix + path
        for attempt in range(max_retries + 1):
            error: Optional[BaseException] = None
            sent = True
            resp: Optional[Response] = None
            try:
                resp = self._send_once(method, target, body, hdrs, retriable, timeout or self.timeout)
            except _ConnectFailed as e:
                error, sent = e.__cause__ or e, False
            except (OSError, http.client.HTTPException) as e:
                error = e
            if resp is not None and not _retry_answer(resp, keyed):
                return resp
            if attempt >= max_retries or not (retriable or not sent):
                if resp is not None:
                    return resp  # the 429 or 503 itself: the caller turns it into an OliviaError
                raise OliviaError(0, "unreachable", f"{method} {self.server}{path}: {_describe(error)}") from error
            retry_after = parse_retry_after(resp.headers.get("retry-after")) if resp is not None else None
            wait = self.retry.wait(attempt, retry_after, self.rng)
            if self.on_retry is not None:
                self.on_retry(RetryEvent(attempt, wait, method, path, resp.status if resp is not None else 0,
                                         retry_after, error))
            self.sleep(wait)
        raise AssertionError("unreachable")  # pragma: no cover

    def open_stream(self, path: str, *, retries: Optional[int] = None,
                    timeout: Optional[float] = None) -> "StreamResponse | Response":
        """GET a streaming answer (text/event-stream). A 2xx comes back as a live
        StreamResponse (its socket reads wait up to ``timeout``, default
        ``stream_timeout``); any other status as a read Response. Retried like a GET
        until the answer's head arrives, never after."""
        hdrs = self._headers({"Accept": "text/event-stream"}, None, None)
        max_retries = self.retry.max_retries if retries is None else retries
        target = self._prefix + path
        for attempt in range(max_retries + 1):
            error: Optional[BaseException] = None
            resp: Optional[Response] = None
            conn = None
            try:
                conn = self._connect(timeout or self.stream_timeout)
                conn.request("GET", target, headers=hdrs)
                r = conn.getresponse()
                if 200 <= r.status < 300:
                    return StreamResponse(conn, r)
                resp = Response(r.status, {k.lower(): v for k, v in r.getheaders()}, r.read())
                conn.close()
            except _ConnectFailed as e:
                error = e.__cause__ or e
            except (OSError, http.client.HTTPException) as e:
                error = e
                if conn is not None:
                    conn.close()
            if resp is not None and resp.status not in RETRY_STATUSES:
                return resp
            if attempt >= max_retries:
                if resp is not None:
                    return resp
                raise OliviaError(0, "unreachable", f"GET {self.server}{path}: {_describe(error)}") from error
            retry_after = parse_retry_after(resp.headers.get("retry-after")) if resp is not None else None
            wait = self.retry.wait(attempt, retry_after, self.rng)
            if self.on_retry is not None:
                self.on_retry(RetryEvent(attempt, wait, "GET", path, resp.status if resp is not None else 0,
                                         retry_after, error))
            self.sleep(wait)
        raise AssertionError("unreachable")  # pragma: no cover


def _retry_answer(resp: Response, keyed: bool) -> bool:
    """Whether an answer is a refusal worth another try."""
    if resp.status in RETRY_STATUSES:
        return True
    if keyed and resp.status == 409:
        try:
            return json.loads(resp.body.decode("utf-8"))["error"]["type"] == IN_PROGRESS
        except (UnicodeDecodeError, ValueError, KeyError, TypeError):
            return False
    return False


def _describe(error: Optional[BaseException]) -> str:
    if error is None:
        return "no answer"
    text = str(error)
    return f"{type(error).__name__}: {text}" if text else type(error).__name__

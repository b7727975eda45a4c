"""OliviaError: every failed call of the client.

The daemon answers every error as ``{"error": {"code", "type", "message"}}`` with the
HTTP status equal to ``code`` (API.md, "Errors, always"); OliviaError carries the three.
Failures that have no HTTP answer use status 0: ``unreachable`` (no connection, a
timeout, a dropped connection), ``bad_response`` (a 2xx answer that is not the
documented JSON) and ``timeout`` (wait_job / wait_ready ran out of time).
"""
from __future__ import annotations

import json
from typing import Optional


class OliviaError(Exception):
    """A failed call: ``status`` (the HTTP status, 0 without an answer), ``type`` (the
    API error type: ``invalid_request``, ``unauthorized``, ``forbidden``, ``not_found``,
    ``conflict``, ``payload_too_large``, ``unsupported_media_type``, ``overloaded``,
    ``internal``, ``insufficient_storage``, ...) and ``message`` (for people; it names
    the field at fault). ``request_id`` is the answer's X-Request-Id (quote it when
    asking for help: the daemon's log line carries it), ``retry_after`` the seconds a
    429/503 asked to wait."""

    def __init__(self, status: int, type: str, message: str, *, request_id: Optional[str] = None,
                 retry_after: Optional[float] = None):
        super().__init__(status, type, message)
        self.status = status
        self.type = type
        self.message = message
        self.request_id = request_id
        self.retry_after = retry_after

    def __str__(self) -> str:
        where = f" [request {self.request_id}]" if self.request_id else ""
        return f"{self.status} {self.type}: {self.message}{where}"

    @classmethod
    def from_answer(cls, status: int, body: bytes, request_id: Optional[str] = None,
                    retry_after: Optional[float] = None) -> "OliviaError":
        """Built from a non-2xx answer: the daemon's error object when the body is one,
        else ``http_<status>`` and the start of the body."""
        try:
            err = json.loads(body.decode("utf-8"))["error"]
            return cls(status, str(err["type"]), str(err.get("message", "")),
                       request_id=request_id, retry_after=retry_after)
        except (ValueError, KeyError, TypeError, AttributeError):
            text = body[:500].decode("utf-8", "replace").strip()
            return cls(status, f"http_{status}", text or f"HTTP {status}", request_id=request_id,
                       retry_after=retry_after)

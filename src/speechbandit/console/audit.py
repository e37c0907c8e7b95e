"""Every request the console accepted or refused, with who and why.

Each record goes to the ``speechbandit.console`` logger (INFO when accepted,
WARNING when refused) and, as one JSON line, to the audit file next to the
store (``<store>.console-audit.jsonl``), flushed before the response is sent.

Examples
--------
>>> import json, tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "audit.jsonl"
>>> audit = AuditLog(path, clock=lambda: 0.0)
>>> audit.record(ip="10.0.0.7", who="entrance", role="tablet", method="POST",
...              path="/api/rate", status=200, reason="rated 6")
>>> json.loads(path.read_text())["reason"]
'rated 6'
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

__all__ = ["AuditLog", "audit_path", "logger"]

#: The console's logger.
logger = logging.getLogger("speechbandit.console")


def audit_path(store: str | os.PathLike[str]) -> Path:
    """The audit file of a store: ``<store>.console-audit.jsonl``.

    Examples
    --------
    >>> audit_path("mall.db").name
    'mall.db.console-audit.jsonl'
    """
    path = Path(store)
    return path.with_name(path.name + ".console-audit.jsonl")


class AuditLog:
    """Appends one JSON line per request to ``path`` (None: log only), thread-safe."""

    def __init__(
        self, path: str | os.PathLike[str] | None, *, clock: Callable[[], float] = time.time
    ) -> None:
        self._path = None if path is None else Path(path)
        self._clock = clock
        self._lock = threading.Lock()

    @property
    def path(self) -> Path | None:
        """The audit file, if any."""
        return self._path

    def record(
        self,
        *,
        ip: str,
        who: str | None,
        role: str | None,
        method: str,
        path: str,
        status: int,
        reason: str,
        **extra: Any,
    ) -> None:
        """Log one request: accepted if ``status`` < 400, refused otherwise.

        Refusals are logged at WARNING, except a GET of a page that does not exist
        (a 404 outside ``/api/``, such as a browser's ``/favicon.ico``): INFO.
        """
        accepted = status < 400
        # A page that is not there (a browser asking for /favicon.ico) is no attack.
        missing_page = status == 404 and method in ("GET", "HEAD") and not path.startswith("/api/")
        entry = {
            "time": datetime.fromtimestamp(self._clock(), UTC).isoformat(timespec="milliseconds"),
            "ip": ip,
            "who": who,
            "role": role,
            "method": method,
            "path": path,
            "status": status,
            "outcome": "accepted" if accepted else "refused",
            "reason": reason,
            **extra,
        }
        logger.log(
            logging.INFO if accepted or missing_page else logging.WARNING,
            "%s %s %s from %s (%s, %s): %d %s",
            entry["outcome"],
            method,
            path,
            ip,
            who or "anonymous",
            role or "-",
            status,
            reason,
        )
        if self._path is None:
            return
        line = json.dumps(entry, ensure_ascii=False) + "\n"
        with self._lock, open(self._path, "a", encoding="utf-8") as file:
            file.write(line)
            file.flush()

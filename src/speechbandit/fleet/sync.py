"""The thread that keeps one robot's :class:`FleetPolicy` in step with the fleet stream."""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from ..checks import number
from ..closable import Closable
from ..errors import AuthError, InvalidArgumentError, StateFormatError, UnavailableError
from .events import FleetEvent, encode
from .link import FleetLink, redact
from .policy import FleetPolicy, later

__all__ = ["FleetSync"]

log = logging.getLogger("speechbandit.fleet")
audit = logging.getLogger("speechbandit.fleet.audit")

#: How long a robot keeps its own rewards after the stream echoed them, to send
#: them again if Redis restarts having lost them (appendfsync everysec loses at
#: most about two seconds).
RESEND_SECONDS = 10.0

_SECONDS = number(low=0, low_open=True, high=3600)
_COUNT = number(integer=True, low=1, high=10**9)


class FleetSync(Closable):
    """Publishes a robot's rewards and applies everyone's, in stream order.

    Each round (:meth:`step`) it publishes the robot's rewards not yet read
    back from the stream, then reads what came after its position and applies
    it. While Redis is unreachable a round does nothing but note it; the robot
    goes on deciding and learning alone, and when Redis answers again the next
    round re-sends, in order, everything that did not come back (a reward that
    reaches the stream twice is applied once). A robot whose position the
    stream was trimmed past starts again from the fleet snapshot.

    Parameters
    ----------
    policy : FleetPolicy
        The robot's fleet policy (the learner's policy, or the one inside its
        cold start).
    link : FleetLink
        The connection to the fleet's keys.
    lock : threading.RLock, optional
        Held while entries are applied (the learner's lock, so a decision never
        sees half a batch).
    snapshot_every : int
        Write a fleet snapshot (and trim the stream to it) after this many
        applied entries.
    poll : float
        Seconds one round waits for new entries.
    on_apply : callable, optional
        Called (holding ``lock``) after a batch was applied, with the rewards
        applied, in stream order.
    """

    def __init__(
        self,
        policy: FleetPolicy,
        link: FleetLink,
        *,
        lock: threading.RLock | None = None,
        snapshot_every: int = 5000,
        poll: float = 0.25,
        on_apply: Callable[[list[FleetEvent]], None] | None = None,
    ) -> None:
        if not isinstance(policy, FleetPolicy):
            raise InvalidArgumentError(f"FleetSync needs a FleetPolicy, got {policy!r}")
        self.policy = policy
        self.link = link
        self._lock = lock if lock is not None else threading.RLock()
        self._snapshot_every = _COUNT("snapshot_every", snapshot_every)
        self._poll = _SECONDS("poll", poll)
        self._on_apply = on_apply
        self._sent = 0  # own seqs published since the last (re)connection
        self._connected = False
        self._since_snapshot = 0
        self._skipped = 0
        self._last_heartbeat = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._wake = threading.Event()
        self._publishing = threading.Lock()
        self._news = threading.Event()  # the robot learnt something to publish
        self._publisher: threading.Thread | None = None
        policy.listen(self._news.set)
        self._server: str | None = None  # the Redis run id last seen
        self._recent: deque[tuple[float, FleetEvent]] = deque()  # own rewards read back lately

    # -- the rounds ------------------------------------------------------------

    @property
    def connected(self) -> bool:
        """Whether the last round reached Redis."""
        return self._connected

    @property
    def skipped(self) -> int:
        """How many stream entries were refused as malformed so far."""
        return self._skipped

    def step(self, *, block: float | None = None) -> int:
        """One round: publish, read, apply; the number of entries applied (0 while cut off)."""
        try:
            if not self._connected:
                self._reconnect()
            self._publish()
            position = self.policy.position
            entries = self.link.read(position, block=block)
            if entries and self._trimmed_past(position):
                entries = self.link.read(self.policy.position, block=None)
            applied = self._apply(entries)
            self._maybe_snapshot(applied)
            self._maybe_heartbeat()
            return applied
        except UnavailableError as exc:
            if self._connected:
                log.warning("fleet %s: %s; carrying on alone", self.link.fleet_name, exc)
            self._connected = False
            return 0

    def _reconnect(self) -> None:
        self.link.ping()
        server = self.link.server_id()
        if self._server is not None and server != self._server:
            self._resend_recent()
        self._server = server
        with self._publishing:
            self._sent = 0  # re-send whatever has not come back
        self._connected = True
        log.info("fleet %s: connected to %s", self.link.fleet_name, redact(self.link.url))

    def _resend_recent(self) -> None:
        # Redis restarted: with appendfsync everysec it may have lost up to a second
        # of entries, ours among them. Send again what came back lately; robots
        # that kept the first copy skip the second (same identity).
        horizon = time.monotonic() - RESEND_SECONDS
        events = [event for at, event in self._recent if at >= horizon]
        if events:
            self.link.publish([encode(e) for e in events])
            log.info(
                "fleet %s: Redis restarted; re-sent %d recent rewards",
                self.link.fleet_name,
                len(events),
            )

    def _trimmed_past(self, position: str) -> bool:
        """Start again from the snapshot if the stream may have been trimmed past ``position``."""
        first = self.link.first_id()
        if first is None or not later(first, position):
            return False  # everything after our position is still there
        snapshot = self.link.get_snapshot()
        if snapshot is None:
            return False
        try:
            if not later(str(snapshot.get("position")), position):
                return False
            with self._lock:
                self.policy.restart_from(snapshot)
        except (ValueError, StateFormatError) as exc:
            audit.warning("fleet %s: unusable snapshot skipped: %s", self.link.fleet_name, exc)
            return False
        log.info(
            "fleet %s: started again from the snapshot at %s",
            self.link.fleet_name,
            self.policy.position,
        )
        return True

    def _publish(self) -> None:
        with self._publishing:
            tail = [e for e in self.policy.unpublished() if e.seq > self._sent]
            if tail:
                self.link.publish([encode(e) for e in tail])
                self._sent = tail[-1].seq

    def _apply(self, entries: list[tuple[str, Any]]) -> int:
        if not entries:
            return 0
        with self._lock:
            waiting = self.policy.unpublished()
            result = self.policy.apply(entries)
            problems, applied = result.problems, len(result.events)
            left = {e.seq for e in self.policy.unpublished()}
            if self._on_apply is not None and result.events:
                self._on_apply(result.events)
        now = time.monotonic()
        self._recent.extend((now, e) for e in waiting if e.seq not in left)
        while self._recent and self._recent[0][0] < now - RESEND_SECONDS:
            self._recent.popleft()
        for problem in problems:
            self._skipped += 1
            audit.warning("fleet %s: skipped %s", self.link.fleet_name, problem)
        return applied

    def _maybe_snapshot(self, applied: int) -> None:
        self._since_snapshot += applied
        if self._since_snapshot < self._snapshot_every:
            return
        self._since_snapshot = 0
        previous = self.link.get_snapshot()
        snapshot = self.policy.snapshot()
        if self.link.put_snapshot(snapshot) and previous is not None:
            # Trim only what the previous snapshot covers, so a robot that has just
            # started from it still finds the entries that follow it.
            try:
                self.link.trim(str(previous["position"]))
            except (KeyError, ValueError):
                pass

    def _maybe_heartbeat(self) -> None:
        now = time.time()
        if now - self._last_heartbeat < 1.0:
            return
        self._last_heartbeat = now
        self.heartbeat()

    def heartbeat(self) -> None:
        """Tell the fleet this robot's status now."""
        self.link.heartbeat(
            self.policy.robot_id,
            {
                "source": self.policy.source,
                "time": time.time(),
                "position": self.policy.position,
                "unpublished": len(self.policy.unpublished()),
                "applied": self.policy.applied,
                "skipped": self._skipped,
                "origin": self.policy.origin(),
            },
        )

    def wait(self, *, timeout: float = 10.0, until: str | None = None) -> bool:
        """Run rounds until nothing of ours is unpublished and the stream's end is read.

        ``until`` waits for a given stream id instead of the current end.
        Returns False if ``timeout`` seconds passed first.
        """
        deadline = time.monotonic() + _SECONDS("timeout", timeout)
        while time.monotonic() < deadline:
            if self._thread is None:
                self.step(block=self._poll)
            else:
                self._wake.set()
                time.sleep(0.01)
            try:
                end = until if until is not None else self.link.last_id()
            except UnavailableError:
                continue
            caught_up = end is None or not later(end, self.policy.position)
            if self._connected and caught_up and not self.policy.unpublished():
                return True
        return False

    # -- in the background -------------------------------------------------

    def start(self) -> FleetSync:
        """Run rounds on a daemon thread until :meth:`close`.

        A second thread publishes each of the robot's rewards as soon as it is
        learnt, so a reward does not wait for the reader's blocking read.
        """
        if self._thread is None:
            self._thread = threading.Thread(
                target=self._run, name=f"fleet-{self.link.fleet_name}", daemon=True
            )
            self._publisher = threading.Thread(
                target=self._run_publisher, name=f"fleet-{self.link.fleet_name}-out", daemon=True
            )
            self._thread.start()
            self._publisher.start()
        return self

    def _run_publisher(self) -> None:
        while not self._stop.is_set():
            self._news.wait(0.25)
            self._news.clear()
            if self._stop.is_set() or not self._connected:
                continue
            try:
                self._publish()
            except UnavailableError:
                self._connected = False
                self._wake.set()
            except AuthError as exc:
                log.error("fleet %s: %s", self.link.fleet_name, exc)
                return
            except Exception:  # never take the robot down with the fleet
                log.exception("fleet %s: publishing failed", self.link.fleet_name)

    def _run(self) -> None:
        backoff = 0.05
        while not self._stop.is_set():
            try:
                self.step(block=self._poll)
            except AuthError as exc:
                log.error("fleet %s: %s; stopping fleet sync", self.link.fleet_name, exc)
                return
            except Exception:  # never take the robot down with the fleet
                log.exception("fleet %s: sync round failed", self.link.fleet_name)
                self._connected = False
            if self._connected:
                backoff = 0.05
                continue
            self._wake.wait(backoff)
            self._wake.clear()
            backoff = min(backoff * 2, 1.0)

    def close(self) -> None:
        """Stop the thread (after one last attempt to publish) and close the link."""
        self._stop.set()
        self._wake.set()
        self._news.set()
        for thread in (self._thread, self._publisher):
            if thread is not None:
                thread.join(timeout=5)
        self._thread = self._publisher = None
        if self._connected:
            try:
                self._publish()
            except UnavailableError:
                pass
        self.link.close()

"""The thread that keeps one robot's :class:`FleetPolicy` in step with the fleet stream."""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from ..checks import number
from ..closable import Closable
from ..errors import AuthError, InvalidArgumentError, StateFormatError, UnavailableError
from .events import FleetEvent, encode, sign
from .link import FleetLink, redact
from .policy import RESEND_SECONDS, Applied, FleetPolicy, later

__all__ = ["FleetSync"]

log = logging.getLogger("speechbandit.fleet")
audit = logging.getLogger("speechbandit.fleet.audit")

__all__ += ["RESEND_SECONDS"]

#: How long a round polls Redis while received entries wait for the learner's lock.
_RETRY = 0.002

#: The longest pause between two attempts to reach Redis again (outage or refused AUTH).
MAX_BACKOFF = 5.0

_SECONDS = number(low=0, low_open=True, high=3600)
_COUNT = number(integer=True, low=1, high=10**9)


class FleetSync(Closable):
    """Publishes a robot's rewards and applies everyone's, in stream order.

    Each round (:meth:`step`) it publishes the robot's rewards not yet read
    back from the stream, then reads what came after its position, checks it
    (outside the learner's lock) and applies it between two of the learner's
    calls (it never holds the learner's lock while it reads or checks, and it
    does not queue behind a decision's fsync: a decision that starts first
    takes the entries in itself). While Redis is unreachable, or refuses the
    credentials, a round does nothing but note it and the next ones try again
    (backing off to :data:`MAX_BACKOFF` seconds); the robot goes on deciding
    and learning alone, and when Redis answers again the next round re-sends,
    in order, everything that did not come back (a reward that reaches the
    stream twice is applied once), and, after a restart of the robot or of
    Redis, its own rewards of the last :data:`RESEND_SECONDS` (durable in its
    ledger). A robot whose position the stream was trimmed past starts again
    from the fleet snapshot.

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
        Called (holding ``lock``) after a batch was applied, with the entries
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
        self._cursor = policy.position  # the last stream id read (applied or waiting)
        self._connected = False
        self._refused = False  # the last attempt was refused (AUTH/ACL)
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
        policy.listen_applied(self._applied)
        self._server: str | None = None  # the Redis run id last seen (None: not in this process)

    # -- the rounds ------------------------------------------------------------

    @property
    def connected(self) -> bool:
        """Whether the last round reached Redis."""
        return self._connected

    @property
    def skipped(self) -> int:
        """How many stream entries were refused (malformed, forged, out of bounds) so far."""
        return self._skipped

    def step(self, *, block: float | None = None) -> int:
        """One round: publish, read, apply; the number of entries applied (0 while cut off)."""
        try:
            if not self._connected:
                self._reconnect()
            self._publish()
            if later(self.policy.position, self._cursor):
                self._cursor = self.policy.position
            entries = self.link.read(self._cursor, block=block)
            if entries and self._trimmed_past(self._cursor):
                entries = self.link.read(self._cursor, block=None)
            if entries:
                self.policy.receive(
                    entries, now=time.time(), key=self.link.key, fleet=self.link.fleet_name
                )
                self._cursor = entries[-1][0]
            applied = self._take_in()
            self._maybe_snapshot()
            self._maybe_heartbeat()
            return applied
        except UnavailableError as exc:
            if self._connected:
                log.warning("fleet %s: %s; carrying on alone", self.link.fleet_name, exc)
            self._connected = False
            return 0

    def _take_in(self) -> int:
        """Apply what was received between two of the learner's calls; how many were applied.

        The learner's lock is only tried, never waited for: while a call holds
        it (a decision through its fsync, say), that call's successor takes the
        entries in at its start, or the next round (which then polls Redis
        for a few milliseconds only) tries again.
        """
        if not self.policy.waiting or not self._lock.acquire(blocking=False):
            return 0
        try:
            return len(self.policy.absorb().events)
        finally:
            self._lock.release()

    def _applied(self, result: Applied) -> None:
        """After each absorb (on whichever thread): audit the refused, tell ``on_apply``."""
        self._since_snapshot += len(result.events)
        for problem in result.problems:
            self._skipped += 1
            audit.warning("fleet %s: skipped %s", self.link.fleet_name, problem)
        if self._on_apply is not None and result.events:
            self._on_apply(result.events)

    def _reconnect(self) -> None:
        self.link.ping()
        server = self.link.server_id()
        if server != self._server:
            self._resend_recent()
        self._server = server
        with self._publishing:
            self._sent = 0  # re-send whatever has not come back
        if self._refused:
            log.warning("fleet %s: Redis accepts the credentials again", self.link.fleet_name)
        self._connected, self._refused = True, False
        log.info("fleet %s: connected to %s", self.link.fleet_name, redact(self.link.url))

    def _resend_recent(self) -> None:
        # This process is new, or Redis restarted: with appendfsync everysec Redis
        # may have lost up to a second of entries, ours among them. Send again what
        # came back lately (kept in the ledger); robots that kept the first copy
        # skip the second (same identity).
        events = self.policy.resend()
        if events:
            self.link.publish([encode(e, self.link.key, self.link.fleet_name) for e in events])
            log.info(
                "fleet %s: re-sent %d recent entries (a restart)",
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
            self.policy.receive_snapshot(snapshot)
        except (ValueError, StateFormatError, TypeError) as exc:
            audit.warning("fleet %s: unusable snapshot skipped: %s", self.link.fleet_name, exc)
            return False
        self._cursor = str(snapshot["position"])
        log.info(
            "fleet %s: starting again from the snapshot at %s", self.link.fleet_name, self._cursor
        )
        return True

    def _publish(self) -> None:
        with self._publishing:
            tail = [e for e in self.policy.unpublished() if e.seq > self._sent]
            if tail:
                key, name = self.link.key, self.link.fleet_name
                self.link.publish([encode(e, key, name) for e in tail])
                self._sent = tail[-1].seq

    def _maybe_snapshot(self) -> None:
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
        """Tell the fleet this robot's status now (signed with the fleet key, if any)."""
        with self.policy._lock:  # the posteriors as of the position
            info: dict[str, Any] = {
                "source": self.policy.source,
                "time": time.time(),
                "position": self.policy.position,
                "unpublished": len(self.policy.unpublished()),
                "applied": self.policy.applied,
                "skipped": self._skipped,
                "origin": self.policy.origin(),
            }
            if self.policy.bayesian:
                info["posteriors"] = {
                    arm: [b.alpha, b.beta] for arm, b in self.policy.fleet_posteriors().items()
                }
        if self.link.key is not None:
            text = json.dumps(info, sort_keys=True)
            info["mac"] = sign({"beat": text}, self.link.key, self.link.fleet_name)
        self.link.heartbeat(self.policy.robot_id, info)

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
            if (
                self._connected
                and caught_up
                and not self.policy.unpublished()
                and not self.policy.waiting
            ):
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
            except (UnavailableError, AuthError):
                self._connected = False  # the reader reports it and tries again
                self._wake.set()
            except Exception:  # never take the robot down with the fleet
                log.exception("fleet %s: publishing failed", self.link.fleet_name)

    def _run(self) -> None:
        backoff = 0.05
        while not self._stop.is_set():
            try:
                # Entries waiting for the learner's lock: come back for them soon.
                self.step(block=_RETRY if self.policy.waiting else self._poll)
            except AuthError as exc:
                if not self._refused:
                    log.error(
                        "fleet %s: %s; carrying on alone, trying again every %.0f s at most",
                        self.link.fleet_name,
                        exc,
                        MAX_BACKOFF,
                    )
                self._connected, self._refused = False, True
            except Exception:  # never take the robot down with the fleet
                log.exception("fleet %s: sync round failed", self.link.fleet_name)
                self._connected = False
            if self._connected:
                backoff = 0.05
                continue
            self._wake.wait(backoff)
            self._wake.clear()
            backoff = min(backoff * 2, MAX_BACKOFF)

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

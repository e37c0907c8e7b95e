"""A fleet: several robots learn one policy together through Redis.

Each robot keeps its own ledger, the source of truth for its decisions, and
shares the rewards it learns from on a Redis Stream; every robot applies the
stream in its order (see :mod:`speechbandit.fleet.policy` for what a robot's
posterior is while it is cut off and after it heals). Needs the ``fleet``
extra (redis-py) and a Redis server. See docs/fleet.md.

>>> from speechbandit.fleet import FleetPolicy, FleetSync, open_learner, fleet_status
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Mapping
from typing import Any

from ..errors import InvalidArgumentError, UnavailableError, _renamed
from ..protocols import PersistentPolicy
from .events import FleetEvent
from .link import FleetLink, check_fleet_name, fleet_key, redact
from .policy import FleetPolicy
from .sync import FleetSync

log = logging.getLogger("speechbandit.fleet")

__all__ = [
    "Fleet",
    "FleetEvent",
    "FleetLink",
    "FleetPolicy",
    "FleetSync",
    "fleet_key",
    "fleet_policy",
    "fleet_status",
    "open_learner",
]


class Fleet:
    """A fleet to join: the :class:`~speechbandit.protocols.Sync` of :meth:`Learner.open`.

    ``Learner.open(path, policy, fleet=Fleet(url, fleet_name), robot_id=...)``
    opens a member's ledger (:func:`open_learner`). ``url`` is the Redis URL
    (``redis://127.0.0.1:6379/0``, no credentials in it; they come from the
    environment), ``fleet_name`` the fleet.

    Examples
    --------
    >>> Fleet("redis://127.0.0.1:6379/0", "mall-3f")
    Fleet('redis://127.0.0.1:6379/0', 'mall-3f')
    """

    def __init__(self, url: str, fleet_name: str) -> None:
        self.url = url
        self.fleet_name = check_fleet_name(fleet_name)

    def __repr__(self) -> str:
        return f"Fleet({redact(self.url)!r}, {self.fleet_name!r})"

    def open_learner(
        self,
        path: str | os.PathLike[str],
        policy: PersistentPolicy | None,
        settings: Mapping[str, Any],
    ) -> Any:
        """:func:`open_learner` with this fleet; ``settings`` are Learner.open's other arguments."""
        return open_learner(path, policy, fleet=self.url, fleet_name=self.fleet_name, **settings)


#: Where a fleet's cold start lives: ``"fleet"`` (one for the whole fleet, the
#: default) or ``"robot"`` (each robot pulls every arm itself).
COLD_STARTS = ("fleet", "robot")
#: The most stream entries one :func:`fleet_status` call folds itself (when no
#: robot reports the fleet's posteriors in its heartbeat).
STATUS_FOLD_LIMIT = 5000
#: Lag beyond this many entries is shown as "more than" it.
LAG_LIMIT = 1000


def fleet_policy(
    policy: PersistentPolicy, robot_id: str, *, cold_start: str = "fleet"
) -> PersistentPolicy:
    """``policy`` made a fleet member: the shared part wrapped in a :class:`FleetPolicy`.

    With ``cold_start="fleet"`` (the default) a :class:`~speechbandit.ColdStart`
    goes inside the shared policy: one cold start for the whole fleet, its
    ``pulls_per_arm`` counted across robots (each robot publishes its
    cold-start pulls). With ``"robot"`` it stays outside: each robot pulls every
    arm itself. Either way each robot's random generators are derived from the
    policy's and its ``robot_id``, so robots given the same seed draw differently.
    """
    from ..policies import ColdStart, policy_from_dict
    from .policy import _robot_rngs

    if cold_start not in COLD_STARTS:
        raise InvalidArgumentError(f"cold_start must be 'fleet' or 'robot', got {cold_start!r}")
    if isinstance(policy, FleetPolicy):
        return policy
    if isinstance(policy, ColdStart):
        if isinstance(policy.policy, FleetPolicy):
            return policy
        if cold_start == "robot":
            own = policy_from_dict(_robot_rngs(policy.to_dict(), robot_id))
            assert isinstance(own, ColdStart)
            return ColdStart(
                FleetPolicy(policy.policy, robot_id=robot_id),
                pulls_per_arm=policy.pulls_per_arm,
                seed=_rng_of(own),
            )
    return FleetPolicy(policy, robot_id=robot_id)


def _rng_of(policy: Any) -> Any:
    from ..policies._base import rng_from_dict

    return rng_from_dict(policy.to_dict()["state"]["rng"])


def member(policy: object) -> FleetPolicy | None:
    """The :class:`FleetPolicy` of a learner's policy, if it has one."""
    from ..policies import ColdStart

    if isinstance(policy, ColdStart):
        policy = policy.policy
    return policy if isinstance(policy, FleetPolicy) else None


def open_learner(
    path: str | os.PathLike[str],
    policy: PersistentPolicy | None = None,
    *,
    fleet: str,
    fleet_name: str,
    robot_id: str,
    start: bool = True,
    snapshot_every: int = 5000,
    on_apply: Any = None,
    cold_start: str = "fleet",
    **options: Any,
) -> Any:
    """Open a learner whose policy is shared with the fleet, and start its sync.

    ``Learner.open(path, policy, fleet=..., fleet_name=..., robot_id=...)``
    calls this. The sync thread stops when the learner closes. ``options``
    are the other arguments of :meth:`speechbandit.Learner.open`;
    ``cold_start`` is :func:`fleet_policy`'s (for a new ledger). Redis
    that cannot be reached now is no error (the robot starts alone and joins
    when it answers); credentials it refuses are (:class:`AuthError`),
    and so are a URL whose scheme does not match the server (``redis://`` to
    a TLS port or ``rediss://`` to a plain one) and a missing CA file
    (:class:`~speechbandit.errors.InvalidArgumentError`).
    """
    from ..ledger import Learner

    check_fleet_name(fleet_name)
    settings: dict[str, Any] = {
        "learn_from": None,
        "reward_timeout": None,
        "timeout_outcome": None,
        "readonly": False,
        "replace_policy": False,
        "clock": None,
    }
    unknown = sorted(set(options) - set(settings))
    if unknown:
        raise InvalidArgumentError(f"open_learner takes no {', '.join(unknown)}")
    settings.update(options)
    if not isinstance(robot_id, str) or not robot_id.strip():
        raise InvalidArgumentError(f"a fleet robot needs a robot_id, got {robot_id!r}")
    if cold_start not in COLD_STARTS:
        raise InvalidArgumentError(f"cold_start must be 'fleet' or 'robot', got {cold_start!r}")
    link = FleetLink(fleet, fleet_name)
    try:
        link.check()
    except UnavailableError:
        pass  # the sync connects when Redis answers
    except BaseException:
        link.close()
        raise
    if link.key is None:
        log.warning(
            "fleet %s: no SPEECHBANDIT_FLEET_KEY: stream entries are neither signed nor "
            "checked (anyone who can XADD can speak for a robot)",
            fleet_name,
        )
    try:
        shared = None if policy is None else fleet_policy(policy, robot_id, cold_start=cold_start)
        learner = Learner._open(path, shared, {**settings, "robot_id": robot_id})
    except BaseException:
        link.close()
        raise
    found = member(learner.policy)
    if found is None or found.robot_id != robot_id:
        learner.close()
        link.close()
        raise InvalidArgumentError(
            f"{path} holds no fleet policy of robot {robot_id!r}: a ledger joins a fleet "
            "when it is created"
        )
    sync = FleetSync(
        found, link, lock=learner._lock, snapshot_every=snapshot_every, on_apply=on_apply
    )
    learner._attach(sync)
    if start and not learner.readonly:
        sync.start()
    return learner


def fleet_status(url: str, fleet_name: str) -> dict[str, Any]:
    """What ``speechbandit fleet status`` shows: robots, their lag, the fleet's posteriors.

    Bounded per call: the posteriors are those the most caught-up robot last
    reported in its heartbeat (every robot holds the same fold of the stream,
    :class:`FleetPolicy`); only when none reports them is the newest snapshot
    plus at most :data:`STATUS_FOLD_LIMIT` entries after it folded here
    (``"partial"`` then says whether more were left). Each robot's lag is
    counted up to :data:`LAG_LIMIT`. A heartbeat that does not read (or,
    with a fleet key, is not signed by it) is left out and counted in
    ``"bad_heartbeats"``. A fleet name that matches no fleet on the server is
    an :class:`~speechbandit.errors.InvalidArgumentError` naming the fleets there.
    """
    import time

    from .policy import later

    with FleetLink(url, fleet_name) as link:
        last = link.last_id()
        length = link.length()
        raw = link.heartbeats()
        snapshot = link.get_snapshot()
        beats: dict[str, dict[str, Any]] = {}
        bad = 0
        for robot, info in raw.items():
            beat = _read_beat(info, link.key, fleet_name)
            if beat is None:
                bad += 1
            else:
                beats[robot] = beat
        bad += link.unreadable_heartbeats
        if not beats and not bad and last is None and snapshot is None:
            others = [name for name in link.fleets() if name != fleet_name]
            where = redact(url)
            if others:
                raise InvalidArgumentError(
                    f"no fleet named {fleet_name!r} on {where}; the fleets there: "
                    + ", ".join(others)
                )
            raise InvalidArgumentError(f"no fleet named {fleet_name!r} on {where}: it has none")
        lags = {
            robot: link.count_after(str(b["position"]), LAG_LIMIT) for robot, b in beats.items()
        }
        posteriors: dict[str, Any] = {}
        source = "heartbeat"
        partial = False
        skipped = 0
        reported = [b for b in beats.values() if b.get("posteriors")]
        if reported:
            newest = max(reported, key=lambda b: _stream_key(str(b["position"])))
            posteriors = {arm: tuple(ab) for arm, ab in newest["posteriors"].items()}
        else:
            source = "fold"
            base = snapshot["policy"] if snapshot else _first_origin(beats)
            entries: list[tuple[str, Any]] = []
            if base is not None:
                position = snapshot["position"] if snapshot else "0-0"
                while len(entries) < STATUS_FOLD_LIMIT:
                    batch = link.read(position, count=min(1000, STATUS_FOLD_LIMIT - len(entries)))
                    if not batch:
                        break
                    entries.extend(batch)
                    position = batch[-1][0]
                partial = len(entries) >= STATUS_FOLD_LIMIT and later(last or "0-0", position)
                posteriors, skipped = _fold(base, snapshot, entries, link.key, fleet_name)
    now = time.time()
    robots = []
    for robot, info in sorted(beats.items()):
        robots.append(
            {
                "robot": robot,
                "last_seen": info["time"],
                "seconds_ago": max(0.0, now - info["time"]),
                "lag": lags[robot],
                "unpublished": info["unpublished"],
                "skipped": info["skipped"],
            }
        )
    return {
        "fleet": fleet_name,
        "server": redact(url),
        "entries": length,
        "last_id": last,
        "robots": robots,
        "posteriors": posteriors,
        "posteriors_from": source,
        "partial": partial,
        "skipped": skipped + sum(r["skipped"] for r in robots),
        "bad_heartbeats": bad,
        "signed": link.key is not None,
    }


def _fold(
    base: Any, snapshot: Any, entries: list[tuple[str, Any]], key: bytes | None, name: str
) -> tuple[dict[str, Any], int]:
    """The posteriors of ``base`` (+ ``snapshot``) with ``entries`` applied; entries refused."""
    from ..errors import SpeechBanditError
    from ..policies import policy_from_dict

    try:
        shared = FleetPolicy(policy_from_dict(base), robot_id="fleet-status", reseed=False)
        if snapshot is not None:
            shared.restart_from(snapshot)
        skipped = len(shared.apply(entries, key=key, fleet=name).problems)
        if not shared.bayesian:
            return {}, skipped
        return {n: (b.alpha, b.beta) for n, b in shared.fleet_posteriors().items()}, skipped
    except (SpeechBanditError, ValueError, TypeError, KeyError):
        return {}, 0  # no usable origin or snapshot: no posteriors to show


def _stream_key(text: str) -> tuple[int, int]:
    from .policy import _stream_id

    try:
        return _stream_id(text)
    except ValueError:
        return (-1, -1)


def _read_beat(info: object, key: bytes | None, fleet_name: str) -> dict[str, Any] | None:
    """A heartbeat as fleet status shows it, or None if it does not read (or is not signed)."""
    import math

    from .events import sign

    if not isinstance(info, Mapping):
        return None
    if key is not None:
        mac = info.get("mac")
        text = json.dumps({k: v for k, v in info.items() if k != "mac"}, sort_keys=True)
        if not isinstance(mac, str) or mac != sign({"beat": text}, key, fleet_name):
            return None
    beat: dict[str, Any] = dict(info)
    when, position = info.get("time"), info.get("position", "0-0")
    if isinstance(when, bool) or not isinstance(when, (int, float)) or not math.isfinite(when):
        return None
    if not isinstance(position, str) or _stream_key(position) == (-1, -1):
        return None
    for field in ("unpublished", "skipped"):
        count = info.get(field, 0)
        if isinstance(count, bool) or not isinstance(count, int) or count < 0:
            return None
        beat[field] = count
    beat["time"] = float(when)
    posteriors = info.get("posteriors")
    if posteriors is not None:
        if not isinstance(posteriors, Mapping) or not all(
            isinstance(arm, str)
            and isinstance(ab, list)
            and len(ab) == 2
            and all(
                not isinstance(x, bool)
                and isinstance(x, (int, float))
                and math.isfinite(x)
                and x > 0
                for x in ab
            )
            for arm, ab in posteriors.items()
        ):
            return None
    return beat


def _first_origin(beats: Mapping[str, Any]) -> Any:
    for info in beats.values():
        if isinstance(info, Mapping) and isinstance(info.get("origin"), Mapping):
            return info["origin"]
    return None


__getattr__ = _renamed(__name__, "FleetAuthError", "FleetEventError", "FleetUnavailableError")

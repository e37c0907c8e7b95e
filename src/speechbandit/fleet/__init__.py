"""A fleet: several robots learn one policy together through Redis.

Each robot keeps its own ledger, the source of truth for its decisions, and
shares the rewards it learns from on a Redis Stream; every robot applies the
stream in its order (see :mod:`speechbandit.fleet.policy` for what a robot's
posterior is while it is cut off and after it heals). Needs the ``fleet``
extra (redis-py) and a Redis server. See docs/fleet.md.

>>> from speechbandit.fleet import FleetPolicy, FleetSync, open_learner, fleet_status
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

from ..errors import InvalidArgumentError, UnavailableError, _renamed
from ..protocols import PersistentPolicy
from .events import FleetEvent
from .link import FleetLink, check_fleet_name, redact
from .policy import FleetPolicy
from .sync import FleetSync

__all__ = [
    "Fleet",
    "FleetEvent",
    "FleetLink",
    "FleetPolicy",
    "FleetSync",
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


def fleet_policy(policy: PersistentPolicy, robot_id: str) -> PersistentPolicy:
    """``policy`` made a fleet member: the shared part wrapped in a :class:`FleetPolicy`.

    A :class:`~speechbandit.ColdStart` stays outside (each robot pulls every
    arm for itself; the rewards of those pulls are shared like any other).
    """
    from ..policies import ColdStart
    from ..policies._base import rng_from_dict

    if isinstance(policy, FleetPolicy):
        return policy
    if isinstance(policy, ColdStart):
        if isinstance(policy.policy, FleetPolicy):
            return policy
        rng = rng_from_dict(policy.to_dict()["state"]["rng"])
        return ColdStart(
            FleetPolicy(policy.policy, robot_id=robot_id),
            pulls_per_arm=policy.pulls_per_arm,
            seed=rng,
        )
    return FleetPolicy(policy, robot_id=robot_id)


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
    **options: Any,
) -> Any:
    """Open a learner whose policy is shared with the fleet, and start its sync.

    ``Learner.open(path, policy, fleet=..., fleet_name=..., robot_id=...)``
    calls this. The sync thread stops when the learner closes. ``options``
    are the other arguments of :meth:`speechbandit.Learner.open`. Redis
    that cannot be reached now is no error (the robot starts alone and joins
    when it answers); credentials it refuses are (:class:`AuthError`).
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
    link = FleetLink(fleet, fleet_name)
    try:
        link.ping()
    except UnavailableError:
        pass  # the sync connects when Redis answers
    except BaseException:
        link.close()
        raise
    try:
        shared = None if policy is None else fleet_policy(policy, robot_id)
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
    """What ``speechbandit fleet status`` shows: robots, their lag, the fleet's posteriors."""
    import time

    from .policy import later

    with FleetLink(url, fleet_name) as link:
        last = link.last_id()
        length = link.length()
        beats = link.heartbeats()
        snapshot = link.get_snapshot()
        entries: list[tuple[str, Any]] = []
        position = snapshot["position"] if snapshot else "0-0"
        while True:
            batch = link.read(position, count=5000)
            if not batch:
                break
            entries.extend(batch)
            position = batch[-1][0]
    posteriors: dict[str, Any] = {}
    skipped = 0
    if snapshot is not None or entries:
        from ..policies import policy_from_dict

        base = snapshot["policy"] if snapshot else None
        if base is None:
            base = _first_origin(beats)
        if base is not None:
            shared = FleetPolicy(policy_from_dict(base), robot_id="fleet-status")
            if snapshot is not None:
                shared.restart_from(snapshot)
            skipped = len(shared.apply(entries).problems)
            posteriors = {name: (b.alpha, b.beta) for name, b in shared.fleet_posteriors().items()}
    now = time.time()
    robots = []
    for robot, info in sorted(beats.items()):
        pos = str(info.get("position", "0-0"))
        lag = sum(1 for entry_id, _ in entries if _safe_later(entry_id, pos, later))
        robots.append(
            {
                "robot": robot,
                "last_seen": float(info.get("time", 0.0)),
                "seconds_ago": max(0.0, now - float(info.get("time", 0.0))),
                "lag": lag,
                "unpublished": int(info.get("unpublished", 0)),
            }
        )
    return {
        "fleet": fleet_name,
        "server": redact(url),
        "entries": length,
        "last_id": last,
        "robots": robots,
        "posteriors": posteriors,
        "skipped": skipped,
    }


def _safe_later(a: str, b: str, later: Any) -> bool:
    try:
        return bool(later(a, b))
    except ValueError:
        return False


def _first_origin(beats: Mapping[str, Any]) -> Any:
    for info in beats.values():
        if isinstance(info, Mapping) and isinstance(info.get("origin"), Mapping):
            return info["origin"]
    return None


__getattr__ = _renamed(__name__, "FleetAuthError", "FleetEventError", "FleetUnavailableError")

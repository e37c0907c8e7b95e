"""Learner.open hands a fleet member's opening to a Sync: the ledger imports no fleet."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest

from speechbandit import SPEECH_ARMS, InvalidArgumentError, Learner, ThompsonSampling
from speechbandit.fleet import Fleet, FleetPolicy
from speechbandit.protocols import PersistentPolicy, Sync

from .fleet_helpers import RedisServer


class Recording:
    """A Sync of one's own: opens the learner alone and remembers what it was given."""

    def __init__(self) -> None:
        self.calls: list[dict[str, Any]] = []

    def open_learner(
        self,
        path: str | os.PathLike[str],
        policy: PersistentPolicy | None,
        settings: Mapping[str, Any],
    ) -> Learner:
        self.calls.append(dict(settings))
        return Learner._open(path, policy, settings)


def test_learner_open_hands_a_member_to_its_sync(tmp_path: Path) -> None:
    """fleet=<a Sync> opens through it, with robot_id and the other settings."""
    sync = Recording()
    assert isinstance(sync, Sync)
    policy = ThompsonSampling(SPEECH_ARMS, seed=1)
    with Learner.open(tmp_path / "a.db", policy, fleet=sync, robot_id="a") as learner:
        learner.decide()
    assert sync.calls and sync.calls[0]["robot_id"] == "a"
    assert sync.calls[0]["readonly"] is False


def test_a_sync_needs_a_robot_id_and_no_fleet_name(tmp_path: Path) -> None:
    """A member without robot_id, or a Sync with a fleet_name, is refused before any file."""
    policy = ThompsonSampling(SPEECH_ARMS, seed=2)
    with pytest.raises(InvalidArgumentError, match="robot_id"):
        Learner.open(tmp_path / "a.db", policy, fleet=Recording())
    with pytest.raises(InvalidArgumentError, match="fleet_name"):
        Learner.open(tmp_path / "a.db", policy, fleet=Recording(), fleet_name="f", robot_id="a")
    assert not (tmp_path / "a.db").exists()


def test_a_fleet_object_joins_a_real_fleet(redis_server: RedisServer, tmp_path: Path) -> None:
    """fleet=Fleet(url, name) is the same member as fleet=url, fleet_name=name."""
    fleet = Fleet(redis_server.url, "f")
    assert "f" in repr(fleet) and isinstance(fleet, Sync)
    policy = ThompsonSampling(SPEECH_ARMS, seed=3)
    with Learner.open(tmp_path / "a.db", policy, fleet=fleet, robot_id="a") as learner:
        assert isinstance(learner.policy, FleetPolicy)
        learner.decide()
    with Learner.open(
        tmp_path / "a.db", fleet=redis_server.url, fleet_name="f", robot_id="a"
    ) as again:
        assert isinstance(again.policy, FleetPolicy)


def test_a_fleet_name_is_checked_when_the_fleet_is_made() -> None:
    """A bad fleet name fails at Fleet(...), naming the rule."""
    with pytest.raises(InvalidArgumentError, match="fleet_name"):
        Fleet("redis://127.0.0.1:6379/0", "no spaces")

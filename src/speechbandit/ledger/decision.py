"""A decision and the rewards joined to it, as frozen values."""

from __future__ import annotations

import copy
import json
from collections.abc import Mapping
from datetime import datetime
from typing import Any, Literal

import attrs

from ..arms import Arm
from ..beta import Beta

__all__ = ["Decision", "Phase", "Reward"]

Phase = Literal["cold_start", "bandit"]


@attrs.frozen
class Reward:
    """One reward signal's value for one decision: what, where from, when.

    Examples
    --------
    >>> from datetime import datetime, timezone
    >>> Reward(1.0, "tablet", datetime(2024, 5, 1, tzinfo=timezone.utc)).value
    1.0
    """

    value: float
    source: str | None
    timestamp: datetime


try:  # the ``fast`` extra
    from orjson import dumps as _dumps
    from orjson import loads as _loads
except ImportError:  # pragma: no cover - the stdlib does the same, slower
    _dumps, _loads = json.dumps, json.loads  # type: ignore[assignment]


def _copy_dict(value: Mapping[str, Any]) -> dict[str, Any]:
    # The values are JSON-ready by construction; a JSON round trip copies them
    # several times faster than copy.deepcopy (orjson's many times faster).
    try:
        copied: dict[str, Any] = _loads(_dumps(value))
    except (TypeError, ValueError):
        return copy.deepcopy(dict(value))
    if type(copied) is not dict:
        return copy.deepcopy(dict(value))
    return copied


def _floats(value: Mapping[str, float]) -> dict[str, float]:
    return {str(key): float(share) for key, share in value.items()}


def _betas(value: Mapping[str, Beta]) -> dict[str, Beta]:
    return dict(value)


def _rewards(value: Mapping[str, Reward]) -> dict[str, Reward]:
    return dict(value)


@attrs.frozen
class Decision:
    """One choice of the learner: which arm, why, with what probability.

    Decisions are made by :meth:`speechbandit.Learner.decide`, which returns
    one with no rewards yet; :meth:`speechbandit.Learner.decision` returns the
    decision as stored, rewards included.

    Attributes
    ----------
    id : str
        Unique, and sorted by time as a string (26 base32 characters).
    timestamp : datetime
        When the choice was made, in UTC.
    arm : Arm
        The arm chosen.
    context : dict
        The JSON-ready context passed to ``decide``.
    propensity : float
        The probability the policy had of choosing ``arm`` (exact for
        Thompson sampling), for off-policy evaluation.
    propensities : dict of str to float
        That probability for every arm, by name (0 for arms not allowed).
    policy : str
        The policy's kind (``"thompson"``; ``"ThompsonSampling"`` in logs written before kinds).
    policy_config : dict
        The policy's configuration (``policy.config()``).
    posteriors : dict of str to Beta
        Every arm's posterior just before the choice, by name; empty for a
        policy without posteriors (UCB1, Uniform).
    cold_start : bool
        Whether this was a cold-start pull (:class:`speechbandit.ColdStart`).
    learn_from : str
        The reward signal the policy learnt from when the choice was made.
    robot_id : str
        Who made the choice.
    rewards : dict of str to Reward
        The rewards joined so far, by signal name.
    expired : str or None
        ``"no_reward"`` or ``"failure"`` once ``reward_timeout`` closed the
        decision without a learning reward, else None.

    Examples
    --------
    >>> from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
    >>> import tempfile, pathlib
    >>> folder = tempfile.mkdtemp()
    >>> with Learner.open(pathlib.Path(folder) / "robot.db",
    ...                   ThompsonSampling(SPEECH_ARMS, seed=1)) as learner:
    ...     decision = learner.decide({"crowd": "small"})
    ...     decision.arm.name, round(decision.propensity, 4), decision.phase
    ('SD', 0.1667, 'bandit')
    """

    id: str
    timestamp: datetime
    arm: Arm
    context: dict[str, Any] = attrs.field(converter=_copy_dict)
    propensity: float
    propensities: dict[str, float] = attrs.field(converter=_floats)
    policy: str
    policy_config: dict[str, Any] = attrs.field(converter=_copy_dict)
    posteriors: dict[str, Beta] = attrs.field(converter=_betas)
    cold_start: bool
    learn_from: str
    robot_id: str
    rewards: dict[str, Reward] = attrs.field(factory=dict, converter=_rewards)
    expired: str | None = None

    @property
    def phase(self) -> Phase:
        """``"cold_start"`` or ``"bandit"``, as the interaction table writes it."""
        return "cold_start" if self.cold_start else "bandit"

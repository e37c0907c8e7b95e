"""The robot layer's exceptions, defined in :mod:`speechbandit.errors`.

A bad ``robot.toml`` is a :class:`~speechbandit.errors.ConfigError`; a busy
robot or an undecided encounter an :class:`~speechbandit.errors.InvalidStateError`;
a closed one a :class:`~speechbandit.errors.ClosedError` (``component`` is
``"robot"`` or ``"encounter"``).
"""

from __future__ import annotations

from ..errors import ConfigError, _renamed

__all__ = ["ConfigError"]

__getattr__ = _renamed(
    __name__, "EncounterClosedError", "RobotBusyError", "RobotClosedError", "UndecidedError"
)

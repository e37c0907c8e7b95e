"""Echo every reward a deployment receives, whatever its source, as one line each.

:class:`RewardEcho` prints the rewards the robot stores (transcript, stdin
ratings and votes, :meth:`Robot.reward`) as they happen, through
:meth:`Robot.observe_rewards`, and, when another writer shares the learner
(the reward console's tablet and observer pages), finds theirs by looking
at the robot's recent decisions in the ledger (:meth:`RewardEcho.poll`, or
a thread with :meth:`RewardEcho.start`). Each (decision, signal) is shown once.

Examples
--------
>>> import tempfile, pathlib
>>> from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
>>> from speechbandit.robot import Robot
>>> learner = Learner.open(pathlib.Path(tempfile.mkdtemp()) / "r.db",
...                        ThompsonSampling(SPEECH_ARMS, seed=1))
>>> robot = Robot(learner)
>>> echo = RewardEcho(robot, print)
>>> encounter = robot.begin(); _ = encounter.greet(); _ = encounter.close()  # doctest: +ELLIPSIS
= reward R_c=0 for ... (transcript)
= reward R_t=0 for ... (transcript)
>>> _ = learner.reward(encounter.decision_id, 1.0, signal="R_u", source="tablet")  # elsewhere
>>> echo.poll()  # doctest: +ELLIPSIS
= reward R_u=1 for ... (tablet)
1
>>> robot.close(); learner.close()
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from .._predictions import rounded
from ..closable import Closable
from .robot import RecordedReward, Robot

__all__ = ["RewardEcho"]


class RewardEcho(Closable):
    """Prints ``= reward SIGNAL=VALUE for DECISION (SOURCE)`` once per reward received."""

    def __init__(self, robot: Robot, show: Callable[[str], None]) -> None:
        self.robot = robot
        self.show = show
        self._seen: set[tuple[str, str]] = set()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        robot.observe_rewards(self._recorded)

    def _line(self, decision_id: str, signal: str, value: float, source: str | None) -> None:
        with self._lock:
            if (decision_id, signal) in self._seen:
                return
            self._seen.add((decision_id, signal))
        self.show(f"= reward {signal}={rounded(value)} for {decision_id} ({source or 'unnamed'})")

    def _recorded(self, record: RecordedReward) -> None:
        if record.stored:
            self._line(record.decision_id, record.signal, record.value, record.source)

    def poll(self) -> int:
        """Show the rewards other writers stored for the open and last encounters; how many."""
        status = self.robot.status()
        shown = 0
        for encounter in (status.current, status.last):
            if encounter is None or not encounter.decision_id:
                continue
            decision = self.robot.learner.decision(encounter.decision_id)
            for signal, record in sorted(decision.rewards.items()):
                with self._lock:
                    new = (decision.id, signal) not in self._seen
                if new:
                    self._line(decision.id, signal, record.value, record.source)
                    shown += 1
        return shown

    def start(self, every: float = 0.5) -> None:
        """Poll from a daemon thread every ``every`` seconds until :meth:`close`."""

        def loop() -> None:
            while not self._stop.wait(every):
                try:
                    self.poll()
                except Exception:  # the learner closed under us: stop quietly
                    return

        self._thread = threading.Thread(target=loop, name="reward-echo", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the polling thread (the robot's own rewards are still echoed)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

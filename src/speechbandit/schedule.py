"""A counterbalanced study schedule: which condition runs in which block of which day.

The field study's uniform condition ran mostly on holidays and its learning conditions on
weekdays, so "a fair comparison was difficult" (the paper's own words): the population
changed with the condition. :func:`make_schedule` makes that hard: the study's days are cut
into ``blocks`` equal blocks of opening hours, and the conditions are given to the blocks by a
**stratified permuted-block design**. The blocks are split into two strata, weekend and
weekday; within each stratum, in time order, every run of ``k`` consecutive blocks (``k``
conditions) gets a fresh random permutation of the conditions (the rows of a randomised
Latin square, read one after the other). A last, incomplete run gets a random subset, chosen
so that the weekend stratum's extra blocks and the weekday stratum's go to different
conditions where they can. Hence every condition has the same number of blocks (within one)
and the same number of weekend blocks (within one), and which block it gets is random within
those constraints. A seed makes the schedule reproducible.

Examples
--------
>>> from datetime import date
>>> plan = make_schedule(["R_u", "uniform"], start=date(2026, 3, 6), days=4, blocks=2, seed=1)
>>> [(b.date.isoformat(), b.block, b.weekend) for b in plan.blocks[:3]]
[('2026-03-06', 1, False), ('2026-03-06', 2, False), ('2026-03-07', 3, True)]
>>> sorted(plan.counts().items()), sorted(plan.counts(weekend=True).items())
([('R_u', 4), ('uniform', 4)], [('R_u', 2), ('uniform', 2)])
"""

from __future__ import annotations

import csv
import os
from collections.abc import Callable, Iterable, Sequence
from datetime import date, datetime, time, timedelta
from pathlib import Path
from typing import TYPE_CHECKING, Final

import attrs
import numpy as np

from .checks import check_text
from .closable import Closable
from .errors import InvalidArgumentError

if TYPE_CHECKING:  # pragma: no cover
    from .robot.config import RobotConfig

__all__ = [
    "DESIGN",
    "BlockListener",
    "SCHEDULE_COLUMNS",
    "Schedule",
    "ScheduledBlock",
    "condition_config",
    "condition_store",
    "make_schedule",
    "read_schedule",
]

#: The design :func:`make_schedule` draws, as the schedule's CSV and the docs name it.
DESIGN: Final = "stratified permuted-block (weekend/weekday strata; Latin-square rows)"
#: The CSV's columns, in order.
SCHEDULE_COLUMNS: Final = (
    "date",
    "block",
    "slot",
    "weekday",
    "weekend",
    "start",
    "end",
    "condition",
)


@attrs.frozen
class ScheduledBlock:
    """One block of the study: a stretch of one day's opening hours and its condition.

    ``block`` numbers the study's blocks from 1 in time order, ``slot`` the block within
    its day (1 = the first of the day); ``start`` and ``end`` are local times (the block
    runs from ``start`` up to, not including, ``end``).
    """

    date: date
    block: int
    slot: int
    start: time
    end: time
    condition: str

    @property
    def weekend(self) -> bool:
        """Whether the block falls on a Saturday or Sunday."""
        return self.date.weekday() >= 5

    @property
    def weekday(self) -> str:
        """The day's English name (``"Saturday"``)."""
        return self.date.strftime("%A")

    @property
    def ends(self) -> datetime:
        """When the block ends (local, naive)."""
        return datetime.combine(self.date, self.end)

    def covers(self, moment: datetime) -> bool:
        """Whether ``moment`` (local, naive) falls in this block."""
        return moment.date() == self.date and self.start <= moment.time() < self.end


@attrs.frozen
class Schedule:
    """A study's blocks in time order, each with its condition."""

    blocks: tuple[ScheduledBlock, ...]

    @property
    def conditions(self) -> tuple[str, ...]:
        """The conditions, in the order they first run."""
        return tuple(dict.fromkeys(b.condition for b in self.blocks))

    def counts(self, *, weekend: bool | None = None) -> dict[str, int]:
        """Blocks per condition (only weekend blocks, or only weekday ones, if asked)."""
        found = dict.fromkeys(self.conditions, 0)
        for b in self.blocks:
            if weekend is None or b.weekend == weekend:
                found[b.condition] += 1
        return found

    def block_at(self, moment: datetime) -> ScheduledBlock | None:
        """The block running at ``moment`` (local, naive), or None outside every block."""
        for b in self.blocks:
            if b.covers(moment):
                return b
        return None

    def next_block(self, moment: datetime) -> ScheduledBlock | None:
        """The first block that has not ended at ``moment`` (None once the study is over)."""
        for b in self.blocks:
            if datetime.combine(b.date, b.end) > moment:
                return b
        return None

    def block(self, number: int) -> ScheduledBlock:
        """The block numbered ``number`` (from 1)."""
        for b in self.blocks:
            if b.block == number:
                return b
        raise InvalidArgumentError(
            f"the schedule has blocks 1 to {len(self.blocks)}, not block {number!r}"
        )

    def write_csv(self, path: str | os.PathLike[str]) -> Path:
        """Write the schedule as CSV (:data:`SCHEDULE_COLUMNS`); returns the path."""
        target = Path(path)
        with open(target, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle, lineterminator="\n")
            writer.writerow(SCHEDULE_COLUMNS)
            for b in self.blocks:
                writer.writerow(
                    [
                        b.date.isoformat(),
                        b.block,
                        b.slot,
                        b.weekday,
                        int(b.weekend),
                        b.start.strftime("%H:%M"),
                        b.end.strftime("%H:%M"),
                        b.condition,
                    ]
                )
        return target


def _hours(hours: tuple[time, time] | str) -> tuple[time, time]:
    if isinstance(hours, str):
        first, sep, last = hours.partition("-")
        try:
            # Without a "-", the whole text is parsed as the first time and fails below.
            hours = (
                time.fromisoformat((first if sep else hours + "?").strip()),
                time.fromisoformat(last.strip()),
            )
        except ValueError:
            raise InvalidArgumentError(
                f"hours must look like '10:00-18:00', got {hours!r}"
            ) from None
    opening, closing = hours
    if not opening < closing:
        raise InvalidArgumentError(f"the opening hours must end after they start, got {hours!r}")
    return opening, closing


def _slots(opening: time, closing: time, blocks: int) -> list[tuple[time, time]]:
    day = date(2000, 1, 1)
    first = datetime.combine(day, opening)
    length = (datetime.combine(day, closing) - first) / blocks
    if length < timedelta(minutes=1):
        raise InvalidArgumentError(f"{blocks} blocks leave less than a minute each")
    marks = [first + i * length for i in range(blocks)] + [datetime.combine(day, closing)]
    return [(marks[i].time().replace(microsecond=0), marks[i + 1].time()) for i in range(blocks)]


def make_schedule(
    conditions: Sequence[str],
    *,
    start: date,
    days: int,
    blocks: int = 1,
    seed: int,
    hours: tuple[time, time] | str = "10:00-18:00",
) -> Schedule:
    """Draw a counterbalanced schedule (the design in the module docstring).

    Parameters
    ----------
    conditions : sequence of str
        The conditions: signals learnt from (``"R_u"``, ``"R_c"``...) and ``"uniform"``.
    start : datetime.date
        The study's first day.
    days : int
        How many consecutive days it runs (every day, weekends included).
    blocks : int
        Blocks per day: the opening hours are cut into this many equal parts.
    seed : int
        Seed of the randomisation.
    hours : str or (time, time)
        The opening hours, ``"10:00-18:00"`` by default.
    """
    if isinstance(conditions, str) or not isinstance(conditions, Sequence):
        raise InvalidArgumentError(f"conditions must be a list of names, got {conditions!r}")
    names = [check_text("conditions", c) for c in conditions]
    if len(names) < 2 or len(set(names)) != len(names):
        raise InvalidArgumentError(f"need two or more different conditions, got {names!r}")
    if not isinstance(start, date) or isinstance(start, datetime):
        raise InvalidArgumentError(f"start must be a date, got {start!r}")
    for name, value, low in (("days", days, 1), ("blocks", blocks, 1), ("seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise InvalidArgumentError(f"{name} must be a whole number >= {low}, got {value!r}")
    slots = _slots(*_hours(hours), blocks)
    rng = np.random.default_rng(seed)
    cells = [
        (start + timedelta(days=d), s) for d in range(days) for s in range(blocks)
    ]  # (day, slot) in time order
    k = len(names)
    chosen: dict[int, str] = {}
    extra: set[str] = set()  # conditions given an incomplete run's extra block already
    for weekend in (True, False):
        stratum = [i for i, (day, _) in enumerate(cells) if (day.weekday() >= 5) == weekend]
        full, rest = divmod(len(stratum), k)
        order: list[str] = []
        for _ in range(full):
            order += [names[j] for j in rng.permutation(k)]
        if rest:
            fresh = [n for n in names if n not in extra]
            used = [n for n in names if n in extra]
            pool = [fresh[j] for j in rng.permutation(len(fresh))]
            pool += [used[j] for j in rng.permutation(len(used))]
            tail = pool[:rest]
            extra.update(tail)
            order += [tail[j] for j in rng.permutation(rest)]
        chosen.update(zip(stratum, order, strict=True))
    return Schedule(
        tuple(
            ScheduledBlock(day, i + 1, s + 1, *slots[s], chosen[i])
            for i, (day, s) in enumerate(cells)
        )
    )


def read_schedule(path: str | os.PathLike[str]) -> Schedule:
    """Read a schedule CSV written by :meth:`Schedule.write_csv` (or by hand, same columns)."""
    source = Path(path)
    try:
        handle = open(source, newline="", encoding="utf-8")
    except OSError as exc:
        raise InvalidArgumentError(f"cannot read the schedule {str(source)!r}: {exc}") from exc
    with handle:
        reader = csv.DictReader(handle)
        missing = [c for c in ("date", "block", "start", "end", "condition")
                   if c not in (reader.fieldnames or ())]  # fmt: skip
        if missing:
            raise InvalidArgumentError(
                f"{source}: the schedule lacks column(s) {', '.join(missing)}"
            )
        found: list[ScheduledBlock] = []
        for line, row in enumerate(reader, start=2):
            try:
                found.append(
                    ScheduledBlock(
                        date.fromisoformat(row["date"]),
                        int(row["block"]),
                        int(row.get("slot") or 1),
                        time.fromisoformat(row["start"]),
                        time.fromisoformat(row["end"]),
                        check_text("condition", (row["condition"] or "").strip()),
                    )
                )
            except (TypeError, ValueError) as exc:
                raise InvalidArgumentError(f"{source}, line {line}: {exc}") from None
    if not found:
        raise InvalidArgumentError(f"{source}: the schedule has no block")
    return _checked(found, source)


def _checked(found: Iterable[ScheduledBlock], source: Path) -> Schedule:
    blocks = tuple(found)
    numbers = [b.block for b in blocks]
    if numbers != list(range(1, len(blocks) + 1)):
        raise InvalidArgumentError(f"{source}: the blocks must be numbered 1, 2, ... in order")
    for earlier, later in zip(blocks, blocks[1:], strict=False):
        if (later.date, later.start) < (earlier.date, earlier.end):
            raise InvalidArgumentError(
                f"{source}: block {later.block} starts before block {earlier.block} ends"
            )
    return Schedule(blocks)


class BlockListener(Closable):
    """A listener that ends at a block's end: ``run --schedule`` switches condition there.

    Events come from ``inner`` until ``clock()`` (local time, naive) reaches ``end``;
    then :class:`~speechbandit.robot.listener.EndOfInput`, so the robot's loop closes the
    open encounter (its rewards stored) and returns. ``inner`` stays open for the next
    block; :attr:`exhausted` says whether ``inner`` itself ended.

    Parameters
    ----------
    inner : Listener
        The visitors' events (standard input's lines, a recogniser...).
    end : datetime.datetime
        When the block ends.
    clock : callable
        The local time now (``datetime.now`` by default).
    """

    def __init__(
        self,
        inner: object,
        end: datetime,
        clock: Callable[[], datetime] = datetime.now,
    ) -> None:
        self._inner = inner
        self._end = end
        self._clock = clock
        self.exhausted = False

    def listen(self, timeout: float | None) -> object:
        """The inner listener's next event, or the end of input once the block is over."""
        from .robot.listener import EndOfInput

        left = (self._end - self._clock()).total_seconds()
        if left <= 0:
            return EndOfInput()
        wait = left if timeout is None else min(timeout, left)
        event = self._inner.listen(wait)  # type: ignore[attr-defined]
        if isinstance(event, EndOfInput):
            self.exhausted = True
        return event

    def close(self) -> None:
        """Nothing to release: the inner listener is the caller's."""


def condition_store(store: str | os.PathLike[str], condition: str) -> Path:
    """The ledger of one condition: ``mall.db`` -> ``mall-R_u.db`` (one ledger per condition)."""
    path = Path(store)
    return path.with_name(f"{path.stem}-{condition}{path.suffix}")


def condition_config(config: RobotConfig, condition: str) -> RobotConfig:
    """``config`` for one condition of a schedule: its own ledger, its signal or uniform.

    A learnt condition learns from its signal (``learn_from``); ``"uniform"`` plays the
    arms uniformly at random (``[policy] kind = "uniform"``), recording every signal. A
    fleet's name gets the condition too, so the conditions never share a policy.
    """
    signals = _config_signals(config)
    if condition != "uniform" and condition not in signals:
        raise InvalidArgumentError(
            f"the schedule's condition {condition!r} is no signal of {config.source}: it "
            f"gives {', '.join(signals) or 'none'} (or 'uniform')"
        )
    changes: dict[str, object] = {"store": condition_store(config.store, condition)}
    if condition == "uniform":
        changes["policy_kind"] = "uniform"
    else:
        changes["learn_from"] = condition
    if config.fleet_name is not None:
        changes["fleet_name"] = f"{config.fleet_name}-{condition}"
    return attrs.evolve(config, **changes)  # type: ignore[arg-type]


def _config_signals(config: RobotConfig) -> tuple[str, ...]:
    from .rewards import GradedRating

    found: list[str] = []
    if config.rating is not None:
        found.append("R_u_graded" if isinstance(config.rating, GradedRating) else "R_u")
    for source in (config.closure, config.min_turns, *config.observers, *config.composites):
        if source is not None:
            found.append(source.signal)
    return tuple(dict.fromkeys(found))

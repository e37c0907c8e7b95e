"""The interaction table: one validated row per interaction of a deployment.

A table comes from a CSV file (the format in ``docs/interaction-table-analysis.md``),
from the ledger's SQLite or JSONL store, or from a list of dicts.  Every row is
checked; the first bad value raises :class:`InteractionTableError` naming the
row number and the column.

Examples
--------
>>> rows = [
...     {"arm": "SC", "phase": "cold_start", "condition": "R_u", "R_u": "1"},
...     {"arm": "ND", "phase": "bandit", "condition": "R_u", "R_u": "0", "crowd": "yes"},
... ]
>>> table = InteractionTable.from_rows(rows)
>>> len(table), table.arm_names, table.context_columns
(2, ('SC', 'ND'), ('crowd',))
>>> table[1].rewards["R_u"], table[1].context["crowd"]
(0, 'yes')
>>> try:
...     InteractionTable.from_rows([{"arm": "SC", "phase": "bandit", "condition": "R_x"}])
... except InteractionTableError as exc:
...     print(exc)
row 1, column 'condition': must be one of R_u, R_c, R_t, uniform, got 'R_x'
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any, Final

import attrs

from ..arms import SPEECH_ARMS
from ..errors import InvalidArgumentError

__all__ = [
    "CONDITIONS",
    "CORE_COLUMNS",
    "PHASES",
    "REWARD_SIGNALS",
    "Interaction",
    "InteractionTable",
    "InteractionTableError",
    "read_interactions",
]

#: Reward signals of the field study, one column each.
REWARD_SIGNALS: Final = ("R_u", "R_c", "R_t")
#: What drove learning: one of the reward signals, or uniform sampling.
CONDITIONS: Final = (*REWARD_SIGNALS, "uniform")
#: ``cold_start`` and ``bandit`` belong to a reward condition; ``uniform`` to the uniform one.
PHASES: Final = ("cold_start", "bandit", "uniform")
#: Columns that are not context.
CORE_COLUMNS: Final = (
    "arm",
    "phase",
    "condition",
    *REWARD_SIGNALS,
    "rating",
    "timestamp",
    "propensity",
    "decision_id",
    # The ledger's export writes these too; they describe the log, not the visitor.
    "robot_id",
    "expired",
)
_REQUIRED: Final = ("arm", "phase", "condition")
_SPEECH_ORDER: Final = {arm.name: i for i, arm in enumerate(SPEECH_ARMS)}


class InteractionTableError(InvalidArgumentError):
    """A row of an interaction table is malformed; the message names the row and column."""


@attrs.frozen
class Interaction:
    """One interaction: the arm spoken, why, how it was scored, and its context.

    Parameters
    ----------
    arm : str
        The arm's name.
    phase : str
        ``"cold_start"``, ``"bandit"`` or ``"uniform"``.
    condition : str
        ``"R_u"``, ``"R_c"``, ``"R_t"`` or ``"uniform"``.
    rewards : Mapping[str, int | None]
        Every reward signal's 0/1 score, ``None`` when not scored.
    rating : int or None
        The visitor's 1-7 rating, if given.
    timestamp : float or None
        Seconds since the epoch.
    propensity : float or None
        Probability with which the logging policy chose ``arm``, in ``(0, 1]``.
    decision_id : str or None
        Unique id of the decision.
    context : Mapping[str, str | None]
        Context columns (``crowd``, ``group``, ...); ``None`` when not annotated.
    """

    arm: str
    phase: str
    condition: str
    rewards: Mapping[str, int | None]
    rating: int | None = None
    timestamp: float | None = None
    propensity: float | None = None
    decision_id: str | None = None
    context: Mapping[str, str | None] = attrs.field(factory=dict)

    def outcome(self, signal: str) -> int | None:
        """The 0/1 score under ``signal`` (``None`` when not scored)."""
        return self.rewards.get(signal)


def _text(value: object) -> str | None:
    if value is None:
        return None
    if isinstance(value, float) and math.isnan(value):
        return None
    text = str(value).strip()
    return text or None


def _fail(row: int, column: str, message: str) -> InteractionTableError:
    return InteractionTableError(f"row {row}, column {column!r}: {message}")


def _binary(value: object, row: int, column: str) -> int | None:
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if value in (0, 1):
            return int(value)
        if isinstance(value, float) and math.isnan(value):
            return None
        raise _fail(row, column, f"reward must be 0, 1 or empty, got {value!r}")
    text = _text(value)
    if text is None:
        return None
    if text in ("0", "1", "0.0", "1.0"):
        return int(float(text))
    raise _fail(row, column, f"reward must be 0, 1 or empty, got {text!r}")


def _rating(value: object, row: int) -> int | None:
    text = _text(value)
    if text is None:
        return None
    try:
        number = float(text)
    except ValueError:
        raise _fail(row, "rating", f"rating must be an integer 1-7, got {text!r}") from None
    if not number.is_integer() or not 1 <= number <= 7:
        raise _fail(row, "rating", f"rating must be an integer 1-7, got {text!r}")
    return int(number)


def _timestamp(value: object, row: int) -> float | None:
    if isinstance(value, datetime):
        return value.timestamp()
    text = _text(value)
    if text is None:
        return None
    try:
        number = float(text)
    except ValueError:
        try:
            return datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp()
        except ValueError:
            raise _fail(
                row, "timestamp", f"expected seconds since the epoch or ISO 8601, got {text!r}"
            ) from None
    if not math.isfinite(number):
        raise _fail(row, "timestamp", f"timestamp must be finite, got {text!r}")
    return number


def _propensity(value: object, row: int) -> float | None:
    text = _text(value)
    if text is None:
        return None
    try:
        number = float(text)
    except ValueError:
        raise _fail(row, "propensity", f"propensity must be a number, got {text!r}") from None
    if not math.isfinite(number) or not 0 < number <= 1:
        raise _fail(row, "propensity", f"propensity must be in (0, 1], got {text!r}")
    return number


def _parse_row(raw: Mapping[str, Any], row: int) -> Interaction:
    if not isinstance(raw, Mapping):
        raise InteractionTableError(f"row {row}: expected a mapping of columns, got {raw!r}")
    for column in _REQUIRED:
        if _text(raw.get(column)) is None:
            raise _fail(row, column, "value is missing")
    arm = _text(raw["arm"])
    phase = _text(raw["phase"])
    condition = _text(raw["condition"])
    assert arm is not None and phase is not None and condition is not None
    if phase not in PHASES:
        raise _fail(row, "phase", f"must be one of {', '.join(PHASES)}, got {phase!r}")
    if condition not in CONDITIONS:
        raise _fail(row, "condition", f"must be one of {', '.join(CONDITIONS)}, got {condition!r}")
    if (phase == "uniform") != (condition == "uniform"):
        raise _fail(
            row,
            "phase",
            f"phase {phase!r} does not fit condition {condition!r} "
            "(phase 'uniform' goes with condition 'uniform' and only with it)",
        )
    rewards = {signal: _binary(raw.get(signal), row, signal) for signal in REWARD_SIGNALS}
    context: dict[str, str | None] = {}
    for column, value in raw.items():
        if not isinstance(column, str) or column in CORE_COLUMNS:
            continue
        if not column.strip():
            raise _fail(row, column, "context columns need a name")
        context[column] = _text(value)
    return Interaction(
        arm=arm,
        phase=phase,
        condition=condition,
        rewards=rewards,
        rating=_rating(raw.get("rating"), row),
        timestamp=_timestamp(raw.get("timestamp"), row),
        propensity=_propensity(raw.get("propensity"), row),
        decision_id=_text(raw.get("decision_id")),
        context=context,
    )


def _arm_key(name: str) -> tuple[int, str]:
    return (_SPEECH_ORDER.get(name, len(_SPEECH_ORDER)), name)


class InteractionTable(Sequence[Interaction]):
    """A validated interaction table, in time order.

    Rows keep the order given, unless every row has a timestamp: then they are
    sorted by it (stably, so ties keep their order).  Build one with
    :meth:`from_rows`, :meth:`from_csv` or :func:`read_interactions`.
    """

    def __init__(self, interactions: Iterable[Interaction]) -> None:
        rows = list(interactions)
        if rows and all(row.timestamp is not None for row in rows):
            rows.sort(key=lambda row: row.timestamp)  # type: ignore[arg-type, return-value]
        self._rows: tuple[Interaction, ...] = tuple(rows)
        names = {row.arm for row in rows}
        self._arms = tuple(sorted(names, key=_arm_key))
        columns: dict[str, None] = {}
        for row in rows:
            columns.update(dict.fromkeys(row.context))
        self._context_columns = tuple(columns)

    @classmethod
    def from_rows(cls, rows: Iterable[Mapping[str, Any]]) -> InteractionTable:
        """Validate dict rows (CSV-like strings or Python values); rows count from 1."""
        parsed: list[Interaction] = []
        seen: dict[str, int] = {}
        for number, raw in enumerate(rows, start=1):
            interaction = _parse_row(raw, number)
            if interaction.decision_id is not None:
                if interaction.decision_id in seen:
                    raise _fail(
                        number,
                        "decision_id",
                        f"duplicate id {interaction.decision_id!r} "
                        f"(first on row {seen[interaction.decision_id]})",
                    )
                seen[interaction.decision_id] = number
            parsed.append(interaction)
        return cls(parsed)

    @classmethod
    def from_csv(cls, source: str | Path | io.TextIOBase) -> InteractionTable:
        """Read a CSV file (a path or an open text file); data rows count from 1."""
        if isinstance(source, (str, Path)):
            try:
                with open(source, newline="", encoding="utf-8") as handle:
                    return cls._from_csv_handle(handle)
            except UnicodeDecodeError as exc:
                raise InteractionTableError(f"{source} is not UTF-8 text: {exc}") from exc
        return cls._from_csv_handle(source)

    @classmethod
    def _from_csv_handle(cls, handle: Any) -> InteractionTable:
        short = "\x00missing cell\x00"  # DictReader's filler for cells a short row lacks
        reader = csv.DictReader(handle, restval=short)
        header = reader.fieldnames
        if header is None:
            raise InteractionTableError("the CSV file is empty: no header row")
        missing = [column for column in _REQUIRED if column not in header]
        if missing:
            raise InteractionTableError(f"the CSV header lacks the column(s) {', '.join(missing)}")
        duplicated = sorted({name for name in header if header.count(name) > 1})
        if duplicated:
            raise InteractionTableError(f"the CSV header repeats {', '.join(duplicated)}")

        def rows() -> Iterator[Mapping[str, Any]]:
            for number, raw in enumerate(reader, start=1):
                if None in raw:
                    raise InteractionTableError(
                        f"row {number}: more values than the header has columns"
                    )
                lacking = [column for column, value in raw.items() if value is short]
                if lacking:
                    raise InteractionTableError(
                        f"row {number}, column {lacking[0]!r}: the row ends early "
                        f"({len(header) - len(lacking)} of {len(header)} values)"
                    )
                yield raw

        try:
            return cls.from_rows(rows())
        except csv.Error as exc:
            raise InteractionTableError(f"malformed CSV: {exc}") from exc

    def __len__(self) -> int:
        return len(self._rows)

    def __getitem__(self, index: Any) -> Any:
        return self._rows[index]

    @property
    def arm_names(self) -> tuple[str, ...]:
        """Arm names in the table: the study's six in their order first, then the rest sorted."""
        return self._arms

    @property
    def context_columns(self) -> tuple[str, ...]:
        """Context columns, in the order they first appear."""
        return self._context_columns

    def select(
        self, *, condition: str | None = None, phase: str | Iterable[str] | None = None
    ) -> InteractionTable:
        """The rows of one condition and/or phase(s), in order."""
        if condition is not None and condition not in CONDITIONS:
            raise InvalidArgumentError(f"unknown condition {condition!r}")
        phases = {phase} if isinstance(phase, str) else None if phase is None else set(phase)
        if phases is not None and not phases <= set(PHASES):
            raise InvalidArgumentError(f"unknown phase(s) {sorted(phases - set(PHASES))}")
        return InteractionTable(
            row
            for row in self._rows
            if (condition is None or row.condition == condition)
            and (phases is None or row.phase in phases)
        )

    @property
    def conditions(self) -> tuple[str, ...]:
        """Conditions present, in the order of :data:`CONDITIONS`."""
        present = {row.condition for row in self._rows}
        return tuple(c for c in CONDITIONS if c in present)

    def scored_signals(self) -> tuple[str, ...]:
        """Reward signals scored on at least one row."""
        return tuple(s for s in REWARD_SIGNALS if any(r.rewards[s] is not None for r in self))


def read_interactions(source: str | Path) -> InteractionTable:
    """Read an interaction table from a CSV file or from a ledger store (``.db``, ``.jsonl``).

    Parameters
    ----------
    source : str or pathlib.Path
        A ``.csv`` file, or a ledger store, read with ``speechbandit.ledger.interactions``.

    Raises
    ------
    InteractionTableError
        If the file is missing, of an unknown kind, or has a bad row.
    """
    path = Path(source)
    if not path.is_file():
        raise InteractionTableError(f"no such file: {path}")
    suffix = path.suffix.lower()
    if suffix in (".db", ".sqlite", ".sqlite3", ".jsonl"):
        from ..ledger import interactions

        rows: list[dict[str, Any]] = interactions(path)
        return InteractionTable.from_rows(rows)
    if suffix in (".csv", ".txt"):
        return InteractionTable.from_csv(path)
    raise InteractionTableError(
        f"cannot read {path}: expected a .csv interaction table or a .db/.jsonl ledger store"
    )

"""The interaction table: one validated row per interaction of a deployment.

A table comes from a CSV file (the format in ``docs/interaction-table.md``),
from the ledger's SQLite or JSONL store, from several of them at once, or from
a list of dicts.  Every row is checked; the first bad value raises
:class:`InvalidDataError` naming the row number and the column.

Any signal name works: a row's ``condition`` is the signal its policy learnt
from (``"R_u"``, ``"liked"``, ...) or ``"uniform"``.  The reward columns are the
study's three (``R_u``, ``R_c``, ``R_t``) where present, every condition's own
signal, the columns between ``condition`` and ``expired`` of a ledger export,
``X_transcript`` beside a signal ``X`` (the transcript's value of an observed
signal), and any named in ``signals=``; every other column is context.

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
>>> liked = InteractionTable.from_rows(
...     [{"arm": "SC", "phase": "bandit", "condition": "liked", "liked": 1, "crowd": "no"}])
>>> liked.signals, liked.conditions, liked.context_columns
(('liked',), ('liked',), ('crowd',))
>>> try:
...     InteractionTable.from_rows([{"arm": "SC", "phase": "bandit", "condition": "R_u",
...                                  "R_u": "2"}])
... except InvalidDataError as exc:
...     print(exc)
row 1, column 'R_u': reward must be a number in [0, 1] or empty, got '2'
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
from ..checks import check_text
from ..errors import InvalidArgumentError, InvalidDataError, _renamed

__all__ = [
    "CONDITIONS",
    "CORE_COLUMNS",
    "PHASES",
    "REWARD_SIGNALS",
    "Interaction",
    "InteractionTable",
    "describe_policy",
    "find_signals",
    "read_interactions",
    "store_policies",
]

#: Reward signals of the field study, one column each (any other name works too).
REWARD_SIGNALS: Final = ("R_u", "R_c", "R_t")
#: The field study's conditions: one of its reward signals, or uniform sampling.
CONDITIONS: Final = (*REWARD_SIGNALS, "uniform")
#: ``cold_start`` and ``bandit`` belong to a reward condition; ``uniform`` to the uniform one.
PHASES: Final = ("cold_start", "bandit", "uniform")
#: Columns that are neither context nor a reward signal.
CORE_COLUMNS: Final = (
    "arm",
    "phase",
    "condition",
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
        The signal the policy learnt from (``"R_u"``, ``"liked"``, ...) or ``"uniform"``.
    rewards : Mapping[str, float | None]
        Every reward signal's score in [0, 1] (0/1 for a binary signal, a fraction for a
        graded or composite one), ``None`` when not scored.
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
    rewards: Mapping[str, float | None]
    rating: int | None = None
    timestamp: float | None = None
    propensity: float | None = None
    decision_id: str | None = None
    context: Mapping[str, str | None] = attrs.field(factory=dict)

    def outcome(self, signal: str) -> float | None:
        """The score in [0, 1] under ``signal`` (``None`` when not scored)."""
        return self.rewards.get(signal)


def _text(value: object) -> str | None:
    if value is None:
        return None
    if isinstance(value, float) and math.isnan(value):
        return None
    text = str(value).strip()
    return text or None


def _fail(row: int, column: str, message: str) -> InvalidDataError:
    return InvalidDataError(f"row {row}, column {column!r}: {message}")


def _reward(value: object, row: int, column: str) -> float | None:
    """A reward in [0, 1] (0 and 1 kept as ints: a binary signal reads as it was written)."""
    if isinstance(value, bool):
        return int(value)
    text = None if isinstance(value, (int, float)) else _text(value)
    if text is None and not isinstance(value, (int, float)):
        return None
    try:
        number = float(value if text is None else text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        message = f"reward must be a number in [0, 1] or empty, got {text!r}"
        raise _fail(row, column, message) from None
    if math.isnan(number):
        return None
    if not 0.0 <= number <= 1.0:
        shown = value if text is None else text
        raise _fail(row, column, f"reward must be a number in [0, 1] or empty, got {shown!r}")
    return int(number) if number in (0.0, 1.0) else number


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


def _parse_row(raw: Mapping[str, Any], row: int, signals: Sequence[str]) -> Interaction:
    if not isinstance(raw, Mapping):
        raise InvalidDataError(f"row {row}: expected a mapping of columns, got {raw!r}")
    for column in _REQUIRED:
        if _text(raw.get(column)) is None:
            raise _fail(row, column, "value is missing")
    arm = _text(raw["arm"])
    phase = _text(raw["phase"])
    condition = _text(raw["condition"])
    assert arm is not None and phase is not None and condition is not None
    if phase not in PHASES:
        raise _fail(row, "phase", f"must be one of {', '.join(PHASES)}, got {phase!r}")
    if condition in CORE_COLUMNS:
        raise _fail(row, "condition", f"{condition!r} is a column of the table, not a signal")
    if (phase == "uniform") != (condition == "uniform"):
        raise _fail(
            row,
            "phase",
            f"phase {phase!r} does not fit condition {condition!r} "
            "(phase 'uniform' goes with condition 'uniform' and only with it)",
        )
    rewards = {signal: _reward(raw.get(signal), row, signal) for signal in signals}
    context: dict[str, str | None] = {}
    for column, value in raw.items():
        if not isinstance(column, str) or column in CORE_COLUMNS or column in rewards:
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


def _signal_order(name: str) -> tuple[int, int]:
    return (REWARD_SIGNALS.index(name) if name in REWARD_SIGNALS else len(REWARD_SIGNALS), 0)


def _ledger_signals(columns: Sequence[str]) -> list[str]:
    """The reward columns of a ledger export: those between ``condition`` and ``expired``."""
    if "condition" in columns and "expired" in columns:
        start, end = columns.index("condition"), columns.index("expired")
        if start < end:
            return [c for c in columns[start + 1 : end] if c not in CORE_COLUMNS]
    return []


def find_signals(
    rows: Sequence[Mapping[str, Any]], signals: Iterable[str] | None = None
) -> tuple[str, ...]:
    """The reward columns of ``rows``: the study's three present, every condition's signal,
    a ledger export's reward columns, and ``signals``; the study's first, then by appearance."""
    if isinstance(signals, (str, bytes)):
        raise InvalidArgumentError(f"'signals' must be a list of names, got {signals!r}")
    found: dict[str, None] = {}
    columns: dict[str, None] = {}
    for raw in rows:
        if isinstance(raw, Mapping):
            columns.update(dict.fromkeys(c for c in raw if isinstance(c, str)))
    for name in REWARD_SIGNALS:
        if name in columns:
            found[name] = None
    found.update(dict.fromkeys(_ledger_signals(list(columns))))
    for raw in rows:
        if isinstance(raw, Mapping):
            condition = _text(raw.get("condition"))
            if condition is not None and condition != "uniform" and condition not in CORE_COLUMNS:
                found[condition] = None
    for name in list(found):  # the transcript's value recorded beside an observed signal
        if f"{name}_transcript" in columns:
            found[f"{name}_transcript"] = None
    for name in signals or ():
        check_text("signals", name)
        if name in CORE_COLUMNS or name == "uniform":
            raise InvalidDataError(f"{name!r} cannot name a reward signal")
        found[name] = None
    return tuple(sorted(found, key=_signal_order))


def _arm_key(name: str) -> tuple[int, str]:
    return (_SPEECH_ORDER.get(name, len(_SPEECH_ORDER)), name)


class InteractionTable(Sequence[Interaction]):
    """A validated interaction table, in time order.

    Rows keep the order given, unless every row has a timestamp: then they are
    sorted by it (stably, so ties keep their order).  Build one with
    :meth:`from_rows`, :meth:`from_csv` or :func:`read_interactions`.
    """

    def __init__(
        self,
        interactions: Iterable[Interaction],
        *,
        signals: Sequence[str] | None = None,
        policies: Mapping[str, str] | None = None,
    ) -> None:
        rows = list(interactions)
        if rows and all(row.timestamp is not None for row in rows):
            rows.sort(key=lambda row: row.timestamp)  # type: ignore[arg-type, return-value]
        if signals is None:
            seen: dict[str, None] = {}
            for row in rows:
                seen.update(dict.fromkeys(row.rewards))
            signals = sorted(seen, key=_signal_order)
        self._signals: tuple[str, ...] = tuple(signals)
        # Every row answers for every signal of the table (None: not scored).
        rows = [
            row
            if set(row.rewards) == set(self._signals)
            else attrs.evolve(row, rewards={s: row.rewards.get(s) for s in self._signals})
            for row in rows
        ]
        self._rows: tuple[Interaction, ...] = tuple(rows)
        self._policies: dict[str, str] = dict(policies or {})
        names = {row.arm for row in rows}
        self._arms = tuple(sorted(names, key=_arm_key))
        columns: dict[str, None] = {}
        for row in rows:
            columns.update(dict.fromkeys(row.context))
        self._context_columns = tuple(columns)

    @classmethod
    def from_rows(
        cls, rows: Iterable[Mapping[str, Any]], *, signals: Iterable[str] | None = None
    ) -> InteractionTable:
        """Validate dict rows (CSV-like strings or Python values); rows count from 1.

        ``signals`` names reward columns beyond those found (see the module docstring).
        """
        raws = list(rows)
        names = find_signals(raws, signals)
        parsed: list[Interaction] = []
        seen: dict[str, int] = {}
        for number, raw in enumerate(raws, start=1):
            interaction = _parse_row(raw, number, names)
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
        return cls(parsed, signals=names)

    @classmethod
    def concat(cls, tables: Iterable[InteractionTable]) -> InteractionTable:
        """One table of several (several ledgers, one per condition, say); ids stay unique."""
        parts = list(tables)
        if not parts:
            raise InvalidArgumentError("need at least one interaction table")
        signals: dict[str, None] = {}
        policies: dict[str, str] = {}
        seen: dict[str, int] = {}
        for index, part in enumerate(parts, start=1):
            if not isinstance(part, InteractionTable):
                raise InvalidArgumentError(f"table {index} is not an InteractionTable: {part!r}")
            signals.update(dict.fromkeys(part.signals))
            for condition, text in part.policies.items():
                known = policies.get(condition)
                policies[condition] = text if known in (None, text) else f"{known}; {text}"
            for row in part:
                if row.decision_id is None:
                    continue
                if row.decision_id in seen and seen[row.decision_id] != index:
                    raise InvalidDataError(
                        f"decision_id {row.decision_id!r} is in table {seen[row.decision_id]} "
                        f"and in table {index}: the same log given twice?"
                    )
                seen[row.decision_id] = index
        return cls(
            (row for part in parts for row in part),
            signals=sorted(signals, key=_signal_order),
            policies=policies,
        )

    @classmethod
    def from_csv(
        cls, source: str | Path | io.TextIOBase, *, signals: Iterable[str] | None = None
    ) -> InteractionTable:
        """Read a CSV file (a path or an open text file); data rows count from 1."""
        if isinstance(source, (str, Path)):
            try:
                with open(source, newline="", encoding="utf-8") as handle:
                    return cls._from_csv_handle(handle, signals)
            except UnicodeDecodeError as exc:
                raise InvalidDataError(f"{source} is not UTF-8 text: {exc}") from exc
        return cls._from_csv_handle(source, signals)

    @classmethod
    def _from_csv_handle(cls, handle: Any, signals: Iterable[str] | None) -> InteractionTable:
        short = "\x00missing cell\x00"  # DictReader's filler for cells a short row lacks
        reader = csv.DictReader(handle, restval=short)
        header = reader.fieldnames
        if header is None:
            raise InvalidDataError("the CSV file is empty: no header row")
        missing = [column for column in _REQUIRED if column not in header]
        if missing:
            raise InvalidDataError(f"the CSV header lacks the column(s) {', '.join(missing)}")
        duplicated = sorted({name for name in header if header.count(name) > 1})
        if duplicated:
            raise InvalidDataError(f"the CSV header repeats {', '.join(duplicated)}")

        def rows() -> Iterator[Mapping[str, Any]]:
            for number, raw in enumerate(reader, start=1):
                if None in raw:
                    raise InvalidDataError(f"row {number}: more values than the header has columns")
                lacking = [column for column, value in raw.items() if value is short]
                if lacking:
                    raise InvalidDataError(
                        f"row {number}, column {lacking[0]!r}: the row ends early "
                        f"({len(header) - len(lacking)} of {len(header)} values)"
                    )
                yield raw

        try:
            return cls.from_rows(rows(), signals=signals)
        except csv.Error as exc:
            raise InvalidDataError(f"malformed CSV: {exc}") from exc

    def __len__(self) -> int:
        return len(self._rows)

    def __getitem__(self, index: Any) -> Any:
        return self._rows[index]

    @property
    def arm_names(self) -> tuple[str, ...]:
        """Arm names in the table: the study's six in their order first, then the rest sorted."""
        return self._arms

    @property
    def policies(self) -> dict[str, str]:
        """Condition -> the policy that chose its arms, in words, where the log records it.

        Read from a ledger store (``"Thompson sampling, forgetting 0.9, after 5 cold-start
        pulls per arm"``); a CSV records none, so the figures then name only the condition.
        """
        return dict(self._policies)

    def with_policies(self, policies: Mapping[str, str]) -> InteractionTable:
        """The same rows, with these policy descriptions (per condition) added."""
        return InteractionTable(
            self._rows, signals=self._signals, policies={**self._policies, **policies}
        )

    @property
    def signals(self) -> tuple[str, ...]:
        """The reward signals (columns) of the table: the study's first, then the others."""
        return self._signals

    @property
    def context_columns(self) -> tuple[str, ...]:
        """Context columns, in the order they first appear."""
        return self._context_columns

    def select(
        self, *, condition: str | None = None, phase: str | Iterable[str] | None = None
    ) -> InteractionTable:
        """The rows of one condition and/or phase(s), in order (none for an absent condition)."""
        if condition is not None:
            check_text("condition", condition)
        phases = {phase} if isinstance(phase, str) else None if phase is None else set(phase)
        if phases is not None and not phases <= set(PHASES):
            raise InvalidArgumentError(f"unknown phase(s) {sorted(phases - set(PHASES))}")
        return InteractionTable(
            (
                row
                for row in self._rows
                if (condition is None or row.condition == condition)
                and (phases is None or row.phase in phases)
            ),
            signals=self._signals,
            policies=self._policies,
        )

    @property
    def conditions(self) -> tuple[str, ...]:
        """Conditions present: the learnt ones in the order of :attr:`signals`, then uniform."""
        present = {row.condition for row in self._rows}
        learnt = [c for c in self._signals if c in present]
        return tuple(learnt + (["uniform"] if "uniform" in present else []))

    @property
    def learnt_conditions(self) -> tuple[str, ...]:
        """The conditions in which a policy learnt from a signal (every one but uniform)."""
        return tuple(c for c in self.conditions if c != "uniform")

    def scored_signals(self) -> tuple[str, ...]:
        """Reward signals scored on at least one row."""
        return tuple(s for s in self._signals if any(r.rewards[s] is not None for r in self))

    def is_binary(self, signal: str) -> bool:
        """Whether every score of ``signal`` is 0 or 1 (a graded or composite one is not)."""
        self.check_signal(signal)
        return all(r.rewards[signal] in (None, 0, 1) for r in self._rows)

    def check_signal(self, signal: str) -> str:
        """``signal`` if it is a reward column of the table, else an error listing them."""
        check_text("signal", signal)
        if signal not in self._signals:
            listed = ", ".join(self._signals) or "none"
            raise InvalidArgumentError(
                f"unknown reward signal {signal!r}; the table's signals are {listed}"
            )
        return signal


def describe_policy(name: str, config: Mapping[str, Any]) -> str:
    """A stored policy (its kind, or the class name older stores hold, and ``config()``) in words.

    Examples
    --------
    >>> describe_policy("cold-start", {"pulls_per_arm": 5, "policy": "thompson",
    ...                                "policy_config": {"forgetting": 0.9}})
    'Thompson sampling, forgetting 0.9, after 5 cold-start pulls per arm'
    >>> describe_policy("ThompsonSampling", {"forgetting": 1.0})
    'Thompson sampling, no forgetting'
    """
    name = _kind(name)
    if name in ("cold-start", "fleet") and isinstance(config.get("policy_config"), Mapping):
        inner = describe_policy(str(config.get("policy")), config["policy_config"])
        if name == "fleet":
            return f"{inner}, shared by a fleet"
        inner = describe_policy(str(config.get("policy")), config["policy_config"])
        pulls = config.get("pulls_per_arm")
        return f"{inner}, after {pulls} cold-start pull{'s' if pulls != 1 else ''} per arm"
    words = {
        "thompson": "Thompson sampling",
        "uniform": "uniform sampling",
        "ucb1": "UCB1",
        "klucb": "KL-UCB",
        "logistic-thompson": "logistic Thompson sampling",
        "stratified-thompson": "stratified Thompson sampling",
        "linucb": "LinUCB",
    }.get(name, name)
    forgetting = config.get("forgetting")
    if isinstance(forgetting, (int, float)) and not isinstance(forgetting, bool):
        words += ", no forgetting" if forgetting == 1 else f", forgetting {forgetting:g}"
    return words


def _kind(name: str) -> str:
    """A stored policy name as its kind (stores of the first release hold class names)."""
    from ..policies import LEGACY_KINDS

    return LEGACY_KINDS.get(name, name)


def store_policies(path: str | Path) -> dict[str, str]:
    """Condition -> the policies (in words) whose decisions a ledger store holds."""
    from ..ledger.store import open_store

    found: dict[str, dict[str, None]] = {}
    store = open_store(Path(path), readonly=True)
    try:
        for _, event in store.events():
            if event.get("type") != "decision":
                continue
            policy = str(event.get("policy"))
            condition = "uniform" if _kind(policy) == "uniform" else str(event.get("learn_from"))
            config = event.get("policy_config")
            text = describe_policy(policy, config if isinstance(config, Mapping) else {})
            found.setdefault(condition, {})[text] = None
    finally:
        store.close()
    return {condition: "; ".join(texts) for condition, texts in found.items()}


def _store_suffixes() -> tuple[str, ...]:
    from ..ledger import STORE_SUFFIXES  # the one list of the ledger's store suffixes

    return tuple(STORE_SUFFIXES)


def read_interactions(
    source: str | Path | Sequence[str | Path], *, signals: Iterable[str] | None = None
) -> InteractionTable:
    """Read an interaction table from CSV files or ledger stores (``.db``, ``.jsonl``).

    Parameters
    ----------
    source : str, pathlib.Path, or a sequence of them
        A ``.csv`` file or a ledger store (read with ``speechbandit.ledger.interactions``);
        several (one ledger per condition, say) are read into one table.
    signals : Iterable[str], optional
        Reward columns beyond those found (see the module docstring).

    Raises
    ------
    InvalidDataError
        If a file is missing, of an unknown kind, or has a bad row (the message names
        the file when several are read).
    """
    if not isinstance(source, (str, Path)):
        paths = list(source)
        if not paths:
            raise InvalidDataError("no input: give at least one CSV file or ledger store")
        if len(paths) == 1:
            return read_interactions(paths[0], signals=signals)
        wanted = list(signals or ())
        tables = []
        for path in paths:
            try:
                tables.append(read_interactions(path, signals=wanted))
            except InvalidDataError as exc:
                message = str(exc)
                if str(path) not in message:
                    message = f"{path}: {message}"
                raise InvalidDataError(message) from exc
        return InteractionTable.concat(tables)
    path = Path(source)
    if not path.is_file():
        raise InvalidDataError(f"no such file: {path}")
    suffix = path.suffix.lower()
    suffixes = _store_suffixes()
    if suffix in suffixes:
        from ..ledger import interactions

        rows: list[dict[str, Any]] = interactions(path)
        table = InteractionTable.from_rows(rows, signals=signals)
        return table.with_policies(store_policies(path))
    if suffix in (".csv", ".txt"):
        return InteractionTable.from_csv(path, signals=signals)
    raise InvalidDataError(
        f"cannot read {path}: expected a .csv interaction table or a ledger store "
        f"({', '.join(suffixes)})"
    )


__getattr__ = _renamed(__name__, "InteractionTableError")

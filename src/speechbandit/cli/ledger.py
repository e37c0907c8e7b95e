"""``speechbandit ledger show PATH``: a store's decisions, pending ones and posteriors.

``speechbandit ledger export STORE --format csv|parquet``: every decision (arm,
context, propensity, rewards) as a file for a spreadsheet or a data frame.

``speechbandit ledger upgrade OLD NEW``: an older store (speechbandit 0.1, or
ledger format 1 of 0.2) copied into a new store of today's format; OLD is left
untouched.

``speechbandit ledger verify PATH``: every record's checksum, sequence number
and hash-chain link, every event's fields, and the whole log's consistency.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings
from collections.abc import Sequence
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

from ._args import whole_number

if TYPE_CHECKING:
    from ..ledger import Learner

__all__ = ["HELP", "export", "register", "show", "upgrade_message", "verify"]

HELP = "inspect a decision ledger"


def register(subparsers: Any) -> None:
    """Add ``ledger`` (with ``show``) to the ``speechbandit`` command."""
    parser = subparsers.add_parser("ledger", help=HELP)
    commands = parser.add_subparsers(title="ledger commands", metavar="COMMAND", required=True)
    show_parser = commands.add_parser(
        "show", help="decisions so far, pending ones and the posterior of every arm"
    )
    show_parser.add_argument(
        "path", metavar="PATH", help="the store (*.db or *.jsonl), opened read-only"
    )
    show_parser.add_argument(
        "--pending",
        type=whole_number,
        default=20,
        metavar="N",
        help="list at most N pending decisions",
    )
    show_parser.add_argument(
        "--context",
        action="append",
        default=None,
        metavar="KEY=VALUE",
        help="a contextual policy's predictions in this context (repeat for each variable; "
        "default: the visitor mix so far)",
    )
    show_parser.set_defaults(handler=_show_command)
    upgrade_parser = commands.add_parser(
        "upgrade",
        help="copy an older store (0.1, or format 1) into a new store of today's format",
        description="Read every event of the older store OLD, checked, and write "
        "them to the new store NEW (*.db or *.jsonl; it must not exist). OLD is not changed.",
    )
    upgrade_parser.add_argument(
        "old", metavar="OLD", help="the older store (speechbandit 0.1 or ledger format 1)"
    )
    upgrade_parser.add_argument("new", metavar="NEW", help="the store to write (must not exist)")
    upgrade_parser.set_defaults(handler=_upgrade_command)
    export_parser = commands.add_parser(
        "export",
        help="every decision with its arm, context, propensity and rewards, as CSV or Parquet",
        description="Write the interaction table (docs/interaction-table.md: one row per "
        "decision, its arm, phase, condition, every reward signal, expiry, propensity and "
        "context keys) of STORE, opened read-only. Parquet needs the extra 'sweep' (pyarrow).",
    )
    export_parser.add_argument("path", metavar="STORE", help="the store (*.db or *.jsonl)")
    export_parser.add_argument(
        "--format", choices=("csv", "parquet"), default="csv", help="the file format"
    )
    export_parser.add_argument(
        "--out",
        metavar="FILE",
        help="the file to write (it must not exist; default: STORE with the format's suffix)",
    )
    export_parser.set_defaults(handler=_export_command)
    verify_parser = commands.add_parser(
        "verify",
        help="walk the whole hash chain and check every record",
        description="Check every record of the store PATH (opened read-only): its checksum, "
        "sequence number and hash-chain link, its fields, and the log as a whole (the policy "
        "rebuilt from its latest checkpoint must equal a replay of every reward). Exits 1 "
        "naming the first damaged record. Opening a store checks only the records after its "
        "latest checkpoint and the log's continuity; this checks everything.",
    )
    verify_parser.add_argument("path", metavar="PATH", help="the store (*.db or *.jsonl)")
    verify_parser.set_defaults(handler=_verify_command)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    widths = [max(len(str(cell)) for cell in column) for column in zip(header, *rows, strict=True)]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(header, widths, strict=True)).rstrip()]
    lines.append("  ".join("-" * w for w in widths))
    lines += [
        "  ".join(str(c).ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
        for row in rows
    ]
    return lines


def show(
    learner: Learner,
    *,
    pending: int = 20,
    now: float | None = None,
    context: dict[str, Any] | None = None,
) -> str:
    """The ``ledger show`` report of an open learner, as text.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "show.db"
    >>> with Learner.open(path, ThompsonSampling(SPEECH_ARMS[:2], seed=1), clock=lambda: 0.0) as l:
    ...     _ = l.reward(l.decide().id, 1.0)
    ...     _ = l.decide()
    ...     print(show(l, now=60.0).split("pending (")[1])  # doctest: +ELLIPSIS
    1, oldest first):
    id                          time                       arm  age
    --------------------------  -------------------------  ---  ---
    0000000000000000...  1970-01-01T00:00:00+00:00  SC   60s
    <BLANKLINE>
    posterior
    arm  alpha  beta  mean   95% interval
    ---  -----  ----  -----  --------------
    SC   1      1     0.500  [0.025, 0.975]
    SD   2      1     0.667  [0.158, 0.987]
    """
    current = time.time() if now is None else now
    policy = learner.policy
    ids = learner.decision_ids()
    pending_ids = learner.pending_ids()
    lines = [
        f"store        {learner.path}",
        f"policy       {policy.name} ({len(policy.arms)} arms: "
        + ", ".join(arm.name for arm in policy.arms)
        + ")",
        f"learns from  {learner.learn_from}"
        + (
            f", reward timeout {learner.reward_timeout:g}s ({learner.timeout_outcome})"
            if learner.reward_timeout is not None
            else ""
        ),
        f"decisions    {len(ids)} ({len(ids) - len(pending_ids) - len(learner.expired_ids())} "
        f"rewarded, {len(pending_ids)} pending, {len(learner.expired_ids())} expired)",
        f"signals      {', '.join(learner.signals) or 'none yet'}",
        "",
        f"pending ({len(pending_ids)}, oldest first):",
    ]
    rows = []
    for did in pending_ids[:pending]:
        decision = learner.decision(did)
        age = current - decision.timestamp.timestamp()
        rows.append([did, decision.timestamp.isoformat(), decision.arm.name, f"{age:.0f}s"])
    lines += _table(["id", "time", "arm", "age"], rows)
    if len(pending_ids) > pending:
        lines.append(f"... and {len(pending_ids) - pending} more")
    posteriors = learner.posteriors()
    predicted = _predicted(learner, context)
    if posteriors:
        lines += ["", "posterior" + (" (every visitor)" if predicted else "")]
        rows = []
        for name, beta in posteriors.items():
            low, high = beta.interval(0.95)
            rows.append(
                [
                    name,
                    f"{beta.alpha:g}",
                    f"{beta.beta:g}",
                    f"{beta.mean:.3f}",
                    f"[{low:.3f}, {high:.3f}]",
                ]
            )
        lines += _table(["arm", "alpha", "beta", "mean", "95% interval"], rows)
    if predicted:
        lines += ["", *predicted]
    elif not posteriors:
        lines += ["", "posterior", f"{policy.name} keeps no posterior"]
    return "\n".join(lines)


def _predicted(learner: Learner, context: dict[str, Any] | None) -> list[str]:
    """A contextual policy's per-arm predicted success (or why there is none)."""
    from .._predictions import predictions
    from ..errors import InvalidArgumentError

    policy = learner.policy
    found = predictions(policy, context)
    if found is None:
        if context:
            raise InvalidArgumentError(
                f"--context: {policy.name} is not contextual (its posteriors hold for everyone)"
            )
        return []
    where = (
        ", ".join(f"{k}={v}" for k, v in found.context.items())
        if found.context
        else "the visitor mix so far"
    )
    lines = [f"predicted success for {where} ({policy.name})"]
    rows = [
        [name, f"{p.probability:.2f}", f"[{p.low:.2f}, {p.high:.2f}]"]
        for name, p in found.arms.items()
    ]
    lines += _table(["arm", "predicted", f"{found.level:.0%} interval"], rows)
    lines.append(f"({found.method})")
    return lines


def _context_pairs(pairs: Sequence[str] | None) -> dict[str, Any] | None:
    from ..errors import InvalidArgumentError

    if not pairs:
        return None
    context: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise InvalidArgumentError(f"--context takes KEY=VALUE, got {pair!r}")
        try:
            number: Any = float(value)
        except ValueError:
            number = None
        context[key.strip()] = value if number is None or not math.isfinite(number) else number
    return context


def _show_command(args: argparse.Namespace) -> int:
    from ..ledger import Learner, TornRecordWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TornRecordWarning)
        with Learner.open(args.path, readonly=True) as learner:
            text = show(learner, pending=max(args.pending, 0), context=_context_pairs(args.context))
    for warning in caught:
        print(f"warning: {warning.message}")
    print(text)
    print(f"\n(read {datetime.now(UTC).isoformat(timespec='seconds')})")
    return 0


def upgrade_message(old: str, new: str, events: int, release: str = "speechbandit 0.1") -> str:
    """What ``ledger upgrade`` prints after copying ``events`` events.

    Examples
    --------
    >>> print(upgrade_message("a.db", "a.v2.db", 12))
    upgraded a.db (speechbandit 0.1) to a.v2.db: 12 events; a.db is unchanged
    """
    return f"upgraded {old} ({release}) to {new}: {events} events; {old} is unchanged"


def _upgrade_command(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..ledger import TornRecordWarning, upgrade_store
    from ..ledger.legacy import release_of

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TornRecordWarning)
        release = release_of(Path(args.old))
        events = upgrade_store(args.old, args.new)
    for warning in caught:
        print(f"warning: {warning.message}")
    print(upgrade_message(args.old, args.new, events, release))
    return 0


def verify(path: str) -> str:
    """Check every record of the store at ``path``; what ``ledger verify`` prints.

    Raises CorruptStoreError naming the first record that fails.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "verify.jsonl"
    >>> with Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=1)) as learner:
    ...     _ = learner.reward(learner.decide().id, 1.0)
    >>> print(verify(str(path)).replace("; ", ";\\n"))  # doctest: +ELLIPSIS
    /.../verify.jsonl: 3 records, chain intact (head ...);
    1 decisions, 0 pending;
    the policy rebuilt from its checkpoint equals a replay of every reward
    """
    from ..ledger import CorruptStoreError, Learner, open_store, replay

    store = open_store(path, readonly=True)
    try:
        if store.is_new:
            raise CorruptStoreError(f"{path}: the store holds no ledger")
        count, head = store.verify()
    finally:
        store.close()
    with Learner.open(path, readonly=True) as learner:
        rebuilt = learner.posteriors()
        decisions, pending = len(learner), len(learner.pending_ids())
    if replay(path).posteriors() != rebuilt:  # type: ignore[attr-defined]
        raise CorruptStoreError(
            f"{path}: the policy rebuilt from its checkpoint differs from a replay of every reward"
        )
    return (
        f"{path}: {count} records, chain intact (head {head.hex()}); {decisions} decisions, "
        f"{pending} pending; the policy rebuilt from its checkpoint equals a replay of every reward"
    )


def _verify_command(args: argparse.Namespace) -> int:
    from ..ledger import TornRecordWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TornRecordWarning)
        text = verify(args.path)
    for warning in caught:
        print(f"warning: {warning.message}")
    print(text)
    return 0


def _parquet_column(values: list[Any]) -> list[Any]:
    """One type per column: numbers as floats (ints kept if all are), anything mixed as text."""
    present = [v for v in values if v is not None]
    kinds = {type(v) for v in present}
    if kinds <= {int} or kinds <= {float} or kinds <= {str} or kinds <= {bool}:
        return values
    if kinds <= {int, float}:
        return [None if v is None else float(v) for v in values]
    return [None if v is None else _text(v) for v in values]


def _text(value: Any) -> str:
    import json

    if isinstance(value, str):
        return value
    return json.dumps(value, separators=(",", ":"), sort_keys=True)


def export(store: str, out: str, *, format: str = "csv") -> int:
    """Write the interaction table of ``store`` to ``out`` (``csv`` or ``parquet``); the rows.

    ``out`` must not exist (nothing is overwritten). Parquet needs pyarrow
    (the extra ``sweep``); a missing one is a :class:`~speechbandit.errors.MissingExtraError`
    and writes nothing.

    Examples
    --------
    >>> import csv, tempfile, pathlib
    >>> from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> with Learner.open(folder / "mall.db", ThompsonSampling(SPEECH_ARMS, seed=2)) as l:
    ...     _ = l.reward(l.decide({"crowd": "yes"}).id, 1.0)
    >>> export(str(folder / "mall.db"), str(folder / "mall.csv"))
    1
    >>> row = next(csv.DictReader((folder / "mall.csv").read_text().splitlines()))
    >>> row["arm"], row["crowd"], row["R_u"], row["propensity"] != ""
    ('SD', 'yes', '1.0', True)
    """
    from pathlib import Path

    from .._extras import require
    from ..errors import InvalidArgumentError
    from ..ledger.export import interactions, write_csv

    if format not in ("csv", "parquet"):
        raise InvalidArgumentError(f"format must be csv or parquet, got {format!r}")
    target = Path(out)
    if target.exists():
        raise InvalidArgumentError(f"{target} exists; give another --out (nothing is overwritten)")
    pyarrow = require("pyarrow", "sweep") if format == "parquet" else None
    rows = interactions(store)
    if pyarrow is None:
        return write_csv(rows, target)
    parquet = require("pyarrow.parquet", "sweep")
    columns = list(rows[0]) if rows else ["timestamp", "decision_id", "arm", "propensity"]
    table = pyarrow.table(
        {name: _parquet_column([row.get(name) for row in rows]) for name in columns}
    )
    parquet.write_table(table, target)
    return len(rows)


def _export_command(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..ledger import TornRecordWarning

    out = args.out or str(Path(args.path).with_suffix("." + args.format))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TornRecordWarning)
        rows = export(args.path, out, format=args.format)
    for warning in caught:
        print(f"warning: {warning.message}")
    print(f"exported {rows} decision{'s' if rows != 1 else ''} of {args.path} to {out}")
    return 0

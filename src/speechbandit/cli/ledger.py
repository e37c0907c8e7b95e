"""``speechbandit ledger show PATH``: a store's decisions, pending ones and posteriors.

``speechbandit ledger upgrade OLD NEW``: a first-release (0.1) store copied
into a new store of today's format; OLD is left untouched.
"""

from __future__ import annotations

import argparse
import time
import warnings
from collections.abc import Sequence
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

from ._args import whole_number

if TYPE_CHECKING:
    from ..ledger import Learner

__all__ = ["HELP", "register", "show", "upgrade_message"]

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
    show_parser.set_defaults(handler=_show_command)
    upgrade_parser = commands.add_parser(
        "upgrade",
        help="copy a speechbandit 0.1 store into a new store of today's format",
        description="Read every event of the first-release store OLD, checked, and write "
        "them to the new store NEW (*.db or *.jsonl; it must not exist). OLD is not changed.",
    )
    upgrade_parser.add_argument("old", metavar="OLD", help="the first-release store")
    upgrade_parser.add_argument("new", metavar="NEW", help="the store to write (must not exist)")
    upgrade_parser.set_defaults(handler=_upgrade_command)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    widths = [max(len(str(cell)) for cell in column) for column in zip(header, *rows, strict=True)]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(header, widths, strict=True)).rstrip()]
    lines.append("  ".join("-" * w for w in widths))
    lines += [
        "  ".join(str(c).ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
        for row in rows
    ]
    return lines


def show(learner: Learner, *, pending: int = 20, now: float | None = None) -> str:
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
    lines += ["", "posterior"]
    posteriors = learner.posteriors()
    if posteriors:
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
    else:
        lines.append(f"{policy.name} keeps no posterior")
    return "\n".join(lines)


def _show_command(args: argparse.Namespace) -> int:
    from ..ledger import Learner, TornRecordWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TornRecordWarning)
        with Learner.open(args.path, readonly=True) as learner:
            text = show(learner, pending=max(args.pending, 0))
    for warning in caught:
        print(f"warning: {warning.message}")
    print(text)
    print(f"\n(read {datetime.now(UTC).isoformat(timespec='seconds')})")
    return 0


def upgrade_message(old: str, new: str, events: int) -> str:
    """What ``ledger upgrade`` prints after copying ``events`` events.

    Examples
    --------
    >>> print(upgrade_message("a.db", "a.v2.db", 12))
    upgraded a.db (speechbandit 0.1) to a.v2.db: 12 events; a.db is unchanged
    """
    return f"upgraded {old} (speechbandit 0.1) to {new}: {events} events; {old} is unchanged"


def _upgrade_command(args: argparse.Namespace) -> int:
    from ..ledger import TornRecordWarning, upgrade_store

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TornRecordWarning)
        events = upgrade_store(args.old, args.new)
    for warning in caught:
        print(f"warning: {warning.message}")
    print(upgrade_message(args.old, args.new, events))
    return 0

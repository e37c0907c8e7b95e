"""``speechbandit simulate``: replay the field study many times and report what a policy learns.

Examples
--------
>>> import contextlib, io, json
>>> from speechbandit.cli import main
>>> out = io.StringIO()
>>> with contextlib.redirect_stdout(out):
...     status = main(["simulate", "--replications", "50", "--seed", "1", "--json"])
>>> status, json.loads(out.getvalue())["best_arm"]
(0, 'FC')
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, TextIO

from ..errors import InvalidArgumentError, MissingExtraError
from ._args import DeprecatedAlias, plural, whole_number

__all__ = ["HELP", "ProgressBar", "register"]

HELP = "simulate the field study (or a policy in it) many times"


class ProgressBar:
    """A one-line progress bar on a terminal, shown once a run has taken a second.

    Nothing is written unless ``stream`` is a terminal; :meth:`close` clears the line.

    Examples
    --------
    >>> import io
    >>> bar = ProgressBar(io.StringIO())  # not a terminal: stays silent
    >>> bar(0.5)
    >>> bar.close()
    """

    def __init__(self, stream: TextIO, *, delay: float = 1.0, width: int = 30) -> None:
        self._stream = stream
        self._enabled = bool(getattr(stream, "isatty", lambda: False)())
        self._delay = delay
        self._width = width
        self._start = time.monotonic()
        self._shown = False
        self._last = -1

    def __call__(self, fraction: float) -> None:
        """Show ``fraction`` (0 to 1) done."""
        if not self._enabled or time.monotonic() - self._start < self._delay:
            return
        fraction = min(max(float(fraction), 0.0), 1.0)
        filled = int(round(fraction * self._width))
        percent = int(fraction * 100)
        if percent == self._last:
            return
        self._last = percent
        bar = "#" * filled + "-" * (self._width - filled)
        self._stream.write(f"\rsimulating [{bar}] {percent:3d}%")
        self._stream.flush()
        self._shown = True

    def close(self) -> None:
        """Erase the bar, if it was shown."""
        if self._shown:
            self._stream.write("\r" + " " * (self._width + 20) + "\r")
            self._stream.flush()
            self._shown = False


def _positive_int(text: str) -> int:
    return whole_number(text, minimum=1)


def _count(text: str) -> int:
    return whole_number(text)


def register(subparsers: Any) -> None:
    """Add the ``simulate`` subcommand."""
    from ..paper import REWARDS
    from ..sim.runner import runnable_kinds

    parser = subparsers.add_parser(
        "simulate",
        help=HELP,
        description=(
            "Simulate the field study: every replication gives each arm PULLS_PER_ARM pulls, "
            "then ROUNDS decisions of the policy, with rewards drawn at the paper's "
            "per-arm success rates."
        ),
    )
    parser.add_argument(
        "--reward",
        choices=REWARDS,
        default="R_u",
        help="the paper's reward whose per-arm rates are simulated",
    )
    parser.add_argument(
        "--source",
        choices=("uniform", "thompson"),
        default="uniform",
        help="rates from the paper's uniform-sampling table or its Thompson-sampling one",
    )
    parser.add_argument(
        "--environment",
        choices=("paper", "paper-context"),
        default="paper",
        help="the paper's per-arm rates, or its visitors with context (the GLM's effects)",
    )
    parser.add_argument(
        "--policy",
        choices=runnable_kinds(),
        default="thompson",
        help="the policy simulated: a registered kind that simulate runs",
    )
    parser.add_argument(
        "--pulls-per-arm",
        type=_count,
        default=5,
        help="cold-start pulls of every arm before the policy decides",
    )
    parser.add_argument(
        "--cold-start",
        dest="pulls_per_arm",
        type=_count,
        action=DeprecatedAlias,
        new="--pulls-per-arm",
    )
    parser.add_argument(
        "--rounds", type=_count, default=450, help="decisions of the policy after the cold start"
    )
    parser.add_argument(
        "--replications", type=_positive_int, default=1000, help="independent studies simulated"
    )
    parser.add_argument(
        "--seed",
        type=_count,
        default=None,
        help="seeds the run, so it can be repeated (default: fresh entropy, printed)",
    )
    parser.add_argument(
        "--forgetting",
        type=float,
        default=None,
        help="Thompson sampling's lambda in (0, 1] (default: 1, no forgetting)",
    )
    parser.add_argument("--workers", type=_positive_int, default=1, help="processes to use")
    parser.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="write CSV, JSON and PNG figures here (default: none written)",
    )
    parser.add_argument(
        "--json", action="store_true", help="print one JSON object instead of the table"
    )
    parser.add_argument(
        "--format",
        default="png",
        choices=("png", "pdf", "svg"),
        help="the figures' format (png)",
    )
    parser.add_argument(
        "--dpi", type=_positive_int, default=150, help="resolution of PNG figures (150)"
    )
    parser.set_defaults(handler=run)


def _text_report(summary: dict[str, Any]) -> str:
    lines = [
        f"{summary['policy']} on {summary['environment']}",
        f"{plural(summary['replications'], 'replication')} x "
        f"{plural(summary['total_rounds'], 'decision')} "
        f"({plural(summary['pulls_per_arm'], 'cold-start pull')} per arm, then "
        f"{plural(summary['rounds'], 'round')}), "
        f"seed {summary['seed']}",
        "",
        f"{'arm':<6}{'n':>9}{'succ.':>9}{'succ. rate %':>14}{'chosen %':>10}{'true %':>8}",
    ]
    for row in summary["table"]:  # Table 2 rows summed over replications: show one average
        rate = "-" if row["success_rate"] is None else f"{100 * row['success_rate']:.1f}"
        true = 100 * summary["true_rates"][row["arm"]]
        n, wins = row["pulls"] / row["replications"], row["successes"] / row["replications"]
        lines.append(
            f"{row['arm']:<6}{n:>9.1f}{wins:>9.1f}{rate:>14}"
            f"{100 * row['chosen_rate']:>10.1f}{true:>8.1f}"
        )
    lines += [
        "",
        f"mean cumulative reward {summary['mean_cumulative_reward']:.2f}, "
        f"mean regret {summary['mean_regret']:.2f}",
        f"best arm {summary['best_arm']}, most chosen {summary['most_chosen_arm']}",
        f"{summary['decisions_per_second']:,.0f} decisions per second",
    ]
    if "learnt_policy" in summary:  # a contextual policy
        lines += ["", f"{100 * summary['share_best_arm']:.1f}% of visitors got their best arm"]
        labels = [
            " ".join(f"{k}={v}" for k, v in r["context"].items()) for r in summary["learnt_policy"]
        ]
        width = max(len(label) for label in labels) + 1
        lines.append(f"{'context':<{width}}{'share %':>8}  best  learnt (agreement %)")
        for label, row in zip(labels, summary["learnt_policy"], strict=True):
            lines.append(
                f"{label:<{width}}{100 * row['share']:>8.1f}  {row['best_arm']:<5} "
                f"{row['learnt_arm']} ({100 * row['agreement']:.0f})"
            )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run ``speechbandit simulate``; returns the exit status."""
    from ..policies import policy_kinds
    from ..policies._registry import init_parameters, policy_tags
    from ..sim import (
        paper_contextual_environment,
        paper_environment,
        plot_simulated_arm_share,
        plot_simulated_cumulative_reward,
        simulate,
    )

    options: dict[str, Any] = {}
    if args.forgetting is not None:
        if "forgetting" not in init_parameters(policy_kinds()[args.policy]):
            raise InvalidArgumentError(
                f"--forgetting applies to the kinds that forget, not to --policy {args.policy}"
            )
        options["forgetting"] = args.forgetting
    if args.environment == "paper-context":
        environment: Any = paper_contextual_environment(args.reward, args.source)
    elif policy_tags(policy_kinds()[args.policy]).contextual:
        raise InvalidArgumentError(f"--policy {args.policy} needs --environment paper-context")
    else:
        environment = paper_environment(args.reward, args.source)
    bar = ProgressBar(sys.stderr)
    common: dict[str, Any] = {
        "rounds": args.rounds,
        "pulls_per_arm": args.pulls_per_arm,
        "replications": args.replications,
        "seed": args.seed,
        "workers": args.workers,
    }
    try:
        result = simulate(args.policy, environment, progress=bar, **common, **options)
    finally:
        bar.close()
    summary = result.summary()
    summary["reward"], summary["source"] = args.reward, args.source
    if args.out is not None:
        result.save(args.out, figures=False)
        try:
            curves = {args.policy: result}
            if args.policy != "uniform":
                # The paper's comparison: the same study under uniform sampling.
                curves["uniform"] = simulate("uniform", environment, **common)
            kind, dpi = args.format, args.dpi
            plot_simulated_cumulative_reward(
                curves, f"{args.out}/cumulative_reward.{kind}", dpi=dpi
            )
            plot_simulated_arm_share(result, f"{args.out}/arm_share.{kind}", dpi=dpi)
        except MissingExtraError as exc:
            print(f"speechbandit: figures skipped: {exc}", file=sys.stderr)
    if args.json:
        print(json.dumps(summary))
    else:
        print(_text_report(summary))
    return 0

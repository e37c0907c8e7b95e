"""Start-up cost: ``import speechbandit`` beside ``import numpy``, and ``speechbandit --help``.

The workload: a fresh interpreter, as a robot's service, a cron job or a user's shell
starts one. Each command runs ``--repeats`` times in new processes, interleaved so that a
busy machine slows all of them alike; the table gives the mean, the p99 and the ratio to
``import numpy`` (the reference in the same run). Targets (issue 11): ``import speechbandit``
within 0.15 s of ``import numpy``, ``speechbandit --help`` under 0.3 s.

    python benchmarks/startup.py [--repeats 20] [--json]

Also one of benchmarks/run.py's modules (``run()`` returns its rows).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from typing import Any

HELP = "import sys; from speechbandit.cli import main; sys.argv[1:] = ['--help']; main()"
COMMANDS: dict[str, list[str]] = {
    "python (nothing)": ["-c", "pass"],
    "import numpy": ["-c", "import numpy"],
    "import speechbandit": ["-c", "import speechbandit"],
    "from speechbandit import ThompsonSampling": [
        "-c",
        "from speechbandit import ThompsonSampling",
    ],
    "speechbandit --help": ["-c", HELP],
}


def measure(repeats: int) -> dict[str, list[float]]:
    """Wall-clock seconds of every command, ``repeats`` times, interleaved."""
    times: dict[str, list[float]] = {name: [] for name in COMMANDS}
    for _ in range(repeats):
        for name, argv in COMMANDS.items():
            start = time.perf_counter()
            subprocess.run([sys.executable, *argv], check=True, stdout=subprocess.DEVNULL)
            times[name].append(time.perf_counter() - start)
    return times


def p99(values: list[float]) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))]


def run(repeats: int = 10) -> list[dict[str, Any]]:
    """Rows for benchmarks/run.py: mean seconds, p99 in the note, ratios to numpy."""
    from _common import row  # benchmarks/ is on the path when run.py imports this

    times = measure(repeats)
    numpy = statistics.fmean(times["import numpy"])
    rows = []
    for name, values in times.items():
        mean = statistics.fmean(values)
        target, met = None, None
        if name == "import speechbandit":
            target, met = "<= import numpy + 0.15 s", mean <= numpy + 0.15
        elif name == "speechbandit --help":
            target, met = "< 0.3 s", mean < 0.3
        note = f"p99 {p99(values):.3f} s, median {statistics.median(values):.3f} s, n={repeats}"
        rows.append(
            row("start-up", name, mean, "s", ratio=mean / numpy, target=target, met=met, note=note)
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    times = measure(args.repeats)
    numpy = statistics.fmean(times["import numpy"])
    summary = {
        name: {
            "mean_s": statistics.fmean(values),
            "p99_s": p99(values),
            "median_s": statistics.median(values),
            "ratio_to_numpy": statistics.fmean(values) / numpy,
        }
        for name, values in times.items()
    }
    if args.json:
        print(json.dumps(summary, indent=2))
        return
    print(f"{'command':<44}{'mean s':>8}{'p99 s':>8}{'x numpy':>9}")
    for name, figures in summary.items():
        print(
            f"{name:<44}{figures['mean_s']:>8.3f}{figures['p99_s']:>8.3f}"
            f"{figures['ratio_to_numpy']:>9.2f}"
        )
    extra = summary["import speechbandit"]["mean_s"] - numpy
    help_s = summary["speechbandit --help"]["mean_s"]
    print(f"\nimport speechbandit - import numpy = {extra:+.3f} s (target <= +0.15 s)")
    print(f"speechbandit --help = {help_s:.3f} s (target < 0.3 s)")


if __name__ == "__main__":
    main()

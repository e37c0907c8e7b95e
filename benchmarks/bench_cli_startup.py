"""How long ``speechbandit --help`` takes: the command a new user types first.

Each measurement starts a fresh interpreter (what a shell does) and times it to exit, 20
times: mean and p99 beside the minimum, with a bare interpreter and ``import speechbandit``
as references in the same run. ``--help`` builds only the command list (each command's
module is light; its handler imports the analysis, console or robot when it runs), so it
costs ``import speechbandit`` plus a few milliseconds.

    python benchmarks/bench_cli_startup.py
"""

from __future__ import annotations

import subprocess
import sys
import time
from typing import Any

import numpy as np

try:
    from _common import row
except ImportError:  # run as a script from elsewhere
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
    from _common import row

REPEATS = 20


def _times(args: list[str]) -> np.ndarray:
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        subprocess.run([sys.executable, *args], stdout=subprocess.DEVNULL, check=True)
        times.append(time.perf_counter() - start)
    return np.array(times)


def run() -> list[dict[str, Any]]:
    bare = _times(["-c", "pass"])
    package = _times(["-c", "import speechbandit"])
    help_ = _times(["-m", "speechbandit.cli", "--help"])
    rows = []
    for name, times in (
        ("python -c pass (reference)", bare),
        ("python -c 'import speechbandit' (reference)", package),
    ):
        rows.append(
            row(
                "startup",
                f"{name}, mean",
                float(times.mean()),
                "s",
                note=f"p99 {np.quantile(times, 0.99):.3f} s",
            )
        )
    rows.append(
        row(
            "startup",
            "speechbandit --help, mean",
            float(help_.mean()),
            "s",
            ratio=float(help_.mean() / package.mean()),
            target="<=0.3",
            note=f"p99 {np.quantile(help_, 0.99):.3f} s, min {help_.min():.3f} s; "
            "ratio: to import speechbandit",
        )
    )
    return rows


if __name__ == "__main__":
    for item in run():
        print(f"{item['name']:<55} {item['value']:.3f} {item['unit']}  {item['note']}")

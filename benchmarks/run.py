"""speechbandit's speed, side by side with MABWiser and river, measured in one run.

    pip install -e '.[bench,plot]'
    python benchmarks/run.py

Installs nothing; prints one table and writes benchmarks/results.json. Each module
named in MODULES has ``run() -> list[dict]`` returning rows made by ``_common.row``;
to add a benchmark, add its module's name here.

The headline is the field-study episode (bench_decisions): a fresh policy, 30
cold-start pulls, then 450 rounds while the posteriors still move; mean per
decision and p99 of single decisions, with the references and peers as
ratios measured in the same run. It is printed again under the table.
"""

from __future__ import annotations

import importlib
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
MODULES: list[str] = [
    "bench_decisions",
    "bench_simulation",
    "bench_growth",
    "ledger",
    "bench_propensity",
    "bench_cli_startup",
    "startup",
]


def _check_peers() -> None:
    missing = []
    for module in ("river", "mabwiser"):
        try:
            importlib.import_module(module)
        except ImportError:
            missing.append(module)
    if missing:
        sys.exit(
            f"benchmarks need {', '.join(missing)}: pip install -e '.[bench,plot]' "
            "(run.py installs nothing itself)"
        )


def _format(value: float | None) -> str:
    if value is None:
        return ""
    if abs(value) >= 1e5:
        return f"{value:,.0f}"
    if abs(value) >= 100:
        return f"{value:.0f}"
    return f"{value:.3g}"


def print_table(rows: list[dict[str, Any]]) -> None:
    """All rows as one table, grouped by section."""
    headers = ("measurement", "value", "unit", "ratio", "target", "met", "note")
    cells = []
    for item in rows:
        met = {True: "yes", False: "NO", None: ""}[item.get("met")]
        cells.append(
            (
                item["name"],
                _format(item["value"]),
                item["unit"],
                "" if item.get("ratio") is None else f"{item['ratio']:.2f}",
                item.get("target") or "",
                met,
                item.get("note") or "",
            )
        )
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(headers)]
    line = "  ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True))
    print(line)
    print("-" * len(line))
    section = None
    for item, cell in zip(rows, cells, strict=True):
        if item["section"] != section:
            section = item["section"]
            print(f"[{section}]")
        print(
            "  ".join(
                c.rjust(w) if i in (1, 3) else c.ljust(w)
                for i, (c, w) in enumerate(zip(cell, widths, strict=True))
            ).rstrip()
        )


def print_headline(rows: list[dict[str, Any]]) -> None:
    """The field-study episode's figures in one paragraph."""
    episode = [item for item in rows if str(item["name"]).startswith("field-study episode")]
    if not episode:
        return
    print("\nheadline (field-study episode, per decision):")
    for item in episode:
        ratio = "" if item.get("ratio") is None else f"  ({item['ratio']:.2f}x)"
        print(
            f"  {item['name'].removeprefix('field-study episode: ')}: "
            f"{_format(item['value'])} {item['unit']}{ratio}"
        )


def main() -> int:
    _check_peers()
    sys.path.insert(0, str(HERE))
    import mabwiser
    import numpy
    import river

    import speechbandit

    started = time.perf_counter()
    rows: list[dict[str, Any]] = []
    for name in MODULES:
        for item in importlib.import_module(name).run():
            item = {"section": name, "ratio": None, "met": None, "note": "", **item}
            target = item.get("target") or ""
            if item["met"] is None and target.startswith("<="):
                item["met"] = item["value"] <= float(target[2:])
            rows.append(item)
    elapsed = time.perf_counter() - started
    print_table(rows)
    print_headline(rows)
    print(
        f"\n{elapsed:.1f} s in all; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"
    )
    machine = {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
        "numpy": numpy.__version__,
        "speechbandit": speechbandit.__version__,
        "river": river.__version__,
        "mabwiser": getattr(mabwiser, "__version__", "?"),
    }
    results = {"machine": machine, "seconds": elapsed, "rows": rows}
    (HERE / "results.json").write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())

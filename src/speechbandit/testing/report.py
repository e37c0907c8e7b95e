"""What a ``check_*`` function found: one result per law."""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import attrs

from ..errors import Skip

__all__ = ["ConformanceReport", "LawResult", "Skip", "run_law"]

Outcome = Literal["passed", "failed", "skipped"]


@attrs.frozen
class LawResult:
    """One law's outcome, and why it failed or was skipped."""

    law: str
    outcome: Outcome
    detail: str = ""


@attrs.frozen
class ConformanceReport:
    """Every law a ``check_*`` function ran against ``subject``, in order.

    Examples
    --------
    >>> report = ConformanceReport("MyPolicy", (LawResult("a law", "passed"),))
    >>> report.ok, report["a law"].outcome
    (True, 'passed')
    >>> print(report)
    MyPolicy: 1 passed, 0 failed, 0 skipped
      passed   a law
    """

    subject: str
    results: tuple[LawResult, ...]

    @property
    def ok(self) -> bool:
        """Whether no law failed."""
        return not self.failures

    @property
    def failures(self) -> tuple[LawResult, ...]:
        """The laws that failed."""
        return tuple(r for r in self.results if r.outcome == "failed")

    @property
    def laws(self) -> tuple[str, ...]:
        """The names of the laws run (and skipped), in order."""
        return tuple(r.law for r in self.results)

    def __getitem__(self, law: str) -> LawResult:
        for result in self.results:
            if result.law == law:
                return result
        raise KeyError(law)

    def __str__(self) -> str:
        counts = {o: sum(r.outcome == o for r in self.results) for o in ("passed", "failed")}
        skipped = len(self.results) - counts["passed"] - counts["failed"]
        lines = [
            f"{self.subject}: {counts['passed']} passed, {counts['failed']} failed, "
            f"{skipped} skipped"
        ]
        for result in self.results:
            lines.append(f"  {result.outcome:<8} {result.law}")
            if result.detail and result.outcome != "passed":
                lines.extend("           " + line for line in result.detail.splitlines())
        return "\n".join(lines)


def describe(exc: BaseException) -> str:
    """An exception as the one-paragraph story of a failed law: message, then Hypothesis' notes."""
    if isinstance(exc, BaseExceptionGroup):
        return "\n".join(describe(inner) for inner in exc.exceptions)
    text = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    notes: list[str] = []
    for note in getattr(exc, "__notes__", []):
        if note not in notes and not note.startswith("You can reproduce"):
            notes.append(note)
    return "\n".join([text, *notes])


def run_law(name: str, law: Callable[[], None]) -> LawResult:
    """Run one law: passed, skipped (it raised :class:`Skip`) or failed with its story."""
    try:
        law()
    except Skip as exc:
        return LawResult(name, "skipped", str(exc))
    except Exception as exc:
        return LawResult(name, "failed", describe(exc))
    return LawResult(name, "passed")

"""The study report: tables, figures, posteriors, GLMs and off-policy estimates in one call.

:func:`write_report` writes into a directory:

* ``descriptive.csv`` / ``.md`` / ``.tex``: Table 2 (per condition and arm);
* ``descriptive_uniform.csv`` / ``.md`` / ``.tex``: Table A1 (Thompson vs uniform), if
  the table has uniform-sampling rows;
* ``posteriors``, ``cumulative_reward``, ``arm_share`` as ``.png`` and ``.svg``
  (needs the ``plot`` extra; left out with a note otherwise);
* ``glm.csv``: every GLM term of every condition, plain and Firth (needs ``analysis``);
* ``report.md`` and ``report.html`` (self-contained: figures embedded).
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import attrs

from ..checks import number
from ..errors import InvalidArgumentError, MissingExtraError
from .interaction_table import InteractionTable
from .report_document import _Document
from .report_pdf import _write_pdf
from .report_sections import (
    _agreement,
    _comparison,
    _contextual_ope,
    _descriptive,
    _figures,
    _glm,
    _ope,
    _posteriors,
    _thresholds,
    _transcript_agreement,
)

__all__ = ["Report", "write_report"]


@attrs.frozen
class Report:
    """What :func:`write_report` wrote, and the notes it made."""

    directory: Path
    files: tuple[Path, ...]
    notes: tuple[str, ...]


def write_report(
    table: InteractionTable,
    directory: str | Path,
    *,
    formula: str | None = None,
    codes: str | Path | None = None,
    seed: int = 0,
    n_bootstrap: int = 2000,
    format: str | Sequence[str] = ("png", "pdf", "svg"),
    dpi: int = 300,
    schedule: Any = None,
) -> Report:
    """Analyse ``table`` and write every table, figure and the report into ``directory``.

    Parameters
    ----------
    table : InteractionTable
        The interaction table.
    directory : str or pathlib.Path
        Output directory (created if missing; existing files of the same names are replaced).
    formula : str, optional
        GLM formula. By default the paper's, with the terms of the columns the log lacks
        dropped (the report says which, in one line). A formula given here that names a
        missing column, or does not fit, is an error naming it.
    codes : str or pathlib.Path, optional
        A coding CSV (one column per coder) for Cohen's / Fleiss' kappa.
    seed, n_bootstrap
        Seed and replicates of the bootstrap intervals (and the replayed policy's seed).
    format : str or Sequence[str]
        Figure formats, any of ``png``, ``pdf``, ``svg`` (default all three).
    dpi : int
        Resolution of the PNG figures (default 300).
    schedule : speechbandit.schedule.Schedule, str or pathlib.Path, optional
        The study's schedule (:func:`speechbandit.schedule.make_schedule`, or its CSV):
        the comparison of conditions then uses each row's block, slot and weekday as
        covariates (the rows are placed in blocks by their timestamps, local time).
    """
    if not isinstance(table, InteractionTable):
        raise InvalidArgumentError(f"'table' must be an InteractionTable, got {table!r}")
    if not len(table):
        raise InvalidArgumentError("the interaction table is empty")
    if formula is not None:
        from .glm import formula_columns

        known = {"arm", "phase", "rating", *table.context_columns}
        missing = [c for c in formula_columns(formula) if c not in known]
        if missing:
            raise InvalidArgumentError(
                f"the formula {formula!r} names column(s) {', '.join(missing)} that the "
                f"interaction table lacks; it has arm, phase, rating"
                + "".join(f", {c}" for c in table.context_columns)
            )
    if n_bootstrap < 10:
        raise InvalidArgumentError("n_bootstrap must be at least 10")
    from .figures import check_formats

    formats = check_formats(format)
    plan = schedule
    if isinstance(schedule, (str, Path)):
        from ..schedule import read_schedule

        plan = read_schedule(schedule)
    resolution = int(number(integer=True, low=10, high=2400)("dpi", dpi))
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    doc = _Document()
    files: list[Path] = []
    notes: list[str] = []
    doc.heading(1, "Study report")
    counts = {c: len(table.select(condition=c)) for c in table.conditions}
    doc.paragraph(
        f"{len(table)} interactions; per condition: "
        + ", ".join(f"{c} {n}" for c, n in counts.items())
        + f". Arms: {', '.join(table.arm_names)}. Context columns: "
        + (", ".join(table.context_columns) or "none")
        + ". Rewards scored: "
        + ", ".join(table.scored_signals())
        + "."
    )
    doc.heading(2, "Caveats")
    caveats = [
        "Thompson sampling chooses arms from past rewards, so per-arm success rates of a "
        "condition are not from a randomised comparison; arms played rarely have wide "
        "posteriors.",
        "GLM p-values are Wald tests; under separation (found by a linear-programming test) "
        "the ML estimates diverge, and Firth's estimates (Wald SEs from inv(X'WX) at the "
        "estimate, as logistf reports them) are shown beside them.",
        "Off-policy estimates are unbiased only if the logged propensities are the true "
        "probabilities of the choices and every arm a target plays had a positive one.",
    ]
    if "uniform" in counts:
        caveats.insert(
            0,
            "The uniform-sampling data were collected on other days than the Thompson "
            "sampling conditions (in the field study mostly on holidays, with different "
            "visitors), so comparisons between them confound the policy with the population.",
        )
    doc.bullets(caveats)
    _descriptive(table, out, doc, files)
    _posteriors(table, doc)
    scratch = tempfile.TemporaryDirectory() if "pdf" in formats else None
    pngs: dict[Path, Path] = {}
    _figures(
        table,
        out,
        doc,
        files,
        notes,
        formats=formats,
        dpi=resolution,
        scratch=None if scratch is None else Path(scratch.name),
        pngs=pngs,
    )
    _glm(table, out, doc, files, notes, formula)
    _agreement(None if codes is None else Path(codes), doc)
    _transcript_agreement(table, doc, notes)
    _ope(table, doc, notes, seed=seed, n_bootstrap=n_bootstrap)
    _contextual_ope(table, doc, notes, seed=seed, n_bootstrap=n_bootstrap)
    _thresholds(table, doc, notes, seed=seed, n_bootstrap=n_bootstrap)
    _comparison(table, doc, notes, plan)
    notes = list(dict.fromkeys(notes))
    if notes:
        doc.heading(2, "Notes")
        doc.bullets(notes)
    (out / "report.md").write_text(doc.markdown(), encoding="utf-8")
    (out / "report.html").write_text(doc.html(), encoding="utf-8")
    files += [out / "report.md", out / "report.html"]
    if scratch is not None:
        try:
            files.append(_write_pdf(doc, out / "report.pdf", pngs))
        except MissingExtraError as exc:
            notes.append(f"report.pdf left out: {exc}")
        finally:
            scratch.cleanup()
    return Report(directory=out, files=tuple(files), notes=tuple(notes))

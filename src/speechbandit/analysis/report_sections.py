"""The report's sections: each analysis of the interaction table as text, tables and figures.

One function per section of :func:`~speechbandit.analysis.write_report`'s report
(descriptive tables, posteriors, figures, GLMs, agreement, thresholds, off-policy
estimates, the comparison of conditions); each adds its blocks to the document
(:mod:`.report_document`), and the files it writes and the notes it makes to the lists
it is given.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..arms import NamedArm
from ..context import PAPER_CONTEXT
from ..errors import InvalidArgumentError, MissingExtraError, SpeechBanditError
from ..policies import LogisticThompson, StratifiedThompson, ThompsonSampling
from .interaction_table import InteractionTable
from .posterior import arm_counts, posterior_summary
from .report_document import _Document
from .table2 import (
    percent,
    signal_title,
    table2_csv,
    table2_from_log,
    table2_latex,
    table2_markdown,
)
from .table_a1 import comparison_csv, comparison_latex, comparison_markdown, uniform_comparison


def _num(value: float, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "NA"
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    if abs(value) >= 1e5:
        return f"{value:.3g}"
    return f"{value:.{digits}f}"


def _pct(value: float | None) -> str:
    return "" if value is None else f"{value:.1f}"


def _descriptive(table: InteractionTable, out: Path, doc: _Document, files: list[Path]) -> None:
    rows = table2_from_log(table)
    if rows:
        table2_csv(rows, out / "descriptive.csv")
        (out / "descriptive.md").write_text(table2_markdown(rows), encoding="utf-8")
        (out / "descriptive.tex").write_text(table2_latex(rows), encoding="utf-8")
        files += [out / f"descriptive.{ext}" for ext in ("csv", "md", "tex")]
        doc.heading(2, "Descriptive statistics (Table 2)")
        doc.paragraph(
            "Per condition and arm: cold-start trials and successes, then over all of the "
            "condition's data (cold start included) trials n, successes, success rate and "
            "chosen rate (the arm's share of all the condition's interactions). "
            "Files: descriptive.csv, descriptive.md, descriptive.tex."
        )
        for condition in table.learnt_conditions:
            part = [r for r in rows if r.condition == condition]
            if part:
                doc.heading(3, signal_title(condition))
                graded = not table.is_binary(condition)
                header = ["Arm", "cold n", "cold succ.", "n", "succ."]
                if graded:
                    doc.paragraph(
                        f"{condition} is graded (rewards in [0, 1], not only 0/1): "
                        "'succ.' is the sum of its rewards, the mean reward their mean."
                    )
                    header.append("mean reward")
                body = []
                for r in part:
                    cells = [
                        r.arm,
                        str(r.cold_n),
                        f"{r.cold_successes:.4g}",
                        str(r.n),
                        f"{r.successes:.4g}",
                    ]
                    if graded:
                        cells.append("" if r.mean_reward is None else f"{r.mean_reward:.3f}")
                    body.append([*cells, _pct(r.success_rate_pct), _pct(r.chosen_rate_pct)])
                doc.table([*header, "succ. rate %", "chos. rate %"], body)
    if len(table.conditions) > 1:
        doc.heading(2, "Arm shares per condition")
        doc.paragraph(
            "Each arm's share (%) of the interactions of each condition, side by side"
            + (
                "; policies: " + "; ".join(f"{c}: {p}" for c, p in table.policies.items()) + "."
                if table.policies
                else "."
            )
        )
        shares = []
        for arm in table.arm_names:
            cells = [arm]
            for condition in table.conditions:
                data = table.select(condition=condition)
                cells.append(_pct(percent(sum(1 for r in data if r.arm == arm), len(data))))
            shares.append(cells)
        doc.table(["Arm", *table.conditions], shares)
    comparison = uniform_comparison(table)
    if comparison:
        comparison_csv(comparison, out / "descriptive_uniform.csv")
        (out / "descriptive_uniform.md").write_text(
            comparison_markdown(comparison), encoding="utf-8"
        )
        (out / "descriptive_uniform.tex").write_text(comparison_latex(comparison), encoding="utf-8")
        files += [out / f"descriptive_uniform.{ext}" for ext in ("csv", "md", "tex")]
        doc.heading(2, "Thompson sampling and uniform sampling (Table A1)")
        doc.table(
            ["Reward", "Arm", "TS n", "TS succ.", "TS rate %", "U n", "U succ.", "U rate %"],
            [
                [
                    r.reward,
                    r.arm,
                    str(r.ts_n),
                    f"{r.ts_succ:.4g}",
                    _pct(r.ts_succ_rate_pct),
                    str(r.uniform_n),
                    f"{r.uniform_succ:.4g}",
                    _pct(r.uniform_succ_rate_pct),
                ]
                for r in comparison
            ],
        )


def _posteriors(table: InteractionTable, doc: _Document) -> None:
    doc.heading(2, "Posterior summaries")
    doc.paragraph(
        "Beta(1, 1) prior per arm, all of each condition's data. P(best) is the exact "
        "probability that the arm's posterior draw is the largest (what Thompson sampling "
        "would play next); the regret is E[max arm value] - E[leader's value], the expected "
        "loss of committing to the leader now."
    )
    for condition in table.learnt_conditions:
        summary = posterior_summary(table, condition)
        doc.heading(3, signal_title(condition))
        doc.table(
            ["Arm", "n", "succ.", "mean", "95% interval", "P(best)"],
            [
                [
                    a.arm,
                    str(a.n),
                    f"{a.successes:.4g}",
                    _num(a.mean, 3),
                    f"[{a.lower:.3f}, {a.upper:.3f}]",
                    _num(a.prob_best, 3),
                ]
                for a in summary.arms
            ],
        )
        doc.paragraph(
            f"Leader: {summary.leader}; expected regret of committing to it: "
            f"{summary.expected_regret:.4f}."
        )


def _figures(
    table: InteractionTable,
    out: Path,
    doc: _Document,
    files: list[Path],
    notes: list[str],
    *,
    formats: tuple[str, ...],
    dpi: int,
    scratch: Path | None = None,
    pngs: dict[Path, Path] | None = None,
) -> None:
    """The figures; for report.pdf (``scratch``), a PNG of each figure in ``pngs``."""
    doc.heading(2, "Figures")
    try:
        from .figures import plot_arm_share, plot_cumulative_reward, plot_posteriors

        plots = [
            (
                plot_posteriors,
                "posteriors",
                "Posterior densities at half (dashed) and all the data, a panel per condition",
            ),
            (
                plot_cumulative_reward,
                "cumulative_reward",
                "Cumulative reward, each condition's policy vs uniform sampling (logged, or "
                "expected from the arms' rates where the log has no uniform condition)",
            ),
            (plot_arm_share, "arm_share", "Share of each arm chosen so far, per condition"),
        ]
        for plot, stem, caption in plots:
            try:
                paths = plot(table, out / stem, format=formats, dpi=dpi)
            except InvalidArgumentError as exc:
                notes.append(f"figure {stem} left out: {exc}")
                continue
            files += paths
            names = ", ".join(p.name for p in paths)
            doc.paragraph(f"{caption} ({names}; {dpi} dpi raster).")
            shown = [p for p in paths if p.suffix in (".png", ".svg")]
            if shown:
                doc.image(shown[0], caption)
            if scratch is not None and pngs is not None:  # the whole report's PDF embeds a PNG
                png = next((p for p in paths if p.suffix == ".png"), None)
                if png is None:
                    (png,) = plot(table, scratch / stem, format=("png",), dpi=min(dpi, 200))
                if shown:
                    pngs[shown[0]] = png
                else:
                    doc.blocks.append(("pdfimg", (png, caption)))
    except MissingExtraError as exc:
        notes.append(f"figures left out: {exc}")
        doc.paragraph(f"Figures left out: {exc}")


def _glm(
    table: InteractionTable,
    out: Path,
    doc: _Document,
    files: list[Path],
    notes: list[str],
    formula: str | None,
) -> None:
    doc.heading(2, "GLM: outcome on arm x context")
    try:
        from .glm import fit_glm
    except MissingExtraError as exc:  # pragma: no cover - glm imports lazily
        notes.append(str(exc))
        return
    records: list[list[str]] = []
    for condition in table.learnt_conditions:
        doc.heading(3, signal_title(condition))
        try:
            result = fit_glm(table, condition, formula=formula)
        except MissingExtraError as exc:
            notes.append(f"GLMs left out: {exc}")
            doc.paragraph(f"GLMs left out: {exc}")
            return
        except InvalidArgumentError as exc:
            if formula is not None:  # the user's model: their mistake to hear about
                raise InvalidArgumentError(f"GLM of {condition}: {exc}") from exc
            doc.paragraph(f"No GLM: {exc}")
            continue
        dropped = [n for n in result.notes if n.startswith("the paper's model needs")]
        for note in dropped:
            doc.paragraph(note[0].upper() + note[1:] + ".")
        doc.paragraph(
            f"Formula: {result.formula}. Baselines: "
            + ", ".join(f"{k}={v}" for k, v in result.baselines.items())
            + f". n = {result.nobs} ({result.dropped} rows with missing values dropped). "
            f"Overall fit: Null deviance = {result.null_deviance:.1f} (df = {result.null_df}) "
            f"decreased to residual deviance = {result.residual_deviance:.1f} "
            f"(df = {result.residual_df}); AIC = {_num(result.aic, 1)}. "
            f"Family: {result.family}."
        )
        flagged = []
        if result.separated:
            flagged.append(
                f"Separated ({result.separation_rule}): "
                + ", ".join(result.separated)
                + ". Their ML estimates diverge; see Firth's estimates."
            )
        if result.singular:
            flagged.append("Singular (NA, aliased): " + ", ".join(result.singular) + ".")
        flagged += [n for n in result.notes if n not in dropped]
        doc.bullets(flagged)
        rows = []
        for t in result.terms:
            row = [
                t.name,
                _num(t.beta),
                _num(t.se),
                _num(t.z),
                _num(t.p, 3),
                _num(t.odds_ratio),
                t.flag,
                _num(t.firth_beta),
                _num(t.firth_se),
                _num(t.firth_p, 3),
            ]
            rows.append(row)
            rule = result.separation_rule if t.flag == "separation" else ""
            records.append([condition, *row, rule])
        doc.table(
            ["Term", "beta", "SE", "z", "p", "OR", "flag", "Firth beta", "Firth SE", "Firth p"],
            rows,
        )
        if result.separated:
            doc.paragraph(f"flag 'separation': by the {result.separation_rule}.")
    if records:
        path = out / "glm.csv"
        with open(path, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle, lineterminator="\n")
            writer.writerow(
                [
                    "condition",
                    "term",
                    "beta",
                    "se",
                    "z",
                    "p",
                    "odds_ratio",
                    "flag",
                    "firth_beta",
                    "firth_se",
                    "firth_p",
                    "flag_rule",
                ]
            )
            writer.writerows(records)
        files.append(path)


def _agreement(codes: Path | None, doc: _Document) -> None:
    if codes is None:
        return
    from .agreement import agreement, read_codes

    coders, rows = read_codes(codes)
    result = agreement(rows)
    doc.heading(2, "Inter-coder agreement")
    name = "Cohen's" if result.method == "cohen" else "Fleiss'"
    interval = (
        f" (95% interval [{result.lower:.2f}, {result.upper:.2f}])"
        if math.isfinite(result.lower)
        else ""
    )
    doc.paragraph(
        f"{name} kappa = {result.kappa:.2f}{interval} over {result.n_items} items coded by "
        f"{', '.join(coders)}; categories: {', '.join(result.categories)}."
    )


def _transcript_agreement(table: InteractionTable, doc: _Document, notes: list[str]) -> None:
    from .agreement import transcript_agreement

    for signal in table.signals:
        twin = f"{signal}_transcript"
        if twin in table.signals:
            graded = [s for s in (signal, twin) if not table.is_binary(s)]
            if graded:
                notes.append(
                    f"{signal} vs {twin}: Cohen's kappa is for 0/1 judgements and "
                    f"{' and '.join(graded)} is graded (values in [0, 1]): left out"
                )
    try:
        results = transcript_agreement(table)
    except MissingExtraError as exc:
        notes.append(f"transcript agreement left out: {exc}")
        return
    if not results:
        return
    doc.heading(2, "Observers' majority vote and the transcript")
    doc.paragraph(
        "Where a signal came from the observers' majority vote, the robot recorded the "
        "value computed from the transcript beside it; Cohen's kappa says how far the two "
        "agree beyond chance, on the decisions both scored."
    )
    rows = []
    for r in results:
        if r.kappa is None:
            kappa, interval = "undefined (one value throughout)", ""
        else:
            kappa = f"{r.kappa.kappa:.2f}"
            interval = (
                f"[{r.kappa.lower:.2f}, {r.kappa.upper:.2f}]"
                if math.isfinite(r.kappa.lower)
                else ""
            )
        rows.append([r.signal, r.other, str(r.n_items), f"{100 * r.observed:.1f}", kappa, interval])
    doc.table(["signal", "beside", "n", "agreement %", "Cohen's kappa", "95% interval"], rows)


def _thresholds(
    table: InteractionTable, doc: _Document, notes: list[str], *, seed: int, n_bootstrap: int
) -> None:
    from .thresholds import PAPER_THRESHOLD, rating_thresholds

    if not any(row.rating is not None for row in table):
        return
    try:
        results = rating_thresholds(table, n_bootstrap=n_bootstrap, seed=seed)
    except InvalidArgumentError as exc:
        notes.append(f"rating thresholds left out: {exc}")
        return
    doc.heading(2, "What each rating threshold would have learnt")
    doc.paragraph(
        f"The paper rewards a rating >= {PAPER_THRESHOLD}; on the same {results[0].n} rated "
        "interactions, each threshold k defines the reward 1[rating >= k]. Off-policy from "
        "the logged propensities: the value of always playing each arm under that reward "
        "(SNIPS, 95% bootstrap interval; IPS beside it), the arm a learner rewarded at k "
        f"would favour, and that arm's value under the paper's >= {PAPER_THRESHOLD}."
    )
    rows = []
    for r in results:
        best = r.values[r.favoured]
        rows.append(
            [
                f">= {r.threshold}",
                f"{r.logged:.3f}",
                r.favoured,
                _estimate(best),
                f"{r.ips[r.favoured].value:.3f}",
                f"{r.favoured_paper_value:.3f}",
            ]
        )
    doc.table(
        [
            "threshold",
            "logged policy's value",
            "favoured arm",
            "its value (SNIPS)",
            "IPS",
            f"its value at >= {PAPER_THRESHOLD}",
        ],
        rows,
    )


class _KnownContext:
    """A policy that sees only the context variables its spec declares."""

    def __init__(self, policy: Any, keys: Sequence[str]) -> None:
        self._policy, self._keys = policy, set(keys)

    def _context(self, context: Any) -> dict[str, Any]:
        return {k: v for k, v in dict(context or {}).items() if k in self._keys}

    def select(self, context: Any = None, *, allowed: Any = None) -> Any:
        return self._policy.select(self._context(context), allowed=allowed)

    def update(
        self, arm: Any, reward: float, *, context: Any = None, timestamp: Any = None
    ) -> None:
        self._policy.update(arm, reward, context=self._context(context))

    def propensities(self, context: Any = None, *, allowed: Any = None) -> dict[str, float]:
        return dict(self._policy.propensities(self._context(context), allowed=allowed))


def _contextual_factories(table: InteractionTable, seed: int) -> dict[str, Any]:
    from .contextual_ope import BestArmPerContext

    arms = [NamedArm(a) for a in table.arm_names]
    factories: dict[str, Any] = {
        "Thompson sampling (context-free)": lambda: ThompsonSampling(arms, seed=seed),
        "best fixed arm": lambda: BestArmPerContext(arms, by=()),
        "best fixed arm per context": lambda: BestArmPerContext(arms),
    }
    spec = PAPER_CONTEXT
    keys = [v.name for v in spec.variables if v.name in table.context_columns]
    if not keys:
        return factories
    factories["logistic Thompson sampling (paper's context)"] = lambda: _KnownContext(
        LogisticThompson(arms, spec, seed=seed), keys
    )
    factories["stratified Thompson sampling (paper's context)"] = lambda: _KnownContext(
        StratifiedThompson(arms, keys, spec=spec, seed=seed), keys
    )
    return factories


def _contextual_ope(
    table: InteractionTable, doc: _Document, notes: list[str], *, seed: int, n_bootstrap: int
) -> None:
    from .contextual_ope import deployed_values, evaluate_factories

    if not table.context_columns:
        return
    uniform = table.select(condition="uniform")
    logs: list[tuple[str, InteractionTable, str]] = []
    if len(uniform):
        logs = [("uniform", uniform, s) for s in uniform.scored_signals()]
    else:
        for condition in table.learnt_conditions:
            data = table.select(condition=condition)
            if all(r.propensity is not None for r in data):
                logs.append((condition, data, condition))
    if not logs:
        return
    doc.heading(2, "Off-policy evaluation of contextual policies")
    replays = _replays(n_bootstrap)
    doc.paragraph(
        "Two estimands. **Frozen after learning** (IPS, SNIPS, DR): the value per visitor of "
        "each policy once it has learnt from four fifths of the log, held fixed on the other "
        "fifth (cross-fitted over 5 parts; the policy learns from four in log order, its "
        "propensities on the fifth are the target; Firth arm x context reward model for DR; "
        f"95% bootstrap intervals over rows, {n_bootstrap} replicates, seed {seed}, which leave "
        "out the variation of what the policy learnt). A policy that has already learnt from "
        "most of the log earns more than it would from its first visitor, so this is not what "
        "it would have earned deployed. **Deployed from the first visitor** (uniform log "
        "only): the replay method with learning (Li et al. 2011): the log streamed to a fresh "
        "policy, the rows where it chose the logged arm learnt from and counted; the value "
        "per visitor over the first T visitors of a deployment (T the rows kept), with a 95% "
        f"interval from {replays} replays of bootstrap resamples in random orders (learning "
        "variability included). Context columns: "
        f"{', '.join(table.context_columns)}."
    )
    factories = _contextual_factories(table, seed)
    rows: list[list[str]] = []
    for log, data, signal in logs:
        for name, factory in factories.items():
            try:
                (value,) = evaluate_factories(
                    data,
                    {name: factory},
                    signal=signal,
                    n_bootstrap=n_bootstrap,
                    seed=seed,
                )
            except SpeechBanditError as exc:
                notes.append(f"contextual OPE of {name} on the {log} log left out: {exc}")
                continue
            deployed = "n/a (not a uniform log)"
            if log == "uniform":
                try:
                    (run,) = deployed_values(
                        data, {name: factory}, signal=signal, n_replays=replays, seed=seed
                    )
                except SpeechBanditError as exc:
                    notes.append(f"deployed value of {name} on the {log} log left out: {exc}")
                else:
                    deployed = f"{_estimate(run.value)}, T = {run.visitors:.0f}"
            rows.append(
                [
                    log,
                    signal,
                    name,
                    _estimate(value.ips),
                    _estimate(value.snips),
                    _estimate(value.dr),
                    f"{value.effective_sample_size:.1f}",
                    deployed,
                ]
            )
    if rows:
        doc.table(
            [
                "Log",
                "Reward",
                "Policy",
                "IPS (frozen)",
                "SNIPS (frozen)",
                "DR (frozen)",
                "ESS",
                "Deployed from the first visitor (replay)",
            ],
            rows,
        )


def _replays(n_bootstrap: int) -> int:
    """Replays behind the "deployed from the first visitor" interval: 1 per 20 bootstrap
    replicates, 20 to 100 (each replay runs a fresh policy through the whole log)."""
    return max(20, min(100, n_bootstrap // 20))


def _comparison(table: InteractionTable, doc: _Document, notes: list[str], schedule: Any) -> None:
    """Several conditions compared on each signal they all scored, adjusted for when."""
    from datetime import datetime

    if len(table.conditions) < 2:
        return
    try:
        from .glm import fit_logit
    except MissingExtraError as exc:  # pragma: no cover - glm imports lazily
        notes.append(str(exc))
        return
    timed = [r for r in table if r.timestamp is not None]
    if not timed:
        notes.append("conditions compared without covariates: the log has no timestamps")
    when = {id(r): datetime.fromtimestamp(r.timestamp) for r in timed}  # type: ignore[arg-type]
    blocks = {}
    if schedule is not None:
        for r in timed:
            found = schedule.block_at(when[id(r)])
            if found is not None:
                blocks[id(r)] = found
    doc.heading(2, "Conditions compared (block and weekday as covariates)")
    doc.paragraph(
        "Each signal scored in two or more conditions, modelled as outcome ~ condition + "
        "weekend + slot + block: weekend (Saturday or Sunday, from the timestamp), slot (the "
        "block's part of the day) and block (its number, a linear trend over the study) "
        "come from the schedule (speechbandit schedule; the report's --schedule). The "
        "condition terms are then the differences between conditions on comparable days "
        "and hours; without a counterbalanced schedule they confound the policy with the "
        "population (the field study's uniform condition ran mostly on holidays)."
        + ("" if schedule is not None else " No schedule given: weekend only.")
    )
    base = "uniform" if "uniform" in table.conditions else table.conditions[0]
    rows: list[list[str]] = []
    for signal in table.scored_signals():
        scored = [r for r in table if r.rewards[signal] is not None]
        if len({r.condition for r in scored}) < 2:
            continue
        if schedule is not None:
            scored = [r for r in scored if id(r) in blocks]
        elif timed:
            scored = [r for r in scored if id(r) in when]
        if len({r.condition for r in scored}) < 2:
            continue
        data: dict[str, list[Any]] = {
            "outcome": [r.rewards[signal] for r in scored],
            "condition": [r.condition for r in scored],
        }
        if timed:
            data["weekend"] = ["yes" if when[id(r)].weekday() >= 5 else "no" for r in scored]
        if schedule is not None:
            data["slot"] = [str(blocks[id(r)].slot) for r in scored]
            data["block"] = [float(blocks[id(r)].block) for r in scored]
        terms = ["condition"] + [c for c in ("weekend", "slot", "block") if c in data
                                 and len(set(data[c])) > 1]  # fmt: skip
        formula = "outcome ~ " + " + ".join(terms)
        if base not in data["condition"]:
            continue
        levels = {"condition": base}
        if "weekend" in terms:
            levels["weekend"] = "no"
        try:
            result = fit_logit(data, formula, baselines=levels, firth=table.is_binary(signal))
        except (InvalidArgumentError, MissingExtraError) as exc:
            notes.append(f"conditions compared on {signal} left out: {exc}")
            continue
        for term in result.terms:
            if term.name == "Intercept":
                continue
            rows.append(
                [
                    signal,
                    formula.split("~ ")[1],
                    term.name,
                    _num(term.beta),
                    _num(term.se),
                    _num(term.p, 3),
                    str(result.nobs),
                    result.family.split(" ")[0],
                ]
            )
    if rows:
        doc.paragraph(f"Baseline condition: {base}.")
        doc.table(["Signal", "covariates", "Term", "beta", "SE", "p", "n", "family"], rows)
    else:
        doc.paragraph("No signal was scored in two conditions.")


def _estimate(e: Any) -> str:
    return f"{e.value:.3f} [{e.lower:.3f}, {e.upper:.3f}]"


def _ope(
    table: InteractionTable, doc: _Document, notes: list[str], *, seed: int, n_bootstrap: int
) -> None:
    from .ope import (
        always_target,
        evaluate_policy,
        replay_estimate,
        reward_design,
        thompson_target,
        uniform_target,
    )

    doc.heading(2, "Off-policy evaluation")
    doc.paragraph(
        "Estimated expected reward per interaction of other policies, from the logged "
        "propensities: IPS, self-normalised IPS and doubly robust (Firth-penalised binomial "
        f"GLM reward model on arm and context); 95% percentile bootstrap intervals "
        f"({n_bootstrap} replicates, seed {seed}). ESS is the effective sample size of the "
        "importance weights: small values mean the log says little about that policy."
    )
    rng = np.random.default_rng(seed)
    header = ["Log", "Reward", "Target", "IPS", "SNIPS", "DR", "ESS"]
    rows: list[list[str]] = []
    arms = list(table.arm_names)

    def add(log: str, data: InteractionTable, target: Any, signal: str) -> None:
        try:
            result = evaluate_policy(data, target, signal=signal, n_bootstrap=n_bootstrap, seed=rng)
        except InvalidArgumentError as exc:  # e.g. a target playing an arm this log never tried
            notes.append(f"{log} log, {signal}, {target.name}: left out ({exc})")
            return
        notes.extend(f"{log} log, {signal}: {note}" for note in result.notes)
        rows.append(
            [
                log,
                signal,
                result.target,
                _estimate(result.ips),
                _estimate(result.snips),
                _estimate(result.dr) if result.dr else "",
                f"{result.effective_sample_size:.1f}",
            ]
        )

    for condition in table.learnt_conditions:
        data = table.select(condition=condition)
        if any(r.propensity is None for r in data):
            notes.append(f"condition {condition}: rows without propensity, no off-policy estimate")
            continue
        for target in [uniform_target(arms), *(always_target(a) for a in arms)]:
            add(condition, data, target, condition)
    uniform = table.select(condition="uniform")
    if len(uniform):
        for signal in uniform.scored_signals():
            targets = [uniform_target(arms)]
            for source in table.learnt_conditions:
                counts = arm_counts(table.select(condition=source), source, arms)
                targets.append(thompson_target(counts, f"TS as trained on {source}"))
            for target in targets:
                add("uniform", uniform, target, signal)
    if rows:
        doc.table(header, rows)
    if len(uniform):
        doc.heading(3, "Replay of Thompson sampling on the uniform log")
        doc.paragraph(
            "Thompson sampling (Beta(1, 1), seeded) learns online from one reward while "
            "the uniform log is replayed; the value is the mean of the measured reward over "
            "the rows where its choice matched the logged arm (Li et al. 2011)."
        )
        replay_rows = []
        signals = uniform.scored_signals()
        try:
            for learn in signals:
                for measure in signals:
                    policy = ThompsonSampling([NamedArm(a) for a in arms], seed=seed)
                    r = replay_estimate(uniform, policy, learn_from=learn, measure=measure)
                    replay_rows.append(
                        [learn, measure, _num(r.value, 3), _num(r.se, 3), f"{r.matches}/{r.n}"]
                    )
        except InvalidArgumentError as exc:
            notes.append(f"replay left out: {exc}")
            replay_rows = []
        if replay_rows:
            doc.table(["learns from", "measured", "value", "SE", "matched"], replay_rows)
        doc.heading(3, "Counterfactual reward design")
        doc.paragraph(
            "From the uniform log, scored under every reward: the value of always playing "
            "each arm (SNIPS, 95% bootstrap interval), the posterior probability that it is "
            "best, and the arm each reward would favour."
        )
        try:
            design = reward_design(table, n_bootstrap=n_bootstrap, seed=seed)
        except InvalidArgumentError as exc:
            notes.append(f"counterfactual reward design left out: {exc}")
            design = []
        design_rows = []
        for d in design:
            for arm in arms:
                if arm in d.values:
                    mark = "favoured" if arm == d.favoured else ""
                    design_rows.append(
                        [
                            d.signal,
                            arm,
                            _estimate(d.values[arm]),
                            _num(d.prob_best.get(arm, math.nan), 3),
                            mark,
                        ]
                    )
        doc.table(["Reward", "Arm", "value (always this arm)", "P(best)", ""], design_rows)

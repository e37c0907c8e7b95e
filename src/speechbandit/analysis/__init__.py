"""Study analysis: from a deployment log to the paper's tables, figures, GLMs and more.

The input is an interaction table (:mod:`.interaction_table`); the parts are
Table 2 (:mod:`.table2`, shared with the simulator) and Appendix Table A1
(:mod:`.table_a1`), posterior summaries (:mod:`.posterior`), GLMs with
separation handled and Firth's regression (:mod:`.glm`, extra ``analysis``),
inter-coder agreement (:mod:`.agreement`, extra ``analysis``), off-policy
evaluation (:mod:`.ope`), figures (:mod:`.figures`, extra ``plot``) and the
report tying them together (:mod:`.report`; CLI ``speechbandit report INPUT
--out DIR``).

Every name below is imported on first use, so ``import speechbandit.analysis``
loads neither pandas, statsmodels nor matplotlib (nor the analysis modules
themselves) until a function needs them.

Examples
--------
>>> from speechbandit.analysis import InteractionTable, table2_from_log
>>> table = InteractionTable.from_rows(
...     [{"arm": "NC", "phase": "bandit", "condition": "R_c", "R_c": 1}])
>>> table2_from_log(table)[0].success_rate_pct
100.0
"""

from __future__ import annotations

import importlib
import warnings
from typing import TYPE_CHECKING, Any

from ..errors import _renamed

# Imported at once (it is cheap: statsmodels comes only when a kappa is computed), so that
# the function ``agreement`` and not the module of that name is ``speechbandit.analysis.agreement``.
from .agreement import (
    Agreement,
    SourceAgreement,
    agreement,
    cohen_kappa,
    fleiss_kappa,
    read_codes,
    transcript_agreement,
)

if TYPE_CHECKING:  # pragma: no cover - the names, for type checkers and IDEs
    from .contextual_ope import (
        BestArmPerContext,
        ContextualPolicy,
        PolicyValue,
        evaluate_factories,
        row_context,
    )
    from .glm import (
        PAPER_BASELINES,
        PAPER_FORMULA,
        SEPARATION_RULE,
        FirthFit,
        GLMResult,
        GLMTerm,
        Separation,
        aliased_columns,
        detect_separation,
        firth_logit,
        fit_glm,
        fit_logit,
    )
    from .interaction_table import (
        CONDITIONS,
        PHASES,
        REWARD_SIGNALS,
        Interaction,
        InteractionTable,
        read_interactions,
    )
    from .ope import (
        Estimate,
        OPEResult,
        ReplayResult,
        RewardDesignRow,
        TargetPolicy,
        always_target,
        bootstrap_estimates,
        evaluate_policy,
        replay_estimate,
        reward_design,
        reward_model,
        thompson_target,
        uniform_target,
    )
    from .posterior import (
        ArmPosterior,
        PosteriorSummary,
        arm_counts,
        expected_maximum,
        posterior_summary,
        summarize_counts,
    )
    from .report import Report, write_report
    from .table2 import (
        Table2Row,
        percent,
        table2_csv,
        table2_from_log,
        table2_latex,
        table2_markdown,
        table2_rows,
    )
    from .table_a1 import (
        ComparisonRow,
        comparison_csv,
        comparison_latex,
        comparison_markdown,
        uniform_comparison,
    )
    from .thresholds import PAPER_THRESHOLD, ThresholdRow, rating_thresholds

#: Submodule -> the public names it defines (imported on first use).
_MODULES: dict[str, str] = {
    "contextual_ope": "BestArmPerContext ContextualPolicy PolicyValue evaluate_factories "
    "row_context",
    "glm": "PAPER_BASELINES PAPER_FORMULA SEPARATION_RULE FirthFit GLMResult GLMTerm "
    "Separation aliased_columns detect_separation firth_logit fit_glm fit_logit",
    "interaction_table": "CONDITIONS PHASES REWARD_SIGNALS Interaction InteractionTable "
    "read_interactions",
    "ope": "Estimate OPEResult ReplayResult RewardDesignRow TargetPolicy always_target "
    "bootstrap_estimates evaluate_policy replay_estimate reward_design reward_model "
    "thompson_target uniform_target",
    "posterior": "ArmPosterior PosteriorSummary arm_counts expected_maximum posterior_summary "
    "summarize_counts",
    "report": "Report write_report",
    "table2": "Table2Row percent table2_csv table2_from_log table2_latex table2_markdown "
    "table2_rows",
    "table_a1": "ComparisonRow comparison_csv comparison_latex comparison_markdown "
    "uniform_comparison",
    "thresholds": "PAPER_THRESHOLD ThresholdRow rating_thresholds",
}
#: Public name -> the submodule that defines it.
_SOURCES: dict[str, str] = {
    name: module for module, names in _MODULES.items() for name in names.split()
}

#: Old names, kept one release with a DeprecationWarning -> their replacements in .table2.
_DEPRECATED: dict[str, str] = {
    "DescriptiveRow": "Table2Row",
    "descriptive_table": "table2_from_log",
    "descriptive_csv": "table2_csv",
    "descriptive_markdown": "table2_markdown",
    "descriptive_latex": "table2_latex",
}

__all__ = [
    "CONDITIONS",
    "PAPER_BASELINES",
    "PAPER_FORMULA",
    "PAPER_THRESHOLD",
    "PHASES",
    "REWARD_SIGNALS",
    "SEPARATION_RULE",
    "Agreement",
    "ArmPosterior",
    "BestArmPerContext",
    "ComparisonRow",
    "ContextualPolicy",
    "Estimate",
    "FirthFit",
    "GLMResult",
    "GLMTerm",
    "Interaction",
    "InteractionTable",
    "OPEResult",
    "PolicyValue",
    "PosteriorSummary",
    "ReplayResult",
    "Report",
    "RewardDesignRow",
    "Separation",
    "SourceAgreement",
    "Table2Row",
    "TargetPolicy",
    "ThresholdRow",
    "agreement",
    "aliased_columns",
    "always_target",
    "arm_counts",
    "bootstrap_estimates",
    "cohen_kappa",
    "detect_separation",
    "comparison_csv",
    "comparison_latex",
    "comparison_markdown",
    "evaluate_factories",
    "evaluate_policy",
    "expected_maximum",
    "firth_logit",
    "fit_glm",
    "fit_logit",
    "fleiss_kappa",
    "percent",
    "posterior_summary",
    "rating_thresholds",
    "read_codes",
    "read_interactions",
    "replay_estimate",
    "reward_design",
    "reward_model",
    "row_context",
    "summarize_counts",
    "table2_csv",
    "table2_from_log",
    "table2_latex",
    "table2_markdown",
    "table2_rows",
    "thompson_target",
    "transcript_agreement",
    "uniform_comparison",
    "uniform_target",
    "write_report",
]


def __getattr__(name: str) -> Any:
    source = _SOURCES.get(name)
    if source is None:
        if name in _DEPRECATED:
            warnings.warn(
                f"speechbandit.analysis.{name} is deprecated; "
                f"use speechbandit.analysis.{_DEPRECATED[name]}",
                DeprecationWarning,
                stacklevel=2,
            )
            from . import table2 as module

            return getattr(module, _DEPRECATED[name])
        if name == "replay":  # renamed: the ledger's replay() rebuilds a policy
            warnings.warn(
                "speechbandit.analysis.replay is deprecated and will be removed in the next"
                " release: use speechbandit.analysis.replay_estimate",
                DeprecationWarning,
                stacklevel=2,
            )
            from .ope import replay_estimate

            return replay_estimate
        return _renamed(__name__, "InteractionTableError")(name)
    value = getattr(importlib.import_module(f".{source}", __name__), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))

"""Study analysis: from a deployment log to the paper's tables, figures, GLMs and more.

The input is an interaction table (:mod:`.table`); the parts are the
descriptive tables (:mod:`.descriptive`), posterior summaries
(:mod:`.posterior`), GLMs with separation handled and Firth's regression
(:mod:`.glm`, extra ``analysis``), inter-coder agreement (:mod:`.agreement`,
extra ``analysis``), off-policy evaluation (:mod:`.ope`), figures
(:mod:`.figures`, extra ``plot``) and the report tying them together
(:mod:`.report`; CLI ``speechbandit report INPUT --out DIR``).

Examples
--------
>>> from speechbandit.analysis import InteractionTable, descriptive_table
>>> table = InteractionTable.from_rows(
...     [{"arm": "NC", "phase": "bandit", "condition": "R_c", "R_c": 1}])
>>> descriptive_table(table)[0].succ_rate_pct
100.0
"""

from __future__ import annotations

from .agreement import Agreement, agreement, cohen_kappa, fleiss_kappa, read_codes
from .descriptive import (
    ComparisonRow,
    DescriptiveRow,
    comparison_csv,
    comparison_latex,
    comparison_markdown,
    descriptive_csv,
    descriptive_latex,
    descriptive_markdown,
    descriptive_table,
    percent,
    uniform_comparison,
)
from .glm import (
    PAPER_BASELINES,
    PAPER_FORMULA,
    FirthFit,
    GLMResult,
    GLMTerm,
    aliased_columns,
    firth_logit,
    fit_glm,
    fit_logit,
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
    replay,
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
from .table import (
    CONDITIONS,
    PHASES,
    REWARD_SIGNALS,
    Interaction,
    InteractionTable,
    InteractionTableError,
    read_interactions,
)

__all__ = [
    "CONDITIONS",
    "PAPER_BASELINES",
    "PAPER_FORMULA",
    "PHASES",
    "REWARD_SIGNALS",
    "Agreement",
    "ArmPosterior",
    "ComparisonRow",
    "DescriptiveRow",
    "Estimate",
    "FirthFit",
    "GLMResult",
    "GLMTerm",
    "Interaction",
    "InteractionTable",
    "InteractionTableError",
    "OPEResult",
    "PosteriorSummary",
    "ReplayResult",
    "Report",
    "RewardDesignRow",
    "TargetPolicy",
    "agreement",
    "aliased_columns",
    "always_target",
    "arm_counts",
    "bootstrap_estimates",
    "cohen_kappa",
    "comparison_csv",
    "comparison_latex",
    "comparison_markdown",
    "descriptive_csv",
    "descriptive_latex",
    "descriptive_markdown",
    "descriptive_table",
    "evaluate_policy",
    "expected_maximum",
    "firth_logit",
    "fit_glm",
    "fit_logit",
    "fleiss_kappa",
    "percent",
    "posterior_summary",
    "read_codes",
    "read_interactions",
    "replay",
    "reward_design",
    "reward_model",
    "summarize_counts",
    "thompson_target",
    "uniform_comparison",
    "uniform_target",
    "write_report",
]

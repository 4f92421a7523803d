"""The run report: one self-contained report.html with the figures (PNG) and tables (CSV) beside it.

:func:`build_report` (``biofatigue report RUN_DIR --out DIR``). Pieces: paired statistics and
the noise rule (:mod:`biofatigue.report._stats`), gait-cycle curves
(:mod:`biofatigue.report._cycles`), learned stages (:mod:`biofatigue.report._learned`),
reference agreement (:mod:`biofatigue.report._reference`), synthesized motions
(:mod:`biofatigue.report._synthesized`), HTML (:mod:`biofatigue.report._html`).
"""

from biofatigue.report._build import Report, ReportOptions, build_report
from biofatigue.report._stats import bootstrap_se, paired_statistics, trial_noise

__all__ = ["Report", "ReportOptions", "bootstrap_se", "build_report", "paired_statistics", "trial_noise"]

"""Reports: statistics, figures and generated text from a study's stored runs.

``duavnet report RESULTS_DIR`` reads the runs of a study (see
:mod:`duavnet.study`) with pandas and writes ``report.md``, a self-contained
``report.html`` (figures embedded as base64 PNG), ``figures/*.png`` and
``summary.csv``. Every sentence that states a result is generated from the
numbers by the rules in this module (documented in ``docs/model.md``,
"Studies and reports"); nothing is hand-written.

Statistics:
    * mission time: over the successful runs of a point (a failed run has no
      mission time); mean with a two-sided 95 % confidence interval from the
      t distribution (``mean +- t(0.975, n-1) * s / sqrt(n)``) and the median;
    * success rate: successes over completed runs (runs that raised are
      counted apart as "failed runs"), with a 95 % Wilson score interval;
    * trend of a metric along a sweep: ordinary least squares over the runs,
      slope with a 95 % t confidence interval;
    * normality of mission time at the default point: Anderson-Darling
      statistic and a Monte Carlo p-value (fixed seed, 9999 samples).
"""

from duavnet.report.build import _sensed_points, build_report
from duavnet.report.constants import (
    AD_SAMPLES,
    AD_SEED,
    CONFIDENCE,
    FAIL_RATE,
    FLAT_FRACTION,
    VERDICT_SUCCESS_POINTS,
    VERDICT_TIME_FACTOR,
)
from duavnet.report.document import Doc, md_escape
from duavnet.report.provenance import (
    REPORT_FILES,
    check_default_out,
    check_own_out,
    report_source,
    written_from,
)
from duavnet.report.statistics import Slope, anderson_normal, mean_ci, slope_test, wilson
from duavnet.report.tables import (
    _numeric,
    drop_causes,
    field_values,
    message_kinds,
    point_stats,
    sweep_rows,
    sweep_table,
)
from duavnet.report.verdicts import (
    _f,
    _x,
    ablation_sentences,
    check_claim,
    check_trend,
    comparison_sentence,
    resilience_verdict,
)
from duavnet.report.write import write_report

__all__ = [
    "AD_SAMPLES",
    "AD_SEED",
    "CONFIDENCE",
    "Doc",
    "FAIL_RATE",
    "FLAT_FRACTION",
    "REPORT_FILES",
    "Slope",
    "VERDICT_SUCCESS_POINTS",
    "VERDICT_TIME_FACTOR",
    "_f",
    "_numeric",
    "_sensed_points",
    "_x",
    "ablation_sentences",
    "anderson_normal",
    "build_report",
    "check_claim",
    "check_default_out",
    "check_own_out",
    "check_trend",
    "comparison_sentence",
    "drop_causes",
    "field_values",
    "md_escape",
    "mean_ci",
    "message_kinds",
    "point_stats",
    "report_source",
    "resilience_verdict",
    "slope_test",
    "sweep_rows",
    "sweep_table",
    "wilson",
    "write_report",
    "written_from",
]

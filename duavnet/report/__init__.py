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

# Names are loaded on first use (PEP 562): `duavnet report` pulls in pandas, while
# `duavnet run`, which builds the report subcommand's parser, must not (tests/test_startup.py).
_WHERE = {
    'AD_SAMPLES': 'duavnet.report.constants',
    'AD_SEED': 'duavnet.report.constants',
    'CONFIDENCE': 'duavnet.report.constants',
    'Doc': 'duavnet.report.document',
    'FAIL_RATE': 'duavnet.report.constants',
    'FLAT_FRACTION': 'duavnet.report.constants',
    'REPORT_FILES': 'duavnet.report.provenance',
    'Slope': 'duavnet.report.statistics',
    'VERDICT_SUCCESS_POINTS': 'duavnet.report.constants',
    'VERDICT_TIME_FACTOR': 'duavnet.report.constants',
    'ablation_sentences': 'duavnet.report.verdicts',
    'anderson_normal': 'duavnet.report.statistics',
    'build_report': 'duavnet.report.build',
    'check_claim': 'duavnet.report.verdicts',
    'check_default_out': 'duavnet.report.provenance',
    'check_own_out': 'duavnet.report.provenance',
    'check_trend': 'duavnet.report.trends',
    'comparison_sentence': 'duavnet.report.verdicts',
    'drop_causes': 'duavnet.report.tables',
    'field_values': 'duavnet.report.tables',
    'md_escape': 'duavnet.report.document',
    'mean_ci': 'duavnet.report.statistics',
    'message_kinds': 'duavnet.report.tables',
    'point_stats': 'duavnet.report.tables',
    'report_source': 'duavnet.report.provenance',
    'resilience_verdict': 'duavnet.report.resilience',
    'sensed_points': 'duavnet.report.points',
    'slope_test': 'duavnet.report.statistics',
    'sweep_rows': 'duavnet.report.tables',
    'sweep_table': 'duavnet.report.tables',
    'wilson': 'duavnet.report.statistics',
    'write_report': 'duavnet.report.write',
    'written_from': 'duavnet.report.provenance',
}


def __getattr__(name: str) -> object:
    """Import ``name`` from its module on first use."""
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(_WHERE[name]), name)
    globals()[name] = value
    return value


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
    "sensed_points",
    "slope_test",
    "sweep_rows",
    "sweep_table",
    "wilson",
    "write_report",
    "written_from",
]

"""The report's rule constants: confidence level, verdict thresholds, metric labels."""

from __future__ import annotations

CONFIDENCE = 0.95
#: Verdict rule of the resilience study: success within this many points of the baseline.
VERDICT_SUCCESS_POINTS = 10.0
#: Verdict rule of the resilience study: mean mission time within this factor above baseline.
VERDICT_TIME_FACTOR = 0.5
#: A point "fails" (paper's collision-threshold claims) below this success rate.
FAIL_RATE = 0.5
#: A sweep is "flat" if the fitted change over its range is below this fraction of the mean.
FLAT_FRACTION = 0.2
#: Monte Carlo samples of the Anderson-Darling p-value.
AD_SAMPLES = 9999
AD_SEED = 20170

_METRIC_LABELS = {
    "mission_time": ("mission time", "ticks"),
    "time_to_success": ("time to success (failed runs counted at the time limit)", "ticks"),
    "success": ("success rate", "percentage points"),
    "clusterless_end": ("clusterless dUAVs at the end", "dUAVs"),
    "restore_time_mean": ("mean time to restore balance", "ticks"),
    "messages_per_duav": ("messages sent per dUAV", "messages"),
}

#: Significance level of the report's tests (Fisher, Welch, slope CIs at CONFIDENCE).
SIGNIFICANCE = 0.05
#: Success "collapses" at a stress level below this rate (and significantly below baseline).
COLLAPSE_RATE = 0.5
#: Target of the revised model: the first point beyond a collision threshold succeeds at most
#: this often within the time limit (eps_d = 70, eps_m = 30).
NEAR_FAIL_MAX = 0.30
#: Target: one dUAV chasing alone succeeds at most this often.
LONE_MAX = 0.10
#: Target: with every message lost (clusterless dUAVs stand aside) success at most this ...
LOST_MAX = 0.30
#: ... or a median mission time at least this many times the networked baseline's.
LOST_TIME_FACTOR = 2.0
#: Target: clustering converges in at least this fraction of missions at Bernoulli loss 0.2.
CONVERGED_TARGET = 0.9
#: A neighbour timeout is acceptable if it gives at most this many false link breaks per
#: 1000 ticks per link (docs/model.md, "Loss and the neighbour timeout").
FALSE_BREAK_MAX = 0.1
#: The paper's Anderson-Darling p-value of the mission time at its default point (100 runs).
PAPER_AD_P = 0.247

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
    "success": ("success rate", "%"),
    "clusterless_end": ("clusterless dUAVs at the end", "dUAVs"),
    "restore_time_mean": ("mean time to restore balance", "ticks"),
    "messages_per_duav": ("messages sent per dUAV", "messages"),
}

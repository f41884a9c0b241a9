"""Statistics of a report: t intervals of means, Wilson intervals, OLS slopes, normality."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from duavnet.report.constants import AD_SAMPLES, AD_SEED, CONFIDENCE


# --------------------------------------------------------------------------- statistics
def mean_ci(values: Any, level: float = CONFIDENCE) -> tuple[float, float, float, int]:
    """Mean and t-distribution confidence interval of the finite values.

    Args:
        values: Numbers; NaN entries are ignored.
        level: Confidence level.

    Returns:
        ``(mean, low, high, n)``; the interval is NaN for fewer than 2 values.
    """
    from scipy import stats

    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    m = float(x.mean())
    if n < 2:
        return m, math.nan, math.nan, n
    half = float(stats.t.ppf(0.5 + level / 2, n - 1) * x.std(ddof=1) / math.sqrt(n))
    return m, m - half, m + half, n


def wilson(k: int, n: int, level: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``k / n``."""
    from scipy import stats

    if n == 0:
        return math.nan, math.nan
    z = float(stats.norm.ppf(0.5 + level / 2))
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, c - h), min(1.0, c + h)


def ci_sign(low: float, high: float) -> int:
    """+1 / -1 if the interval ``[low, high]`` excludes 0 on that side, else 0 (or undefined)."""
    if not math.isfinite(low):
        return 0
    return 1 if low > 0 else -1 if high < 0 else 0


@dataclass(frozen=True)
class Slope:
    """An OLS slope with its confidence interval.

    Attributes:
        slope: Fitted slope (metric unit per x unit).
        low: Lower CI bound.
        high: Upper CI bound.
        n: Number of (x, y) pairs.
        mean: Mean of y.
        span: ``max(x) - min(x)``.
    """

    slope: float
    low: float
    high: float
    n: int
    mean: float
    span: float

    @property
    def sign(self) -> int:
        """+1 / -1 if the CI excludes 0 on that side, else 0."""
        return ci_sign(self.low, self.high)

    @property
    def relative_change(self) -> float:
        """Fitted change over the x range as a fraction of the mean of y."""
        if not self.mean:
            return math.nan
        return self.slope * self.span / abs(self.mean)


def slope_test(x: Any, y: Any, level: float = CONFIDENCE) -> Slope:
    """OLS of ``y`` on ``x`` over the finite pairs, slope CI from the t distribution."""
    from scipy import stats

    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    n = int(x.size)
    if n < 3 or np.ptp(x) == 0:
        return Slope(math.nan, math.nan, math.nan, n, float(y.mean()) if n else math.nan,
                     float(np.ptp(x)) if n else math.nan)
    r = stats.linregress(x, y)
    half = float(stats.t.ppf(0.5 + level / 2, n - 2) * r.stderr)
    return Slope(float(r.slope), float(r.slope) - half, float(r.slope) + half, n,
                 float(y.mean()), float(np.ptp(x)))


def anderson_normal(values: Any) -> dict[str, float | str | int]:
    """Anderson-Darling normality test with a Monte Carlo p-value.

    Uses ``scipy.stats.anderson(x, "norm", method=MonteCarloMethod(...))``
    (SciPy >= 1.17) or ``scipy.stats.goodness_of_fit(norm, x, statistic="ad")``
    (older SciPy); both estimate mean and standard deviation from the sample and
    simulate the null distribution of the statistic with a fixed seed.

    Args:
        values: The sample (finite values are used).

    Returns:
        ``statistic``, ``pvalue``, ``n``, ``method``.
    """
    from scipy import stats

    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size < 8 or np.ptp(x) == 0:
        return {"statistic": math.nan, "pvalue": math.nan, "n": int(x.size),
                "method": "not computed (fewer than 8 distinct successful runs)"}
    rng = np.random.default_rng(AD_SEED)
    if hasattr(stats, "MonteCarloMethod"):
        try:
            res = stats.anderson(x, dist="norm",
                                 method=stats.MonteCarloMethod(n_resamples=AD_SAMPLES, rng=rng))
            return {"statistic": float(res.statistic), "pvalue": float(res.pvalue),
                    "n": int(x.size),
                    "method": f"scipy.stats.anderson, Monte Carlo p-value ({AD_SAMPLES} samples)"}
        except TypeError:
            pass
    res = stats.goodness_of_fit(stats.norm, x, statistic="ad", n_mc_samples=AD_SAMPLES,
                                random_state=rng)
    return {"statistic": float(res.statistic), "pvalue": float(res.pvalue), "n": int(x.size),
            "method": f"scipy.stats.goodness_of_fit, Monte Carlo p-value ({AD_SAMPLES} samples)"}


@dataclass(frozen=True)
class Difference:
    """A difference of two means ``b - a`` with its Welch confidence interval.

    Attributes:
        diff: ``mean(b) - mean(a)`` (the values' unit).
        low: Lower CI bound (NaN with fewer than 2 values on a side).
        high: Upper CI bound.
        n_a: Finite values of ``a``.
        n_b: Finite values of ``b``.
    """

    diff: float
    low: float
    high: float
    n_a: int
    n_b: int

    @property
    def sign(self) -> int:
        """+1 / -1 if the CI excludes 0 on that side, else 0."""
        return ci_sign(self.low, self.high)


def mean_difference(a: Any, b: Any, level: float = CONFIDENCE) -> Difference:
    """``mean(b) - mean(a)`` with a Welch t interval (unequal variances).

    The interval is ``d +- t(0.5 + level / 2, nu) * sqrt(s_a^2 / n_a + s_b^2 / n_b)``
    with the Welch-Satterthwaite degrees of freedom ``nu``.

    Args:
        a: The first sample (NaN ignored).
        b: The second sample (NaN ignored).
        level: Confidence level.
    """
    from scipy import stats

    x = np.asarray(a, dtype=float)
    y = np.asarray(b, dtype=float)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    na, nb = int(x.size), int(y.size)
    if not na or not nb:
        return Difference(math.nan, math.nan, math.nan, na, nb)
    d = float(y.mean() - x.mean())
    if na < 2 or nb < 2:
        return Difference(d, math.nan, math.nan, na, nb)
    va, vb = x.var(ddof=1) / na, y.var(ddof=1) / nb
    se2 = va + vb
    if se2 == 0:
        return Difference(d, d, d, na, nb)
    nu = se2 ** 2 / (va ** 2 / (na - 1) + vb ** 2 / (nb - 1))
    half = float(stats.t.ppf(0.5 + level / 2, nu) * math.sqrt(se2))
    return Difference(d, d - half, d + half, na, nb)


def fisher_less(k1: int, n1: int, k2: int, n2: int) -> float:
    """One-sided p-value of Fisher's exact test that rate ``k1 / n1`` is below ``k2 / n2``."""
    from scipy import stats

    if not n1 or not n2:
        return math.nan
    return float(stats.fisher_exact([[k1, n1 - k1], [k2, n2 - k2]],
                                    alternative="less").pvalue)

"""Range models: who can hear a transmission."""

from __future__ import annotations

import numpy as np

from duavnet.channels import RANGE_MODELS
from duavnet.channels.base import RangeModel


@RANGE_MODELS.register("unit_disk")
class UnitDisk(RangeModel):
    """Unit disk: received iff ``d <= channel.range``."""

    name = "unit_disk"
    deterministic = True

    def __init__(self, cfg, rng) -> None:  # noqa: D417
        super().__init__(cfg, rng)
        self.max_range = cfg.range

    def received(self, d: np.ndarray) -> np.ndarray:
        """Mask ``d <= range``."""
        return np.asarray(d) <= self.max_range

    def received_one(self, d: float) -> bool:
        """``d <= range``."""
        return d <= float(self.max_range)

    @property
    def threshold(self) -> float:  # type: ignore[override]
        """The range: received iff ``d <= threshold``."""
        return float(self.max_range)


#: Reception probability at ``max_range`` of :class:`LogDistance`.
LOG_DISTANCE_CUTOFF = 1e-3


@RANGE_MODELS.register("log_distance")
class LogDistance(RangeModel):
    """Log-distance path loss with log-normal shadowing.

    The received power falls by ``10 n log10(d)`` dB (``n`` =
    ``channel.pathloss_exponent``) and is perturbed by a zero-mean Gaussian in
    dB of standard deviation ``sigma`` = ``channel.shadowing_db``, drawn
    independently per reception. With the detection threshold placed so that
    half of the receptions at ``R`` = ``channel.range`` succeed, the reception
    probability at distance ``d`` is::

        P(d) = Phi(10 n log10(R / d) / sigma)

    ``max_range`` is the distance where ``P`` falls to
    :data:`LOG_DISTANCE_CUTOFF` (1e-3): ``R * 10**(-Phi^-1(1e-3) sigma / (10 n))``;
    nothing beyond it is ever received. ``sigma = 0`` is the unit disk of
    radius ``R``.
    """

    name = "log_distance"

    def __init__(self, cfg, rng) -> None:  # noqa: D417
        super().__init__(cfg, rng)
        self.r50 = cfg.range
        self.n = cfg.pathloss_exponent
        self.sigma = cfg.shadowing_db
        if self.sigma > 0:
            from scipy.special import ndtri  # here: scipy.special costs 0.3 s to import

            z = -float(ndtri(LOG_DISTANCE_CUTOFF))  # 3.09
            self.max_range = self.r50 * 10.0 ** (z * self.sigma / (10.0 * self.n))
        else:
            self.max_range = self.r50
        self.deterministic = self.sigma <= 0
        self.threshold = float(self.r50) if self.sigma <= 0 else None

    def probability(self, d: np.ndarray) -> np.ndarray:
        """Reception probability at distances ``d`` (u); 0 beyond ``max_range``."""
        d = np.asarray(d, dtype=float)
        if self.sigma <= 0:
            return (d <= self.r50).astype(float)
        with np.errstate(divide="ignore"):
            margin = 10.0 * self.n * np.log10(self.r50 / d)  # +inf at d = 0
        from scipy.special import ndtr

        p = ndtr(margin / self.sigma)
        return np.where(d <= self.max_range, p, 0.0)

    def received(self, d: np.ndarray) -> np.ndarray:
        """One Bernoulli(P(d)) draw per receiver (none when ``sigma = 0``)."""
        d = np.asarray(d, dtype=float)
        if self.sigma <= 0:
            return d <= self.r50
        return self.rng.random(d.shape) < self.probability(d)

"""Per-run random streams.

A run owns one root :class:`numpy.random.SeedSequence`; it is split with
``SeedSequence.spawn`` into named, independent streams so that, for example,
changing the loss model does not change the deployment. New streams are only
ever appended to :data:`STREAMS`, which keeps existing streams stable.
"""

from __future__ import annotations

import numpy as np

STREAMS: tuple[str, ...] = (
    "deployment",
    "wobble",
    "channel",
    "faults",
    "monitor",
    "protocol",
    "muav",
    "intruders",
)
#: What an intruder other than intruder 0 draws from its own streams
#: (:meth:`RunRandom.intruder`); intruder 0 uses ``muav`` and ``monitor``.
INTRUDER_STREAMS: tuple[str, ...] = ("muav", "monitor", "start")


class RunRandom:
    """The named random streams of one run.

    Args:
        seed: Root seed (int) or a SeedSequence.

    Attributes:
        seed_seq: The root SeedSequence.
    """

    def __init__(self, seed: int | np.random.SeedSequence) -> None:
        self.seed_seq = (
            seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        )
        children = self.seed_seq.spawn(len(STREAMS))
        self._seqs = dict(zip(STREAMS, children, strict=True))
        self._streams = {
            name: np.random.Generator(np.random.PCG64(ss))
            for name, ss in zip(STREAMS, children, strict=True)
        }

    def intruder(self, j: int, what: str) -> np.random.Generator:
        """The ``what`` stream of intruder ``j`` (``muav.count > 1``).

        Intruder 0 has the run's ``muav`` and ``monitor`` streams (so one intruder
        draws what the single mUAV drew) and draws no start. Intruder ``j >= 1``
        has children of the ``intruders`` stream's SeedSequence with the spawn key
        ``(j, INTRUDER_STREAMS.index(what))``: independent of every other stream,
        the same whatever the intruder count and call order.
        """
        if j == 0 and what in ("muav", "monitor"):
            return self._streams[what]
        base = self._seqs["intruders"]
        ss = np.random.SeedSequence(base.entropy, spawn_key=(*base.spawn_key, j,
                                                             INTRUDER_STREAMS.index(what)))
        return np.random.Generator(np.random.PCG64(ss))

    def __getitem__(self, name: str) -> np.random.Generator:
        return self._streams[name]

    @property
    def deployment(self) -> np.random.Generator:
        """Initial positions."""
        return self._streams["deployment"]

    @property
    def wobble(self) -> np.random.Generator:
        """Wobble noise tables."""
        return self._streams["wobble"]

    @property
    def channel(self) -> np.random.Generator:
        """Loss, reception and jitter draws."""
        return self._streams["channel"]

    @property
    def faults(self) -> np.random.Generator:
        """Randomised faults."""
        return self._streams["faults"]

    @property
    def monitor(self) -> np.random.Generator:
        """Monitor noise."""
        return self._streams["monitor"]

    @property
    def protocol(self) -> np.random.Generator:
        """Beacon phases, back-off jitter."""
        return self._streams["protocol"]

    @property
    def muav(self) -> np.random.Generator:
        """MUAV behaviour draws."""
        return self._streams["muav"]


def as_generator(seed: int | np.random.Generator | None) -> np.random.Generator:
    """Accept a Generator or an int seed (networkx style)."""
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(seed)

"""Loss models: which transmissions are lost on a link."""

from __future__ import annotations

import numpy as np

from duavnet.channels import LOSS_MODELS
from duavnet.channels.base import LossModel


@LOSS_MODELS.register("none")
class NoLoss(LossModel):
    """A reliable channel (the paper's assumption)."""

    name = "none"
    never = True

    def lost(self, src: int, dst: np.ndarray, t: float) -> np.ndarray:
        """Nothing is lost."""
        return np.zeros(len(dst), dtype=bool)


@LOSS_MODELS.register("bernoulli")
class BernoulliLoss(LossModel):
    """Each message on each link is lost independently with ``channel.loss_p``."""

    name = "bernoulli"

    def __init__(self, cfg, rng) -> None:  # noqa: D417
        super().__init__(cfg, rng)
        self.never = cfg.loss_p <= 0.0

    def lost(self, src: int, dst: np.ndarray, t: float) -> np.ndarray:
        """Independent Bernoulli(p) draws, one per receiver."""
        p = self.cfg.loss_p
        if p <= 0.0:
            return np.zeros(len(dst), dtype=bool)
        return self.rng.random(len(dst)) < p


@LOSS_MODELS.register("gilbert_elliott")
class GilbertElliottLoss(LossModel):
    """Two-state bursty loss (Gilbert-Elliott), one Markov chain per directed link.

    Each directed link ``src -> dst`` is in a good or a bad state. A message on
    the link is lost with ``channel.ge_loss_good`` or ``channel.ge_loss_bad``
    according to the current state; then the state moves on once (good -> bad
    with ``channel.ge_p_good_to_bad``, bad -> good with
    ``channel.ge_p_bad_to_good``). A link's chain advances only when a message
    is sent on it, so the parameters are per message, not per tick.

    A link starts, at its first message, in the stationary distribution:
    bad with probability ``pi_bad = p_gb / (p_gb + p_bg)`` (good if both
    transition probabilities are 0). The long-run loss rate is then
    ``pi_good * loss_good + pi_bad * loss_bad`` from the first message on, and
    with ``loss_good = 0``, ``loss_bad = 1`` the mean loss burst is ``1 / p_bg``
    messages.

    State is a dense ``int8`` matrix over node ids (0 = unused, 1 = good,
    2 = bad), grown on demand: one byte per directed link.
    """

    name = "gilbert_elliott"

    _UNUSED, _GOOD, _BAD = 0, 1, 2

    def __init__(self, cfg, rng) -> None:  # noqa: D417
        super().__init__(cfg, rng)
        self.p_gb = cfg.ge_p_good_to_bad
        self.p_bg = cfg.ge_p_bad_to_good
        total = self.p_gb + self.p_bg
        self.pi_bad = self.p_gb / total if total > 0 else 0.0
        self._state = np.zeros((0, 0), dtype=np.int8)

    def _grow(self, need: int) -> None:
        old = self._state
        size = max(need, 2 * old.shape[0], 8)
        new = np.zeros((size, size), dtype=np.int8)
        new[: old.shape[0], : old.shape[1]] = old
        self._state = new

    def lost(self, src: int, dst: np.ndarray, t: float) -> np.ndarray:
        """Loss draws for ``src -> dst[i]``, advancing each link's chain once.

        Args:
            src: Sender id.
            dst: Receiver ids (distinct), shape ``(k,)``.
            t: Send time (tick); unused, the chain is clocked by messages.

        Returns:
            Boolean mask of lost messages, shape ``(k,)``.
        """
        dst = np.asarray(dst, dtype=np.int64)
        k = len(dst)
        if k == 0:
            return np.zeros(0, dtype=bool)
        need = max(int(src), int(dst.max())) + 1
        if need > self._state.shape[0]:
            self._grow(need)
        row = self._state[src]
        s = row[dst]
        # three uniforms per receiver: initial state, loss, transition
        u = self.rng.random((3, k))
        fresh = s == self._UNUSED
        if fresh.any():
            s = np.where(fresh, np.where(u[0] < self.pi_bad, self._BAD, self._GOOD), s)
        bad = s == self._BAD
        cfg = self.cfg
        lost = u[1] < np.where(bad, cfg.ge_loss_bad, cfg.ge_loss_good)
        flip = u[2] < np.where(bad, self.p_bg, self.p_gb)
        bad ^= flip
        row[dst] = np.where(bad, self._BAD, self._GOOD)
        return lost

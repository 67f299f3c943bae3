"""The reference points a sample's NLP needs (`ReferenceRows`), evaluated for a block of the
loop's samples at once: the closed loop asks at t = k T for k T + T, ..., k T + Np T, and one
call of ``position_at`` per sample costs more than the points (~8 us for a polyline)."""

from __future__ import annotations

import numpy as np

from mjnmpc.world.paths import PathReference, Reference
from mjnmpc.world.trajectory import TrajectoryReference

__all__ = ["BLOCK", "ReferenceRows"]

BLOCK = 32  # samples whose rows are evaluated at once

# the references whose position_at evaluates each time on its own (element by element:
# searchsorted, IEEE arithmetic, a spline's interval search), so that a point is the same
# number evaluated in a block or alone; anything else is evaluated one sample at a time
_POINTWISE = (PathReference, TrajectoryReference)


class ReferenceRows:
    """``reference.position_at(t + ahead)`` (Np, 3) [m] for a sample at ``t`` [s].

    When ``t`` is the loop's sample clock ``k * period`` (`mjnmpc.sim.recorder.Recorder.t`:
    one product) the rows come from a block of `BLOCK` samples from k on, evaluated in one
    call: the same numbers, since the times ``k * period + ahead`` are the same sums and a
    pointwise reference evaluates each alone. Other times, and other references, are
    evaluated as they come. The rows are read only (a view of the block).

    Args:
        reference: The task's reference.
        period: The controller's period T [s].
        ahead: (Np,) the prediction steps' offsets from the sample's time [s].
    """

    def __init__(self, reference: Reference, period: float, ahead: np.ndarray) -> None:
        self.reference = reference
        self.period = float(period)
        self.ahead = ahead
        self._blocks = type(reference) in _POINTWISE and self.period > 0
        self._k0 = 0
        self._t: np.ndarray = np.empty(0)  # the block's sample times
        self._rows: np.ndarray = np.empty((0, len(ahead), 3))
        if self._blocks:  # the run's first block, at reset (start-up, not the first sample)
            self._fill(0)

    def at(self, t: float) -> np.ndarray:
        """The reference at ``t + ahead`` (Np, 3) [m]."""
        if self._blocks:
            k = round(t / self.period)
            i = k - self._k0
            if 0 <= i < len(self._t) and self._t[i] == t:
                return self._rows[i]
            if k >= 0 and k * self.period == t:  # on the sample clock: a new block from k
                self._fill(k)
                return self._rows[0]
        return self.reference.position_at(t + self.ahead)

    def _fill(self, k: int) -> None:
        ts = np.arange(k, k + BLOCK) * self.period  # as the loop's np.arange(n) * period
        rows = self.reference.position_at((ts[:, None] + self.ahead).ravel())
        self._rows = rows.reshape(BLOCK, len(self.ahead), 3)
        self._rows.flags.writeable = False
        self._k0, self._t = k, ts

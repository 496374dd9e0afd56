"""The network model: the paper's perfect broadcasts, or broadcasts with faults.

Without :class:`Faults` a broadcast reaches every neighbour at once (the paper's setting).
With them, each broadcast may be dropped on each link with probability ``loss``, delivered
``delay_steps`` later (fixed, or uniform in a range), and its values quantised to a grid of
step ``quantum``; receivers use the last value that arrived. The broadcasts at t = 0
initialise every link and are delivered reliably. Draws are counter-based and seeded: the
fate of the message that agent j sends on edge e at step s depends only on ``(seed, s, e)``
(:func:`robots_nash.sim.phases.fault_uniform`). The network state itself lives in the one
loop (:class:`robots_nash.sim.forms.Net`; sending and delivering in
:mod:`robots_nash.sim.phases`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

__all__ = ["Faults"]


@dataclass(frozen=True)
class Faults:
    """Communication faults (all off by default).

    Parameters
    ----------
    loss : float
        Probability in [0, 1) that a broadcast is lost on a given link.
    delay_steps : int or (int, int)
        Delivery delay in steps: fixed, or uniform on the closed range, per message and link.
    quantum : float
        Broadcast values are rounded to multiples of ``quantum`` (0: no quantisation).
    seed : int
        Seed of the loss / delay draws.
    """

    loss: float = 0.0
    delay_steps: int | tuple[int, int] = 0
    quantum: float = 0.0
    seed: int = 0

    def __post_init__(self):
        if not (0.0 <= self.loss < 1.0):
            raise ParameterError("loss", "a probability in [0, 1)", self.loss)
        d = self.delay_steps
        lo, hi = (d, d) if np.isscalar(d) else tuple(d)
        if int(lo) != lo or int(hi) != hi or not (0 <= lo <= hi):
            raise ParameterError("delay_steps", "an integer >= 0 or a range (low, high) of them", d)
        if not (np.isfinite(self.quantum) and self.quantum >= 0):
            raise ParameterError("quantum", "a finite number >= 0", self.quantum)

    @property
    def active(self) -> bool:
        d = self.delay_steps
        return self.loss > 0 or self.quantum > 0 or (d != 0 and d != (0, 0))

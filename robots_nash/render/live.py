"""The overlay state of a live simulation, for the viewer (``robots-nash watch``).

:class:`LiveTrail` keeps a ring buffer of recent positions on the same time grid as the video's
:class:`~robots_nash.render.plan.Plan` and the start time of each robot's newest broadcast; the
viewer reads ``sim.current_edges`` once per frame and :class:`LinkAges` dates the links that
formed since the frame before.
"""
from __future__ import annotations

import math

import numpy as np

from .shapes import OverlayFrame, trail_segments

__all__ = ["LinkAges", "LiveTrail"]


class LiveTrail:
    """The overlay state of a running simulation: recent positions and newest broadcasts.

    Positions are kept on the same global time grid as :class:`Plan`'s (a point each time the
    simulated time passes a multiple of ``trail_sim_s / trail_segments(N)``) in a ring buffer of
    the last ``M`` points; a robot's flash starts when its broadcast count rises.

    Parameters
    ----------
    n_agents : int
    trail_sim_s : float
        Trail length in simulated seconds (0: no trail).
    flash_sim_s : float
        Flash duration in simulated seconds (may be changed later, e.g. with the speed).
    """

    def __init__(self, n_agents: int, *, trail_sim_s: float, flash_sim_s: float):
        self.N = int(n_agents)
        self.trail_sim_s, self.flash_sim_s = float(trail_sim_s), float(flash_sim_s)
        n_seg = trail_segments(self.N) if self.trail_sim_s > 0 else 0
        self.M = n_seg + 1 if n_seg else 0
        self.delta = self.trail_sim_s / n_seg if n_seg else math.inf
        self.points = np.zeros((self.N, self.M, 3))
        self.times = np.full(self.M, np.nan)
        self.flash_t = np.full(self.N, -np.inf)
        self._counts = np.zeros(self.N, dtype=np.int64)
        self._next_j = 0

    def reset(self, t: float, robots: np.ndarray, broadcasts: np.ndarray | None = None) -> None:
        """Forget everything: the trail starts at ``robots`` (N, 3) at time ``t``; no flash."""
        self.times[:] = np.nan
        self.flash_t[:] = -np.inf
        self._counts = (np.zeros(self.N, dtype=np.int64) if broadcasts is None
                        else np.asarray(broadcasts, dtype=np.int64).copy())
        self._next_j = int(math.floor(t / self.delta + 1e-9)) if self.M else 0
        self.observe(t, robots, None)

    def observe(self, t: float, robots: np.ndarray, broadcasts: np.ndarray | None) -> None:
        """Record the state at simulated time ``t``: robots (N, 3) world positions and the
        cumulative broadcasts per agent (N,) (None: no change)."""
        if self.M and t >= self._next_j * self.delta - 1e-9 * self.delta:
            self.points[:, :-1] = self.points[:, 1:]
            self.times[:-1] = self.times[1:]
            self.points[:, -1] = robots
            self.times[-1] = t
            self._next_j = int(math.floor(t / self.delta + 1e-9)) + 1
        if broadcasts is not None:
            b = np.asarray(broadcasts, dtype=np.int64)
            self.flash_t[b > self._counts] = t
            self._counts = b.copy()

    def frame(self, t: float, robots: np.ndarray, glow: bool = False) -> OverlayFrame:
        """The :class:`OverlayFrame` at time ``t`` with the robots at ``robots`` (N, 3)."""
        dur = max(self.flash_sim_s, 1e-12)
        flash = np.clip(1 - (t - self.flash_t) / dur, 0.0, 1.0) if not glow else np.zeros(self.N)
        return OverlayFrame(float(t), np.asarray(robots, float), self.points.copy(), self.times.copy(), flash,
                            bool(glow))


class LinkAges:
    """When each link of a live simulation's changing graph formed, for the viewer's highlight.

    Each displayed frame passes the edges current now (``sim.current_edges``, read once); a link
    not present at the previous call is dated now. Links that form and break between two calls
    are not seen (the viewer shows what is current at its frames).

    Parameters
    ----------
    n_agents : int
    new_sim_s : float
        A link is highlighted for this many simulated seconds after it formed (0: never; may be
        changed later, e.g. with the speed).
    """

    def __init__(self, n_agents: int, *, new_sim_s: float):
        self.N, self.new_sim_s = int(n_agents), float(new_sim_s)
        self._keys = np.zeros(0, dtype=np.int64)
        self._born = np.zeros(0)

    def reset(self, edges: np.ndarray | None = None) -> None:
        """Forget every date; ``edges`` (M, 2), the links present at the start, count as old."""
        self._keys, self._born = np.zeros(0, dtype=np.int64), np.zeros(0)
        if edges is not None:
            self.observe(-np.inf, edges)

    def observe(self, t: float, edges: np.ndarray) -> np.ndarray:
        """The newness (M,) in [0, 1] of each row of ``edges`` (M, 2) at simulated time ``t``:
        1 for a link that formed now, falling to 0 over ``new_sim_s``."""
        e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        keys = np.minimum(e[:, 0], e[:, 1]) * self.N + np.maximum(e[:, 0], e[:, 1])
        q = np.minimum(np.searchsorted(self._keys, keys), max(len(self._keys) - 1, 0))
        known = (self._keys[q] == keys) if len(self._keys) else np.zeros(len(keys), dtype=bool)
        born = np.where(known, self._born[q] if len(self._keys) else 0.0, t)
        order = np.argsort(keys, kind="stable")
        self._keys, self._born = keys[order], born[order]
        if self.new_sim_s <= 0 or not np.isfinite(t):
            return np.zeros(len(keys))
        with np.errstate(invalid="ignore"):
            return np.nan_to_num(np.clip(1.0 - (t - born) / self.new_sim_s, 0.0, 1.0))


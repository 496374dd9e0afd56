"""A run's data at the frame times: interpolated strategies, world points and broadcast counts.

The video's plan (:class:`robots_nash.render.plan.Plan`) and the panel
(:class:`robots_nash.render.panel.Compositor`) both read the record through these, so the
picture and the readout agree frame for frame.
"""
from __future__ import annotations

import numpy as np

from ..sim.record import EventLog

__all__ = ["broadcast_counts", "interp", "world_points"]


def interp(times: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``values`` (T, ...) at times ``t`` (F,) s, clamped at both ends;
    ``times`` (T,) s non-decreasing. Returns (F, ...)."""
    T = len(times)
    if T == 1:
        return np.repeat(values[:1], len(t), axis=0)
    idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, T - 2)
    t0, t1 = times[idx], times[idx + 1]
    span = t1 - t0
    w = np.clip(np.divide(t - t0, span, out=np.zeros_like(t), where=span > 0), 0.0, 1.0)
    w = w.reshape((-1,) + (1,) * (values.ndim - 1))
    return values[idx] * (1 - w) + values[idx + 1] * w


def world_points(scene, X: np.ndarray) -> np.ndarray:
    """(..., N, n) strategies -> (..., N, 3) world points (m), as :meth:`SceneInfo.world_positions`
    (``dim == 1``: robot i on rail i)."""
    q = scene.scale * X + scene.offset
    if scene.dim == 1:
        y = np.broadcast_to(scene.rail_y_m, q.shape[:-1])
        xy = np.stack([q[..., 0], y], axis=-1)
    else:
        xy = q
    z = np.full(q.shape[:-1] + (1,), scene.z_m)
    return np.concatenate([xy, z], axis=-1)


def broadcast_counts(events: EventLog | None, t: np.ndarray, N: int) -> np.ndarray:
    """Cumulative broadcasts after t = 0 of all ``N`` agents at each time ``t`` (F,) s (as
    ``EventLog.until``); (F,) int64."""
    if events is None:
        return np.zeros(len(t), dtype=np.int64)
    if events.every_step:
        steps = np.minimum(events.n_steps, np.floor(t / events.dt_s + 1e-9)).astype(np.int64)
        return N * steps
    ts = np.sort(np.asarray(events.times_s, dtype=float))
    return np.searchsorted(ts, t + 1e-12, side="right").astype(np.int64)

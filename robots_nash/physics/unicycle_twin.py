"""The ideal twin of the wheeled robots: exact unicycles steered at their look-ahead points, no MuJoCo.

State ``P = (X, Y, th)`` (m, rad), ``V = (X', Y', w)`` with ``(X', Y') = v (cos th, sin th)`` (no
sideways motion). The loop writes ``U = (v', w')`` for the rule's ``u`` (``MAP_LOOKAHEAD``) and calls
:data:`~robots_nash.physics.wheel_step.twin_step`, one classical RK4 step of length ``dt`` in which
``(v', w')`` is recomputed from the held ``u`` at every stage: the look-ahead point then follows
``p'' = u`` exactly in continuous time, and the twin agrees with the point mass (whose zero-order hold
is exact) to RK4's error. Selected by ``simulation.plant = "ideal"`` with ``plant.robot = "diff_drive"``.
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..sim.plant import MAP_LOOKAHEAD, PlantForm, c_step_form, check_state_shape, lookahead_actuation, strategies
from . import wheel_step as ws
from .wheels import WheelGeometry, geometry_from_options, geometry_problems, headings

__all__ = ["UnicycleTwin"]


class UnicycleTwin:
    """N exact unicycles (:class:`~robots_nash.sim.plant.Plant`); strategies are the look-ahead points.

    Parameters
    ----------
    n_agents : int
    geometry : WheelGeometry
        Its ``lookahead_m`` and headings are used (the twin has no wheels, mass or limits).
    dt_s : float
        The step (s) of the loop that steps it (one RK4 step each).
    scale : float
        Metres per strategy unit.
    offset : (2,) array, optional
        Metres: ``p = scale x + offset``.
    """

    def __init__(self, n_agents: int, geometry: WheelGeometry, dt_s: float, scale: float = 1.0,
                 offset: np.ndarray | None = None):
        if not (np.isfinite(dt_s) and dt_s > 0):
            raise ParameterError("dt_s", "finite > 0", dt_s)
        self.n_agents, self.dim, self.geometry, self.dt_s = int(n_agents), 2, geometry, float(dt_s)
        self.scale = float(scale)
        self.offset = np.zeros(2) if offset is None else np.broadcast_to(np.asarray(offset, float), (2,)).copy()
        N = self.n_agents
        self.P, self.V, self.U = np.zeros((N, 3)), np.zeros((N, 3)), np.zeros((N, 2))
        self.ints = np.zeros(len(ws.TWIN_I_FIELDS), dtype=np.int64)
        self.ints[:4] = ws.address(self.P), ws.address(self.V), ws.address(self.U), N
        self.floats = np.array([geometry.lookahead_m, self.dt_s, self.scale, geometry.wheel_radius_m,
                                geometry.half_axle_m])
        self._body = ws.BodyRecord(self.ints, ws.TWIN_I_FIELDS.index(ws.REC_FIELDS[0]), N)
        self.headings0 = headings(geometry, N)
        self.time_s = 0.0
        self._step = None

    @classmethod
    def from_scenario(cls, n_agents: int, dim: int, options: object, dt_s: float) -> UnicycleTwin:
        """The twin of a ``[plant]`` table (``robot = "diff_drive"``; ParameterError naming a bad field)."""
        if dim != 2:
            raise ParameterError("dim", "2 (wheeled robots move in the plane)", dim)
        g = geometry_from_options(options)
        for field, expected, got in geometry_problems(g, n_agents):
            raise ParameterError(field, expected, got)
        return cls(n_agents, g, dt_s, getattr(options, "scale", 1.0), getattr(options, "offset", None))

    def reset(self, x0: np.ndarray, v0: np.ndarray) -> None:
        """Look-ahead points at ``x0`` moving at ``v0`` (N, 2, strategy units), initial headings; time 0."""
        x0 = check_state_shape("x0", x0, self.n_agents, 2)
        v0 = check_state_shape("v0", v0, self.n_agents, 2)
        th, ell = self.headings0, self.geometry.lookahead_m
        p, pd = self.scale * x0 + self.offset, self.scale * v0
        e, e_perp = np.column_stack([np.cos(th), np.sin(th)]), np.column_stack([-np.sin(th), np.cos(th)])
        v, w = np.sum(pd * e, axis=1), np.sum(pd * e_perp, axis=1) / ell
        self.P[:] = np.column_stack([p - ell * e, th])
        self.V[:] = np.column_stack([v[:, None] * e, w])
        self.U[:] = 0.0
        self.time_s = 0.0
        self._body.stop()

    def _form(self) -> PlantForm:
        return c_step_form(self.P, self.V, self.U, (ws.twin_step.address, ws.address(self.ints),
                                                    ws.address(self.floats)), 1, offset=self.offset,
                           scale=self.scale, map=MAP_LOOKAHEAD, lookahead=self.geometry.lookahead_m)

    def positions(self) -> np.ndarray:
        return strategies(self._form())[0]

    def velocities(self) -> np.ndarray:
        return strategies(self._form())[1]

    def apply(self, u: np.ndarray) -> None:
        """Hold ``u`` (N, 2): ``U = (v', w')`` as the compiled loop writes it."""
        u = check_state_shape("u", u, self.n_agents, 2)
        self.U[:] = lookahead_actuation(self.P, self.V, u, self.geometry.lookahead_m, self.scale)

    def step(self, dt: float) -> None:
        """One RK4 step; ``dt`` must be the twin's ``dt_s``."""
        self._check_dt(dt)
        if self._step is None:
            self._step = ws.c_call(ws.twin_step.address)
        self._step(ws.address(self.ints), ws.address(self.floats))
        self.time_s += dt

    def _check_dt(self, dt: float) -> None:
        if abs(dt - self.dt_s) > 1e-12 * self.dt_s:
            raise ParameterError("dt", f"the twin's step {self.dt_s} s", dt)

    def compiled_form(self, dt: float) -> PlantForm:
        """``MAP_LOOKAHEAD`` on ``P``, ``V``, ``U`` and :data:`~robots_nash.physics.wheel_step.twin_step`."""
        self._check_dt(dt)
        return self._form()

    def advanced(self, n_steps: int, dt: float) -> None:
        """Bookkeeping after the compiled loop advanced ``n_steps`` of ``dt``."""
        self.time_s += n_steps * dt

    def headings(self) -> np.ndarray:
        """The current headings (N,) rad."""
        return self.P[:, 2].copy()

    def rolling_wheel_speeds(self) -> np.ndarray:
        """The wheel speeds (N, 2) rad/s (left, right) of rolling without slip, ``(v -+ b w) / r``: the twin
        has no wheels, so these are its geometry's (``wheel_radius_m``, ``axle_length_m``). Not named
        ``wheel_speeds``: the environment observes that of a plant with real wheels only."""
        th, w, g = self.P[:, 2], self.V[:, 2], self.geometry
        v = self.V[:, 0] * np.cos(th) + self.V[:, 1] * np.sin(th)
        return np.column_stack([v - g.half_axle_m * w, v + g.half_axle_m * w]) / g.wheel_radius_m

    #: Floats per robot per record row that :meth:`start_record` keeps (the memory budget counts them).
    recorded_floats = ws.BodyRecord.FLOATS

    def start_record(self, record_every: int, n_steps: int) -> None:
        """Record the headings and wheel speeds at the record steps of a run of ``n_steps`` loop steps (every
        ``record_every`` and the last; row 0: now): :data:`~robots_nash.physics.wheel_step.twin_step` writes
        them. A :meth:`reset` stops it."""
        self._body.start(record_every, n_steps, self.P[:, 2], self.rolling_wheel_speeds())

    def body_record(self, steps: np.ndarray, copy: bool = True) -> dict[str, np.ndarray] | None:
        """``headings`` (T, N) rad and ``wheel_speeds`` (T, N, 2) rad/s at the loop steps ``steps`` (T,) of the
        run's record (see :meth:`~robots_nash.physics.wheel_step.BodyRecord.aligned`)."""
        return self._body.aligned(steps, copy)

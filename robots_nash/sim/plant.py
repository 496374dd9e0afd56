"""Plants: what the strategy-updating rule drives.

A plant owns the physical state of N double-integrator agents (eq. ``ad``:
``x_i' = v_i``, ``v_i' = u_i``) in *strategy units*. The simulator only talks to it
through :class:`Plant` (or, when it has one, its compiled form :class:`PlantForm`);
:class:`IdealPlant` is the exact reference and the MuJoCo plant
(:mod:`robots_nash.physics.mujoco_plant`) implements the same interface.
"""
from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from ..errors import ParameterError
from ..model.compiled import overridden
from ..model.registry import PLANTS

__all__ = ["IdealPlant", "NO_ALARM", "PLANT_C_STEP", "PLANT_IDEAL", "PLANT_PYTHON", "Plant", "PlantForm",
           "check_state_shape"]


@runtime_checkable
class Plant(Protocol):
    """Interface of a plant of N agents with n-dimensional strategies.

    All arrays are in strategy units: positions ``x`` (N, n), velocities ``v`` (N, n)
    per second, controls ``u`` (N, n) per second squared.
    """

    n_agents: int
    dim: int

    def reset(self, x0: np.ndarray, v0: np.ndarray) -> None:
        """Set positions ``x0`` (N, n) and velocities ``v0`` (N, n); time back to 0."""

    def positions(self) -> np.ndarray:
        """Current positions, shape (N, n). May be a view: copy before keeping it."""

    def velocities(self) -> np.ndarray:
        """Current velocities, shape (N, n). May be a view: copy before keeping it."""

    def apply(self, u: np.ndarray) -> None:
        """Set the control ``u`` (N, n), held constant until the next call."""

    def step(self, dt: float) -> None:
        """Advance the plant by ``dt`` seconds under the held control."""


#: Kinds of :class:`PlantForm`: stepped by the loop exactly, by a C function, or by the
#: plant's own Python methods (the loop's plant hook).
PLANT_IDEAL, PLANT_C_STEP, PLANT_PYTHON = 0, 1, 2


#: :attr:`PlantForm.alarm` of a plant without one: counters that stay 0 (two, strided, as MuJoCo's
#: view: every plant form then has one numba type and the loop compiles once).
NO_ALARM = np.zeros(4, dtype=np.int32)[::2]


class PlantForm(NamedTuple):
    """How the one loop (:mod:`robots_nash.sim`) reads, drives and steps a plant.

    A plant offering ``compiled_form(dt) -> PlantForm`` is stepped inside the compiled loop;
    one without it (or returning None) goes through the loop's Python hook, which calls
    :meth:`Plant.apply`, :meth:`Plant.step`, :meth:`Plant.positions` and
    :meth:`Plant.velocities` once a step.

    Attributes
    ----------
    kind : int
        ``PLANT_IDEAL``: the loop integrates the exact zero-order hold on ``P`` / ``V`` itself.
        ``PLANT_C_STEP``: it writes ``U`` and calls ``void step_fn(model, data)`` ``substeps``
        times per step. ``PLANT_PYTHON``: the hook.
    P, V : (N, n) arrays
        Live position and velocity buffers, in plant units: strategy = ``(P - offset) / scale``
        (C-stepped plants; ``P`` itself otherwise).
    U : (N, n) array
        Live buffer that receives ``u`` (strategy units / s^2).
    offset : (n,) array
    scale : float
    substeps : int
    step_fn, model, data : int
        Addresses (``PLANT_C_STEP`` only; 0 otherwise).
    alarm : (K,) int32 array
        Live counters the C step increments when the plant becomes unstable (MuJoCo's
        instability warnings): the loop stops the run as diverged after a step that raised one.
        Default: none (a strided view of zeros, the type MuJoCo's counters have).
    """

    kind: int
    P: np.ndarray
    V: np.ndarray
    U: np.ndarray
    offset: np.ndarray
    scale: float
    substeps: int
    step_fn: int
    model: int
    data: int
    alarm: np.ndarray = NO_ALARM


def check_state_shape(name: str, a: np.ndarray, n_agents: int, dim: int) -> np.ndarray:
    """Return ``a`` as a float array of shape (N, n) or raise :class:`ParameterError`."""
    arr = np.asarray(a, dtype=float)
    if arr.shape != (n_agents, dim):
        raise ParameterError(name, f"shape ({n_agents}, {dim})", f"array of shape {arr.shape}")
    return arr


@PLANTS.register("ideal", default=True, scaled=False)
class IdealPlant:
    """Exact zero-order-hold double integrator in numpy.

    With ``u`` held over a step of length ``dt``::

        x(t + dt) = x + dt v + dt**2 / 2 u
        v(t + dt) = v + dt u

    which is the exact solution of eq. ``ad`` (no integration error).

    Parameters
    ----------
    n_agents : int
        N, the number of agents.
    dim : int
        n, the dimension of each strategy.
    """

    @classmethod
    def from_scenario(cls, n_agents: int, dim: int, options: object = None, dt_s: float = 0.0, **scene_kwargs):
        """The plant of a scenario (the ``[plant]`` options and the scene's are the MuJoCo plant's)."""
        return cls(n_agents, dim)

    def __init__(self, n_agents: int, dim: int):
        if n_agents < 1 or dim < 1:
            raise ParameterError("n_agents, dim", ">= 1", (n_agents, dim))
        self.n_agents, self.dim = int(n_agents), int(dim)
        self._x = np.zeros((n_agents, dim))
        self._v = np.zeros((n_agents, dim))
        self._u = np.zeros((n_agents, dim))
        self.time_s = 0.0

    def reset(self, x0: np.ndarray, v0: np.ndarray) -> None:
        self._x[:] = check_state_shape("x0", x0, self.n_agents, self.dim)
        self._v[:] = check_state_shape("v0", v0, self.n_agents, self.dim)
        self._u[:] = 0.0
        self.time_s = 0.0

    def positions(self) -> np.ndarray:
        return self._x

    def velocities(self) -> np.ndarray:
        return self._v

    def apply(self, u: np.ndarray) -> None:
        self._u[:] = u

    def step(self, dt: float) -> None:
        self._x += dt * self._v + (0.5 * dt * dt) * self._u
        self._v += dt * self._u
        self.time_s += dt

    def push(self, agent: int, displacement: np.ndarray) -> None:
        """Move agent ``agent`` by ``displacement`` (n,) now (velocity unchanged)."""
        self._x[agent] += displacement

    def compiled_form(self, dt: float) -> PlantForm | None:
        """The live buffers; the loop applies the same formula (None if a subclass overrides
        the methods it replaces, so they run through the hook)."""
        if overridden(self, IdealPlant, ("positions", "velocities", "apply", "step", "reset")):
            return None
        return PlantForm(PLANT_IDEAL, self._x, self._v, self._u, np.zeros(self.dim), 1.0, 1, 0, 0, 0)

    def advanced(self, n_steps: int, dt: float) -> None:
        """Bookkeeping after the compiled loop advanced the state by ``n_steps`` of ``dt``."""
        self.time_s += n_steps * dt

"""Plants: what the strategy-updating rule drives.

A plant owns the physical state of N double-integrator agents (eq. ``ad``:
``x_i' = v_i``, ``v_i' = u_i``) in *strategy units*. The simulator only talks to it
through :class:`Plant`; :class:`IdealPlant` is the exact numpy reference and the MuJoCo
plant (:mod:`robots_nash.mujoco_plant`) implements the same interface.
"""
from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from .errors import ParameterError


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


class CompiledIO(NamedTuple):
    """How the compiled loop (:mod:`robots_nash.kernels`) reads, drives and steps a plant.

    Optional: a plant offering ``compiled_io(dt) -> CompiledIO`` and
    ``advanced(n_steps, dt)`` (bookkeeping after the loop advanced it) can run inside the
    compiled loop (``compiled_io`` raises NotImplementedError, with the reason, when this
    instance cannot); others run in the numpy loop.

    Attributes
    ----------
    kind : {"ideal", "c_step"}
        ``"ideal"``: the loop integrates the exact zero-order hold on ``positions`` and
        ``velocities`` itself. ``"c_step"``: it calls ``void step_fn(model, data)``
        ``substeps`` times per step (addresses as integers).
    positions, velocities : (N, n) arrays
        Live buffers, in plant units: strategy = ``(positions - offset) / scale``.
    control : (N, n) array
        Live buffer that receives ``u`` (strategy units / s^2).
    offset : (n,) array
    scale : float
    substeps : int
    step_fn, model, data : int
        Addresses (``"c_step"`` only; 0 otherwise).
    keep_alive : tuple
        Objects that own the buffers and addresses (held for the duration of the run).
    """

    kind: str
    positions: np.ndarray
    velocities: np.ndarray
    control: np.ndarray
    offset: np.ndarray
    scale: float
    substeps: int
    step_fn: int
    model: int
    data: int
    keep_alive: tuple


def check_state_shape(name: str, a: np.ndarray, n_agents: int, dim: int) -> np.ndarray:
    """Return ``a`` as a float array of shape (N, n) or raise :class:`ParameterError`."""
    arr = np.asarray(a, dtype=float)
    if arr.shape != (n_agents, dim):
        raise ParameterError(name, f"shape ({n_agents}, {dim})", f"array of shape {arr.shape}")
    return arr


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

    def compiled_io(self, dt: float) -> CompiledIO:
        """The live buffers for the compiled loop, which applies the same formula."""
        z = np.zeros(self.dim)
        return CompiledIO("ideal", self._x, self._v, self._u, z, 1.0, 1, 0, 0, 0, (self,))

    def advanced(self, n_steps: int, dt: float) -> None:
        """Bookkeeping after the compiled loop advanced the state by ``n_steps`` of ``dt``."""
        self.time_s += n_steps * dt

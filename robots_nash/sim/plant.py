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
from ..model.registry import PLANTS, ROBOTS

__all__ = ["IdealPlant", "MAP_AFFINE", "MAP_LOOKAHEAD", "NO_ALARM", "PLANT_C_STEP", "PLANT_IDEAL", "PLANT_PYTHON",
           "Plant", "PlantForm", "c_step_form", "check_form", "check_state_shape", "hook_form", "ideal_form",
           "lookahead_actuation", "lookahead_point", "strategies"]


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


#: Kinds of :class:`PlantForm` (labels: the loop reads the flags ``hook`` and ``c_step``): stepped by
#: the loop exactly, by a C function, or by the plant's own Python methods (the loop's plant hook).
PLANT_IDEAL, PLANT_C_STEP, PLANT_PYTHON = 0, 1, 2

#: Maps of :class:`PlantForm` between the plant's state and the strategies (:attr:`PlantForm.map`).
MAP_AFFINE, MAP_LOOKAHEAD = 0, 1


#: :attr:`PlantForm.alarm` of a plant without one: counters that stay 0 (two, strided, as MuJoCo's
#: view: every plant form then has one numba type and the loop compiles once).
NO_ALARM = np.zeros(4, dtype=np.int32)[::2]


class PlantForm(NamedTuple):
    """How the one loop (:mod:`robots_nash.sim`) reads, drives and steps a plant.

    A plant offering ``compiled_form(dt) -> PlantForm`` is stepped inside the compiled loop;
    one without it (or returning None) goes through the loop's Python hook, which calls
    :meth:`Plant.apply`, :meth:`Plant.step`, :meth:`Plant.positions` and
    :meth:`Plant.velocities` once a step. Build one with :func:`ideal_form`, :func:`c_step_form`
    or :func:`hook_form` (they check the shapes the map needs).

    Attributes
    ----------
    kind : int
        ``PLANT_*``, a label (:attr:`Simulation.hooks <robots_nash.sim.simulation.Simulation.hooks>`).
    hook : bool
        The loop returns ``NEED_PLANT_STEP`` and the Python hook steps the plant.
    c_step : bool
        True: the loop writes the actuation to ``U`` and calls ``void step_fn(model, data)``
        ``substeps`` times per step. False: it integrates the point mass's exact zero-order hold on
        ``P`` / ``V`` itself (the identity map only).
    P, V : (N, m) arrays
        Live position and velocity buffers, in plant units (the map says what they hold).
    U : (N, k) array
        Live buffer that receives the actuation (the map says what it is).
    offset : (n,) array
    scale : float
        Plant units per strategy unit (and the origin of the strategies, in plant units).
    substeps : int
    step_fn, model, data : int
        Addresses (``c_step`` only; 0 otherwise).
    alarm : (K,) int32 array
        Live counters the C step increments when the plant becomes unstable (MuJoCo's
        instability warnings): the loop stops the run as diverged after a step that raised one.
        Default: none (a strided view of zeros, the type MuJoCo's counters have).
    map : int
        ``MAP_AFFINE``: ``P``, ``V`` are (N, n); strategy ``x = (P - offset) / scale``,
        ``v = V / scale``; ``U = u`` (N, n) (a plant that needs another unit scales it itself,
        as MuJoCo's motor gear). ``MAP_LOOKAHEAD``: a unicycle steered at its look-ahead point
        (n = 2): ``P`` (N, 3) is ``(X, Y, th)`` (plant units, rad), ``V`` (N, 3) is
        ``(X', Y', w)`` (world frame), the strategy is the point
        ``p = ((X, Y) + l (cos th, sin th) - offset) / scale`` and its velocity, and
        ``U`` (N, 2) receives the forward and angular accelerations ``(v', w')`` that make
        ``p'' = u`` exactly: ``p'' = R(th) [v' - l w^2, l w' + v w]^T`` with ``v`` the forward speed.
    lookahead : float
        ``l`` (plant units, > 0) of ``MAP_LOOKAHEAD``; 0 otherwise.
    """

    kind: int
    hook: bool
    c_step: bool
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
    map: int = MAP_AFFINE
    lookahead: float = 0.0


def ideal_form(P: np.ndarray, V: np.ndarray, U: np.ndarray) -> PlantForm:
    """The form of a point-mass plant the loop integrates itself (exact zero-order hold): ``P``,
    ``V``, ``U`` (N, n), strategy units, the identity map."""
    return check_form(PlantForm(PLANT_IDEAL, False, False, P, V, U, np.zeros(P.shape[1]), 1.0, 1, 0, 0, 0))


def hook_form(P: np.ndarray, V: np.ndarray) -> PlantForm:
    """The form of a plant stepped by its Python methods: ``P``, ``V`` (N, n) are the loop's copies
    of its strategies, which the hook refreshes after every step."""
    N, n = P.shape
    return PlantForm(PLANT_PYTHON, True, False, P, V, np.zeros((N, n)), np.zeros(n), 1.0, 1, 0, 0, 0)


def c_step_form(P: np.ndarray, V: np.ndarray, U: np.ndarray, step: tuple[int, int, int], substeps: int, *,
                offset: np.ndarray | None = None, scale: float = 1.0, alarm: np.ndarray = NO_ALARM,
                map: int = MAP_AFFINE, lookahead: float = 0.0) -> PlantForm:
    """The form of a plant stepped by a C function ``void f(model, data)``.

    Parameters
    ----------
    P, V, U : arrays
        Live buffers, shaped as ``map`` says (:class:`PlantForm`).
    step : (int, int, int)
        The addresses of ``f``, ``model`` and ``data``.
    substeps : int
        Calls of ``f`` per step of the loop, >= 1.
    offset, scale, alarm, map, lookahead
        As :class:`PlantForm` (``offset`` defaults to zeros).
    """
    n = 2 if map == MAP_LOOKAHEAD else P.shape[1]
    off = np.zeros(n) if offset is None else np.ascontiguousarray(offset, dtype=float).reshape(n)
    fn, model, data = (int(h) for h in step)
    return check_form(PlantForm(PLANT_C_STEP, False, True, P, V, U, off, float(scale), int(substeps), fn, model,
                                data, alarm, int(map), float(lookahead)))


def lookahead_point(P: np.ndarray, V: np.ndarray, ell: float, offset: np.ndarray,
                    scale: float) -> tuple[np.ndarray, np.ndarray]:
    """The look-ahead points of unicycles and their velocities, in strategy units (``MAP_LOOKAHEAD``).

    Parameters
    ----------
    P, V : numpy.ndarray
        (N, 3) poses ``(X, Y, th)`` (plant units, rad) and their rates ``(X', Y', w)`` (per second,
        world frame).
    ell : float
        The look-ahead distance ``l`` (plant units).
    offset : numpy.ndarray
        (2,) plant units; with ``scale``, ``p = scale x + offset``.
    scale : float
        Plant units per strategy unit.

    Returns
    -------
    x, v : numpy.ndarray
        (N, 2): ``x_i = ((X_i, Y_i) + l (cos th_i, sin th_i) - offset) / scale`` and
        ``v_i = ((X_i', Y_i') + l w_i (-sin th_i, cos th_i)) / scale``, the operations of the compiled
        read (:func:`robots_nash.sim.phases.io.read_plant`) in its order.
    """
    c, s, w = np.cos(P[:, 2]), np.sin(P[:, 2]), V[:, 2]
    x = (np.column_stack([P[:, 0] + ell * c, P[:, 1] + ell * s]) - offset) / scale
    v = np.column_stack([V[:, 0] - ell * w * s, V[:, 1] + ell * w * c]) / scale
    return x, v


def lookahead_actuation(P: np.ndarray, V: np.ndarray, u: np.ndarray, ell: float, scale: float) -> np.ndarray:
    """The unicycles' accelerations ``U`` (N, 2) ``(v', w')`` that give the look-ahead points the
    acceleration ``u`` (N, 2, strategy units / s^2) exactly (``MAP_LOOKAHEAD``).

    With ``a = R(th)^T scale u`` and forward speed ``v = X' cos th + Y' sin th``,
    ``U_i = (a_1 + l w^2, (a_2 - v w) / l)``, from ``p'' = R(th) [v' - l w^2, l w' + v w]^T``; ``P``, ``V``,
    ``ell`` and ``scale`` as in :func:`lookahead_point`. The operations of the compiled step
    (:func:`robots_nash.sim.phases.io.plant_step`) in its order.
    """
    c, s, w = np.cos(P[:, 2]), np.sin(P[:, 2]), V[:, 2]
    ax, ay = scale * u[:, 0], scale * u[:, 1]
    speed = V[:, 0] * c + V[:, 1] * s
    return np.column_stack([c * ax + s * ay + ell * w * w, (c * ay - s * ax - speed * w) / ell])


def strategies(form: PlantForm) -> tuple[np.ndarray, np.ndarray]:
    """The strategies ``x`` and velocities ``v`` (N, n) that ``form``'s map gives for its buffers now
    (new arrays; what the loop's compiled read computes)."""
    if form.map == MAP_LOOKAHEAD:
        return lookahead_point(np.array(form.P), np.array(form.V), form.lookahead, form.offset, form.scale)
    return (np.array(form.P) - form.offset) / form.scale, np.array(form.V) / form.scale


def check_form(form: PlantForm) -> PlantForm:
    """``form`` if its buffers have the shapes and types its map needs (the compiled loop does not
    check bounds), else :class:`~robots_nash.errors.ParameterError` naming the field."""
    N = form.P.shape[0] if form.P.ndim == 2 else -1
    for name in ("P", "V", "U"):
        a = getattr(form, name)
        if a.dtype != np.float64 or a.ndim != 2 or a.shape[0] != N or not a.flags.c_contiguous:
            raise ParameterError(f"PlantForm.{name}", "a C-contiguous float64 array (N, .) of N rows",
                                 f"{a.dtype} array of shape {a.shape}")
    for name, shape in _map_shapes(form, N).items():
        if getattr(form, name).shape != shape:
            raise ParameterError(f"PlantForm.{name}", f"shape {shape} for this map", getattr(form, name).shape)
    if not form.c_step and (form.scale != 1.0 or np.any(form.offset != 0.0)):
        raise ParameterError("PlantForm.scale, offset", "1 and 0 for a plant the loop integrates",
                             (form.scale, form.offset))
    if form.c_step and (form.substeps < 1 or form.step_fn == 0):
        raise ParameterError("PlantForm.substeps, step_fn", "substeps >= 1 and a C function's address",
                             (form.substeps, form.step_fn))
    return form


def _map_shapes(form: PlantForm, N: int) -> dict[str, tuple[int, ...]]:
    """The shapes of the buffers ``form.map`` reads and writes (and the map's own checks)."""
    if form.map == MAP_AFFINE:
        n = form.P.shape[1]
        return {"V": (N, n), "U": (N, n), "offset": (n,)}
    if form.map != MAP_LOOKAHEAD:
        raise ParameterError("PlantForm.map", "MAP_AFFINE or MAP_LOOKAHEAD", form.map)
    if not (np.isfinite(form.lookahead) and form.lookahead > 0):
        raise ParameterError("PlantForm.lookahead", "l > 0 (plant units) for MAP_LOOKAHEAD", form.lookahead)
    if not form.c_step:
        raise ParameterError("PlantForm.map", "MAP_AFFINE for a plant the loop integrates (the point "
                             "mass's zero-order hold)", form.map)
    return {"P": (N, 3), "V": (N, 3), "U": (N, 2), "offset": (2,)}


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
        """The plant of a scenario (the ``[plant]`` options and the scene's are the MuJoCo plant's); for a
        ``plant.robot`` other than the point mass, that robot's ideal twin (its ``ideal`` factory)."""
        robot = getattr(options, "robot", None) or "point_mass"
        if robot != "point_mass":
            return ROBOTS[robot].cls.ideal(n_agents, dim, options, dt_s)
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
        return ideal_form(self._x, self._v, self._u)

    def advanced(self, n_steps: int, dt: float) -> None:
        """Bookkeeping after the compiled loop advanced the state by ``n_steps`` of ``dt``."""
        self.time_s += n_steps * dt

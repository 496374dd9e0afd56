"""The MuJoCo plant: N point-mass robots driven through :class:`robots_nash.sim.plant.Plant`.

Everything crossing this boundary is in strategy units; MuJoCo works in metres with
``qpos = scale * x + offset``, ``qvel = scale * v`` and ``qacc = scale * u`` (motor gear
``mass * scale``, so ``ctrl = u``). With RK4, no realism knob on and the control held over a
step, this reproduces :class:`robots_nash.sim.plant.IdealPlant` to rounding error.

This module never creates a GL context or renderer.

MuJoCo's own reporting
----------------------
By default MuJoCo prints its warnings on stdout and appends them (and its errors) to
``MUJOCO_LOG.TXT`` in the *current directory*. Importing this module turns both off
(:func:`quiet_mujoco_log`, process-wide, ``mujoco.MjLogConfig``) and reads MuJoCo's
warning counters (``data.warning``) instead: :attr:`MuJoCoPlant.warnings` lists every
warning MuJoCo raised, with its text (``mujoco.mju_warningText``). On the Python-bindings
path (:meth:`MuJoCoPlant.step`, e.g. ``collisions = true``) an instability warning
(non-finite or huge control, position, velocity or acceleration: MuJoCo zeroes the control
or resets the state and carries on) makes the plant report a non-finite state, so the
simulation stops as diverged at the step where it happened, not when the state later
drifts out of bounds. On the compiled path the loop watches the instability counters after
every step (:attr:`~robots_nash.sim.plant.PlantForm.alarm`) and stops the run as diverged at the
same step; the counters are read into :attr:`MuJoCoPlant.warnings` after every chunk
(:meth:`MuJoCoPlant.advanced`). On both paths :attr:`MuJoCoPlant.instability` names the first
instability warning (the run's message quotes it).
"""
from __future__ import annotations

import functools
import glob
import os

import mujoco
import numpy as np

from ..errors import ParameterError
from ..model.compiled import overridden
from ..sim.plant import PlantForm, c_step_form, check_state_shape
from .scene import SceneInfo, build_scene

__all__ = ["DT_RTOL", "MAX_TIMESTEP_S", "MuJoCoPlant", "SCENE_OPTIONS", "UNSTABLE_WARNINGS", "c_step_handles",
           "contact_counts", "instability_counters", "make_mujoco_plant", "mj_step_address", "quiet_mujoco_log",
           "read_warnings", "substeps"]

DT_RTOL = 1e-9  # relative slack when checking that dt is a multiple of the timestep
MAX_TIMESTEP_S = 0.01  # make_mujoco_plant splits each simulation step into substeps <= this
SCENE_OPTIONS = ("scale", "offset", "integrator", "ctrl_limit", "damping", "friction",
                 "collisions", "robot_radius_m", "mass_kg", "rail_spacing_m", "arena_half_size_m")
#: MuJoCo warnings that mean the simulation is unstable (MuJoCo says so in their text).
UNSTABLE_WARNINGS = tuple(getattr(mujoco.mjtWarning, name) for name in
                          ("mjWARN_BADCTRL", "mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC")
                          if hasattr(mujoco.mjtWarning, name))


def quiet_mujoco_log() -> None:
    """Stop MuJoCo from printing warnings on stdout and writing ``MUJOCO_LOG.TXT`` into the
    current directory (process-wide); the plant reports them from ``data.warning`` instead."""
    config = mujoco.MjLogConfig.get()
    config.logto_file = False
    config.logto_console = False
    config.set()


quiet_mujoco_log()


class MuJoCoPlant:
    """Plant backed by a compiled robot scene (see :func:`robots_nash.physics.scene.build_scene`).

    Parameters
    ----------
    scene : SceneInfo
        The scene; the plant makes its own :class:`mujoco.MjData`.

    Attributes
    ----------
    n_agents, dim : int
        N and n.
    model : mujoco.MjModel
    data : mujoco.MjData
    scale : float
        Metres per strategy unit.
    offset : numpy.ndarray
        Shape (n,), metres.
    scene : SceneInfo
    """

    def __init__(self, scene: SceneInfo):
        self.scene, self.model = scene, scene.model
        self.data = mujoco.MjData(self.model)
        self.n_agents, self.dim = scene.n_agents, scene.dim
        self.scale, self.offset = scene.scale, scene.offset
        # (N, n) views into MjData (its buffers never move): no fancy indexing per step.
        self._qpos = _block_view(self.data.qpos, scene.qpos_adr, "qpos_adr")
        self._qvel = _block_view(self.data.qvel, scene.dof_adr, "dof_adr")
        self._qacc = _block_view(self.data.qacc, scene.dof_adr, "dof_adr")
        self._ctrl = _block_view(self.data.ctrl, scene.actuator_ids, "actuator_ids")
        shape = (self.n_agents, self.dim)
        self._x, self._v, self._a = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self.hook_reason = ""
        self._contacts = np.zeros(3, dtype=np.int64)  # substeps with contacts, contacts summed, most at once
        self.warnings: list[str] = []
        self.unstable = False
        #: The first instability warning (its MuJoCo name and text), "" while there was none.
        self.instability = ""
        self._seen = np.zeros(len(self.data.warning), dtype=np.int64)
        self.reset(self._x, self._v)

    @classmethod
    def build(cls, n_agents: int, dim: int, **scene_kwargs) -> MuJoCoPlant:
        """Build the scene with :func:`robots_nash.physics.scene.build_scene` and wrap it."""
        return cls(build_scene(n_agents, dim, **scene_kwargs))

    @property
    def time_s(self) -> float:
        """Simulated time (s) since the last :meth:`reset`."""
        return float(self.data.time)

    def reset(self, x0: np.ndarray, v0: np.ndarray) -> None:
        """Set positions ``x0`` (N, n) and velocities ``v0`` (N, n), strategy units; time 0.

        The control is zeroed and :func:`mujoco.mj_forward` run, so the derived quantities
        (site positions for rendering, ``qacc``) match the new state.
        """
        x0 = check_state_shape("x0", x0, self.n_agents, self.dim)
        v0 = check_state_shape("v0", v0, self.n_agents, self.dim)
        mujoco.mj_resetData(self.model, self.data)
        self._contacts[:] = 0
        self._qpos[...] = self.scale * x0 + self.offset
        self._qvel[...] = self.scale * v0
        mujoco.mj_forward(self.model, self.data)
        self.warnings, self.unstable, self.instability = [], False, ""
        self._seen[:] = 0

    def positions(self) -> np.ndarray:
        """Positions ``(qpos - offset) / scale``, shape (N, n). An internal buffer: copy it.

        All nan once MuJoCo reported the simulation unstable on the bindings path (see the
        module docstring): the loop then stops the run as diverged.
        """
        if self.unstable:
            self._x.fill(np.nan)
            return self._x
        np.subtract(self._qpos, self.offset, out=self._x)
        self._x /= self.scale
        return self._x

    def velocities(self) -> np.ndarray:
        """Velocities ``qvel / scale``, shape (N, n). An internal buffer: copy it (nan once unstable)."""
        if self.unstable:
            self._v.fill(np.nan)
            return self._v
        return np.divide(self._qvel, self.scale, out=self._v)

    def _read_warnings(self) -> bool:
        """Add MuJoCo's new warnings to :attr:`warnings`; True if one says it is unstable."""
        unstable, self.instability = read_warnings(self.data, self._seen, self.warnings, self.instability)
        return unstable

    def qacc(self) -> np.ndarray:
        """Accelerations ``qacc / scale`` of the last step, shape (N, n). Internal buffer.

        Equals the applied ``u`` when no realism knob acts; shows saturation, damping,
        friction and contact forces otherwise.
        """
        return np.divide(self._qacc, self.scale, out=self._a)

    def apply(self, u: np.ndarray) -> None:
        """Hold the control ``u`` (N, n), strategy units / s^2, until the next call.

        Written to ``ctrl`` unchanged (the gear does the unit change); a ``ctrl_limit`` of the
        scene saturates it inside MuJoCo.
        """
        u = np.asarray(u, dtype=float)
        if u.shape != self._x.shape:
            raise ParameterError("u", f"shape {self._x.shape}", f"array of shape {u.shape}")
        self._ctrl[...] = u

    def step(self, dt: float) -> None:
        """Advance by ``dt`` seconds: ``dt / timestep`` calls of :func:`mujoco.mj_step`.

        Raises
        ------
        ParameterError
            If ``dt`` is not a positive integer multiple of ``model.opt.timestep``.
        """
        n = substeps(self.model, dt)
        if self.model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT):
            mujoco.mj_step(self.model, self.data, n)
        else:
            for _ in range(n):  # one at a time, to count the robot-robot contacts of every substep
                mujoco.mj_step(self.model, self.data)
                k = int(self.data.ncon)
                self._contacts[0] += k > 0
                self._contacts[1] += k
                self._contacts[2] = max(self._contacts[2], k)
        if self._read_warnings():
            self.unstable = True

    def contact_stats(self) -> dict | None:
        """Robot-robot contacts since the last :meth:`reset` (the floor never collides), or None when
        the scene has no collisions: ``contact_substeps`` (MuJoCo steps with at least one contact),
        ``contacts`` (contacts summed over steps), ``max_simultaneous``."""
        if self.model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT):
            return None
        return contact_counts(self._contacts)

    def push(self, agent: int, displacement: np.ndarray) -> None:
        """Move robot ``agent`` by ``displacement`` (n,) strategy units now (``qpos`` += scale *
        displacement, velocity unchanged) and recompute the derived quantities."""
        self._qpos[agent] += self.scale * np.asarray(displacement, dtype=float)
        mujoco.mj_forward(self.model, self.data)

    def compiled_form(self, dt: float) -> PlantForm | None:
        """Buffers and MuJoCo's C ``mj_step`` for the compiled loop, or None (then the loop
        steps this plant through its Python hook, i.e. :meth:`apply` and :meth:`step`).

        The loop writes ``ctrl``, calls ``mj_step(model, data)`` ``dt / timestep`` times per
        step and reads ``qpos`` / ``qvel``: the same calls :meth:`apply`, :meth:`step`,
        :meth:`positions` and :meth:`velocities` make, without Python in between. None when
        the scene has contacts (a MuJoCo error such as a full constraint stack raised inside a
        raw C call could only end the process, while the bindings turn it into an exception),
        when a subclass overrides one of those methods, or when the library is not found;
        :attr:`hook_reason` says which.
        """
        self.hook_reason = self._hook_reason()
        if self.hook_reason:
            return None
        return c_step_form(self._qpos, self._qvel, self._ctrl, c_step_handles(self.model, self.data),
                           substeps(self.model, dt), offset=self.offset, scale=self.scale, alarm=self._alarm())

    def _alarm(self) -> np.ndarray:
        """:func:`instability_counters` of this plant's data."""
        return instability_counters(self.data)

    def _hook_reason(self) -> str:
        if not self.model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT):
            return ("the MuJoCo scene has collisions on (stepped through the Python bindings, which "
                    "report MuJoCo errors as exceptions)")
        name = overridden(self, MuJoCoPlant, ("positions", "velocities", "apply", "step", "reset"))
        if name:
            return f"{type(self).__name__} overrides {name}() (the compiled loop would bypass it)"
        if mj_step_address() is None:
            return "the MuJoCo shared library that the bindings use was not found"
        return ""

    def advanced(self, n_steps: int, dt: float) -> None:
        """After a chunk of the compiled loop (``data.time`` was advanced by ``mj_step``): read
        MuJoCo's warning counters into :attr:`warnings` (an instability warning marks the plant
        unstable, as on the bindings path; the loop has already stopped the run at its step)."""
        if self._read_warnings():
            self.unstable = True


def contact_counts(c: np.ndarray) -> dict:
    """The contact counters ``c`` (3,) as the plants' ``contact_stats()`` report them."""
    return {"contact_substeps": int(c[0]), "contacts": int(c[1]), "max_simultaneous": int(c[2])}


def substeps(model: mujoco.MjModel, dt: float) -> int:
    """MuJoCo steps of ``model.opt.timestep`` in one step of ``dt`` s of the loop, or
    :class:`~robots_nash.errors.ParameterError` when ``dt`` is not a positive whole multiple of it
    (to :data:`DT_RTOL`)."""
    h = model.opt.timestep
    n = round(dt / h)
    if n < 1 or abs(n * h - dt) > DT_RTOL * dt:
        raise ParameterError("dt", f"a positive integer multiple of the timestep {h} s", dt)
    return n


def read_warnings(data: mujoco.MjData, seen: np.ndarray, warnings: list[str], instability: str) -> tuple[bool, str]:
    """Append MuJoCo's warnings raised since ``seen`` (counts per warning, updated) to ``warnings``, with
    their text; returns (whether one says the simulation is unstable, the first instability warning:
    ``instability`` or the first new one)."""
    unstable = False
    for i in range(seen.size):
        stat = data.warning[i]
        if stat.number > seen[i]:
            seen[i] = stat.number
            kind = mujoco.mjtWarning(i)
            text = mujoco.mju_warningText(kind, int(stat.lastinfo))
            warnings.append(f"{text} ({stat.number} time(s) by t = {data.time:.4g} s)")
            if kind in UNSTABLE_WARNINGS:
                unstable = True
                instability = instability or f"{kind.name}: {text}"
    return unstable, instability


def instability_counters(data: mujoco.MjData) -> np.ndarray:
    """A live view of MuJoCo's counters of :data:`UNSTABLE_WARNINGS` (the bindings' view into
    ``mjData.warning``): what the compiled loop watches after every step."""
    ids = sorted(int(w) for w in UNSTABLE_WARNINGS)
    if ids != list(range(ids[0], ids[-1] + 1)):
        raise RuntimeError(f"MuJoCo {mujoco.__version__}: the instability warnings {ids} are not "
                           "consecutive; robots_nash.physics.mujoco_plant.instability_counters needs updating")
    view = data.warning.number[ids[0]:ids[-1] + 1]
    if view.dtype != np.int32 or view.base is None:
        raise RuntimeError(f"MuJoCo {mujoco.__version__}: data.warning.number is no longer a live int32 "
                           "view; robots_nash.physics.mujoco_plant.instability_counters needs updating")
    return view


def c_step_handles(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[int, int, int]:
    """``(mj_step, model, data)`` as addresses, for the compiled loop's C call.

    The one place that reaches below MuJoCo's public Python API: the bindings expose no
    public route for a compiled caller to step an ``MjData`` closed-loop (``rollout`` is
    open-loop, ``batch`` owns its own data), so this reads the bindings' ``_address``
    attributes of the two structs. ``tests/physics/test_mujoco_plant.py`` steps a model through
    these handles and through ``mujoco.mj_step`` and compares, so a release that changes
    them fails there, loudly.

    Raises
    ------
    RuntimeError
        If the attributes are missing or not integers (a MuJoCo release changed them).
    """
    fn = mj_step_address()
    handles = (fn, getattr(model, "_address", None), getattr(data, "_address", None))
    if not all(isinstance(h, int) and h > 0 for h in handles):
        raise RuntimeError(f"MuJoCo {mujoco.__version__}: the bindings no longer expose integer "
                           f"MjModel/MjData addresses ({handles!r}); robots_nash.physics.mujoco_plant.c_step_handles "
                           "needs updating for this release")
    return handles


def make_mujoco_plant(n_agents: int, dim: int, options: object, *, dt_s: float,
                      **scene_kwargs) -> MuJoCoPlant:
    """Build a :class:`MuJoCoPlant` from a ``[plant]`` options object.

    Parameters
    ----------
    n_agents, dim : int
        N and n.
    options : object
        Has (some of) the attributes named in ``SCENE_OPTIONS`` (e.g. the scenario's
        ``PlantConfig``); those present are passed to :func:`robots_nash.physics.scene.build_scene`.
    dt_s : float
        The simulator's step (s). The MuJoCo timestep is ``dt_s / ceil(dt_s / 0.01)``, so
        ``step(dt_s)`` is an exact number of substeps of at most 10 ms.
    **scene_kwargs
        Further :func:`~robots_nash.physics.scene.build_scene` arguments (``ne_positions``,
        ``targets``, ``colors``...).
    """
    if not (np.isfinite(dt_s) and dt_s > 0):
        raise ParameterError("dt_s", "finite > 0", dt_s)
    timestep = dt_s / np.ceil(dt_s / MAX_TIMESTEP_S - DT_RTOL)
    kwargs = {k: getattr(options, k) for k in SCENE_OPTIONS if hasattr(options, k)} | scene_kwargs
    return MuJoCoPlant.build(n_agents, dim, timestep_s=float(timestep), **kwargs)


@functools.cache
def mj_step_address() -> int | None:
    """Address of ``mj_step`` in the MuJoCo library the Python bindings loaded, or None.

    The library next to the bindings whose file name carries the bindings' version
    (``libmujoco.so.4.0.1``; the only one, where names carry none) is opened with the dynamic
    loader that numba's llvmlite wraps (``dlopen``: the bindings already loaded that file, so
    this is their copy) and ``mj_step`` looked up in it.
    """
    from llvmlite import binding  # numba's own dependency: dlopen / dlsym without ctypes

    here = os.path.dirname(mujoco.__file__)
    version = mujoco.mj_versionString()
    candidates = sorted(glob.glob(os.path.join(here, "libmujoco.so*"))
                        + glob.glob(os.path.join(here, "libmujoco*.dylib"))
                        + glob.glob(os.path.join(here, "mujoco.dll")))
    if len(candidates) > 1:
        candidates = [p for p in candidates if version in os.path.basename(p)]
    for path in candidates:
        try:
            binding.load_library_permanently(path)
        except RuntimeError:
            continue
        address = binding.address_of_symbol("mj_step")
        if address:
            return int(address)
    return None


def _block_view(arr: np.ndarray, adr: np.ndarray, name: str) -> np.ndarray:
    """View of ``arr`` shaped like ``adr`` (N, n), which must address one contiguous block."""
    start = int(adr.flat[0])
    if not np.array_equal(adr.ravel(), np.arange(start, start + adr.size)):
        raise ParameterError(f"scene.{name}", "one contiguous block (as build_scene makes it)",
                             adr)
    return arr[start:start + adr.size].reshape(adr.shape)

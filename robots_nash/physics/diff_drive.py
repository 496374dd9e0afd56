"""Differential-drive robots in MuJoCo, driven at the wheel motors through the plant seam.

Each robot is ``mjcf/diff_drive.xml`` (a free body on two hinge wheels with torque motors and two
ball casters, contacts with the floor and friction on, gravity on), sized by a
:class:`~robots_nash.physics.wheels.WheelGeometry`. The strategy is the look-ahead point
``p = (X, Y) + l (cos th, sin th)``; the plant's compiled form uses ``MAP_LOOKAHEAD``, so the loop
writes the unicycle accelerations ``(v', w')`` that give ``p'' = u`` and calls
:data:`~robots_nash.physics.wheel_step.wheel_step` (a C function: torques from the rigid-body model
with the MJCF's inertias, saturation, ``mj_step``, the pose read back), with no Python per step.

What the wheels could not deliver is counted (:meth:`DiffDrivePlant.realism_stats`): torque and
speed saturation, wheel slip, and the linearisation error ``||p'' - u||`` measured over every
MuJoCo substep; robot-robot contacts come from a MuJoCo contact sensor over the chassis' height.
"""
from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from ..errors import ParameterError
from ..sim.plant import MAP_LOOKAHEAD, PlantForm, c_step_form, check_state_shape, lookahead_actuation, lookahead_point
from . import wheel_step as ws
from .mujoco_plant import (
    DT_RTOL,
    SCENE_OPTIONS,
    contact_counts,
    instability_counters,
    mj_step_address,
    read_warnings,
    substeps,
)
from .scene import SceneInfo, build_scene, mjcf_text, names_to_ids, scene_info
from .wheels import CASTER_GAP_M, RigidModel, WheelGeometry, geometry_from_options, geometry_problems, headings

__all__ = ["DiffDrivePlant", "GRAVITY", "WHEEL_MAX_TIMESTEP_S", "WheeledBodies", "lookahead_state",
           "make_diff_drive_plant", "rigid_model", "robot_template", "wheeled_arena", "wheeled_scene_info"]

#: m / s^2, along -z.
GRAVITY = 9.81
#: make_diff_drive_plant splits each simulation step into MuJoCo substeps of at most this (s): the
#: floor contacts' default time constant (0.02 s) wants timesteps of at most half of it.
WHEEL_MAX_TIMESTEP_S = 0.005
_CONTACT_ZONE = "contact_zone"


def robot_template(g: WheelGeometry, collisions: bool) -> mujoco.MjsBody:
    """``diff_drive.xml`` sized by ``g``; returns its body (origin at the axle centre, at height ``r``).

    The chassis is a cylinder of radius ``body_radius_m`` from ``r / 2`` above the floor, ``0.8
    body_radius_m`` high; wheels ``b`` to each side; casters of radius ``r / 4`` at ``+-0.75
    body_radius_m``, :data:`~robots_nash.physics.wheels.CASTER_GAP_M` above the floor. Masses: each
    wheel 5 %, each caster 0.5 % of ``mass_kg``, the chassis the rest.
    """
    robot = mujoco.MjSpec.from_string(mjcf_text("diff_drive.xml"))
    r, b, R, m = g.wheel_radius_m, g.half_axle_m, g.body_radius_m, g.mass_kg
    hh, rc = 0.4 * R, 0.25 * r
    chassis = robot.geom("chassis")
    chassis.size, chassis.pos = [R, hh, 0.0], [0.0, 0.0, -0.5 * r + hh]
    chassis.mass = m * (1 - 2 * 0.05 - 2 * 0.005)
    chassis.contype = chassis.conaffinity = 2 if collisions else 0
    for name, x in (("caster_f", 0.75 * R), ("caster_b", -0.75 * R)):
        caster = robot.geom(name)
        caster.size, caster.pos, caster.mass = [rc, 0.0, 0.0], [x, 0.0, -r + rc + CASTER_GAP_M], 0.005 * m
    for side, y in (("l", b), ("r", -b)):
        robot.body(f"wheel_{side}").pos = [0.0, y, 0.0]
        tyre = robot.geom(f"tyre_{side}")
        tyre.size, tyre.mass = [r, r, 0.5 * g.wheel_width_m], 0.05 * m
        tyre.friction = [g.wheel_friction, 0.005, 0.0001]
    top = -0.5 * r + 2 * hh + 0.002
    site = robot.site("site")
    site.pos, site.size, site.rgba = [g.lookahead_m, 0.0, top], [0.3 * R, 0.0, 0.0], [0.1, 0.1, 0.1, 1.0]
    bar = robot.geom("heading")
    bar.fromto, bar.size = [0.0, 0.0, top, g.lookahead_m, 0.0, top], [0.12 * R, 0.0, 0.0]
    return robot.body("body")


def wheeled_arena(spec: mujoco.MjSpec, g: WheelGeometry, collisions: bool, half_m: float) -> mujoco.MjsBody:
    """Make the arena ``spec`` one for wheeled robots (gravity, contacts on, a floor that touches tyres
    and casters, a contact sensor ``contact_zone`` counting the contacts at the chassis' height, i.e.
    the robot-robot ones) and return the robot template (:func:`robot_template`); ``half_m`` is the
    arena's half height (m)."""
    spec.option.gravity = [0.0, 0.0, -GRAVITY]
    spec.option.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    floor = spec.geom("floor")
    floor.contype, floor.conaffinity = 0, 1
    if collisions:
        r, hh = g.wheel_radius_m, 0.4 * g.body_radius_m
        span = 100.0 * max(half_m, 1.0)
        spec.worldbody.add_site(name=_CONTACT_ZONE, type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0.0, 0.0, 0.5 * r + hh],
                                size=[span, span, hh], group=5, rgba=[0, 0, 0, 0])
        spec.add_sensor(name=_CONTACT_ZONE, type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_SITE,
                        objname=_CONTACT_ZONE, intprm=[1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND), 0, 1])
    return robot_template(g, collisions)


def wheeled_scene_info(model: mujoco.MjModel, spec: mujoco.MjSpec, layout: dict, g: WheelGeometry) -> SceneInfo:
    """The :class:`~robots_nash.physics.scene.SceneInfo` of a wheeled scene: ``qpos_adr`` / ``dof_adr``
    (N, 2) the free joints' x, y, ``actuator_ids`` (N, 2) the motors (left, right), ``geom_ids`` the
    chassis, ``site_ids`` the look-ahead markers, ``wheels`` = ``g``."""
    obj, n = mujoco.mjtObj, layout["n_agents"]
    robots = [f"robot_{i}" for i in range(n)]
    root = names_to_ids(model, obj.mjOBJ_JOINT, [f"{b}_root" for b in robots])
    motors = names_to_ids(model, obj.mjOBJ_ACTUATOR, [f"{b}_motor_{s}" for b in robots for s in "lr"])
    return scene_info(model, spec, {**layout, "z": g.wheel_radius_m}, wheels=g,
                      body_ids=names_to_ids(model, obj.mjOBJ_BODY, robots),
                      geom_ids=names_to_ids(model, obj.mjOBJ_GEOM, [f"{b}_chassis" for b in robots]),
                      site_ids=names_to_ids(model, obj.mjOBJ_SITE, [f"{b}_site" for b in robots]),
                      qpos_adr=(model.jnt_qposadr[root][:, None] + np.arange(2)).astype(np.intp),
                      dof_adr=(model.jnt_dofadr[root][:, None] + np.arange(2)).astype(np.intp),
                      actuator_ids=motors.reshape(n, 2))


class WheeledBodies(NamedTuple):
    """The wheeled robots of a scene (:class:`~robots_nash.physics.scene.SceneOptions.wheels`): their geometry
    and how :func:`~robots_nash.physics.scene.build_scene` builds them (:func:`wheeled_arena`,
    :func:`wheeled_scene_info`)."""

    geometry: WheelGeometry

    def arena(self, spec: mujoco.MjSpec, collisions: bool, half_m: float) -> mujoco.MjsBody:
        """:func:`wheeled_arena` of this geometry."""
        return wheeled_arena(spec, self.geometry, collisions, half_m)

    def info(self, model: mujoco.MjModel, spec: mujoco.MjSpec, layout: dict) -> SceneInfo:
        """:func:`wheeled_scene_info` of this geometry."""
        return wheeled_scene_info(model, spec, layout, self.geometry)


def rigid_model(model: mujoco.MjModel, data: mujoco.MjData, robot: int = 0) -> RigidModel:
    """The planar rigid-body model of robot ``robot`` from the compiled inertias (``body_mass``,
    ``body_inertia`` in the principal frames ``ximat``, ``xipos``), evaluated by ``mj_forward`` at the
    current state (level, as after a reset): mass, yaw inertia about the axle centre, the centre of
    mass ahead of the axle, one wheel's spin inertia (with the hinge's armature)."""
    mujoco.mj_forward(model, data)
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"robot_{robot}")
    origin, heading = data.xpos[root], data.xmat[root].reshape(3, 3)[:, 0]
    bodies = [b for b in range(model.nbody) if model.body_rootid[b] == root]
    m = J = md = 0.0
    for b in bodies:
        R = data.ximat[b].reshape(3, 3)
        inertia = R @ np.diag(model.body_inertia[b]) @ R.T
        arm = data.xipos[b] - origin
        m += model.body_mass[b]
        J += inertia[2, 2] + model.body_mass[b] * (arm[0] ** 2 + arm[1] ** 2)
        md += model.body_mass[b] * float(arm @ heading)
    wheel = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"robot_{robot}_wheel_l")
    R = data.ximat[wheel].reshape(3, 3)
    axis = data.xmat[wheel].reshape(3, 3)[:, 1]
    spin = float(axis @ (R @ np.diag(model.body_inertia[wheel]) @ R.T) @ axis)
    spin += float(model.dof_armature[model.jnt_dofadr[model.body_jntadr[wheel]]])
    return RigidModel(float(m), float(J), float(md / m), spin)


def lookahead_state(g: WheelGeometry, th: np.ndarray, p: np.ndarray, pd: np.ndarray):
    """``(X, Y)`` (N, 2), forward speed ``v`` and yaw rate ``w`` (N,) of unicycles at headings ``th``
    whose look-ahead points are at ``p`` moving at ``pd`` (plant units): ``[v, l w] = R(th)^T p'``,
    Robotarium's single-integrator-to-unicycle map."""
    e = np.column_stack([np.cos(th), np.sin(th)])
    e_perp = np.column_stack([-np.sin(th), np.cos(th)])
    return p - g.lookahead_m * e, np.sum(pd * e, axis=1), np.sum(pd * e_perp, axis=1) / g.lookahead_m


class DiffDrivePlant:
    """N differential-drive robots in a MuJoCo scene (:class:`~robots_nash.sim.plant.Plant`): strategies are
    the look-ahead points, in strategy units (``p = scale x + offset``).

    Parameters
    ----------
    scene : SceneInfo
        A wheeled scene (``build_scene(..., wheels=g)``).
    timestep_s : float
        MuJoCo's timestep (s).

    Attributes
    ----------
    P, V : (N, 3) arrays
        ``(X, Y, th)`` (m, rad) and ``(X', Y', w)`` (m/s, rad/s) of the axle centres.
    U : (N, 2) array
        The held ``(v', w')`` (m/s^2, rad/s^2).
    rigid : RigidModel
        The torque model's coefficients (from the compiled MJCF).
    stats : (N + 1, K) array
        The realism counters (:data:`~robots_nash.physics.wheel_step.STAT_FIELDS`).
    """

    def __init__(self, scene: SceneInfo, timestep_s: float):
        g = scene.wheels
        self.scene, self.model, self.geometry = scene, scene.model, g
        self.data = mujoco.MjData(self.model)
        self.n_agents, self.dim = scene.n_agents, 2
        self.scale, self.offset = scene.scale, scene.offset
        self.headings0 = headings(g, self.n_agents)
        N, m = self.n_agents, self.model
        self.P, self.V, self.U = np.zeros((N, 3)), np.zeros((N, 3)), np.zeros((N, 2))
        self._u, self._pd, self._tau = np.zeros((N, 2)), np.zeros((N, 2)), np.zeros((N, 2))
        self.stats = np.zeros((N + 1, len(ws.STAT_FIELDS)))
        obj = mujoco.mjtObj
        spin = names_to_ids(m, obj.mjOBJ_JOINT, [f"robot_{i}_spin_{s}" for i in range(N) for s in "lr"])
        roots = names_to_ids(m, obj.mjOBJ_JOINT, [f"robot_{i}_root" for i in range(N)])
        #: per robot: the free joint's qpos and dof addresses, the wheels' dofs and motors (left, right)
        self._adr = np.column_stack([m.jnt_qposadr[roots], m.jnt_dofadr[roots], m.jnt_dofadr[spin].reshape(N, 2),
                                     scene.actuator_ids]).astype(np.int64)
        self._sensor = m.nsensor > 0
        self._ctx(timestep_s)
        self.warnings: list[str] = []
        self.unstable, self.instability, self.hook_reason = False, "", ""
        self._seen = np.zeros(len(self.data.warning), dtype=np.int64)
        self.reset(np.zeros((N, 2)), np.zeros((N, 2)))
        self.rigid = rigid_model(self.model, self.data)
        self.floats[3:6] = self.rigid.effective(g.wheel_radius_m, g.half_axle_m)

    def _ctx(self, h: float) -> None:
        """The context arrays of :data:`~robots_nash.physics.wheel_step.wheel_step` (their addresses are the
        C step's arguments; every buffer they point to lives as long as this plant)."""
        g, d, m = self.geometry, self.data, self.model
        self._sensordata = d.sensordata if self._sensor else np.zeros(1)
        addr = {"mj_step": mj_step_address() or 0, "model": m._address, "data": d._address,
                "qpos": ws.address(d.qpos), "qvel": ws.address(d.qvel), "ctrl": ws.address(d.ctrl),
                "sensordata": ws.address(self._sensordata), "P": ws.address(self.P), "V": ws.address(self.V),
                "U": ws.address(self.U), "u": ws.address(self._u), "pd": ws.address(self._pd),
                "stats": ws.address(self.stats), "adr": ws.address(self._adr), "N": self.n_agents, "substeps": 1,
                "substep": 0, "sensor": int(self._sensor), "nq": m.nq, "nv": m.nv, "nu": m.nu, "raw": 0,
                "tau": ws.address(self._tau)}
        self.ints = np.array([addr.get(k, 0) for k in ws.I_FIELDS], dtype=np.int64)
        self._body = ws.BodyRecord(self.ints, ws.I_FIELDS.index(ws.REC_FIELDS[0]), self.n_agents)
        self.floats = np.array([g.lookahead_m, g.wheel_radius_m, g.half_axle_m, 0.0, 0.0, 0.0, g.max_wheel_torque_Nm,
                                g.max_wheel_speed_rad_s, h, self.scale], dtype=float)
        self._step = ws.c_call(ws.wheel_step.address)

    @property
    def time_s(self) -> float:
        """Simulated time (s) since the last :meth:`reset`."""
        return float(self.data.time)

    def reset(self, x0: np.ndarray, v0: np.ndarray) -> None:
        """Put the look-ahead points at ``x0`` moving at ``v0`` (N, 2, strategy units), the robots level on
        the floor at their initial headings, wheels rolling; time 0, counters zeroed."""
        x0 = check_state_shape("x0", x0, self.n_agents, 2)
        v0 = check_state_shape("v0", v0, self.n_agents, 2)
        g, th = self.geometry, self.headings0
        xy, v, w = lookahead_state(g, th, self.scale * x0 + self.offset, self.scale * v0)
        mujoco.mj_resetData(self.model, self.data)
        q, dof = self._adr[:, 0], self._adr[:, 1]
        qpos, qvel = self.data.qpos, self.data.qvel
        for k, col in enumerate((xy[:, 0], xy[:, 1], np.full(self.n_agents, g.wheel_radius_m), np.cos(th / 2),
                                 0 * th, 0 * th, np.sin(th / 2))):
            qpos[q + k] = col
        qvel[dof], qvel[dof + 1], qvel[dof + 5] = v * np.cos(th), v * np.sin(th), w
        qvel[self._adr[:, 2]] = (v - g.half_axle_m * w) / g.wheel_radius_m
        qvel[self._adr[:, 3]] = (v + g.half_axle_m * w) / g.wheel_radius_m
        mujoco.mj_forward(self.model, self.data)
        self.P[:] = np.column_stack([xy, th])
        self.V[:] = np.column_stack([v * np.cos(th), v * np.sin(th), w])
        self.U[:] = 0.0
        self.stats[:] = 0.0
        self.ints[ws.I_FIELDS.index("substep")] = 0
        self._body.stop()
        self.warnings, self.unstable, self.instability = [], False, ""
        self._seen[:] = 0

    def positions(self) -> np.ndarray:
        """The look-ahead points (N, 2), strategy units (nan once MuJoCo reported an instability)."""
        return self._lookahead()[0]

    def velocities(self) -> np.ndarray:
        """The look-ahead points' velocities (N, 2), strategy units / s (nan once unstable)."""
        return self._lookahead()[1]

    def _lookahead(self) -> tuple[np.ndarray, np.ndarray]:
        if self.unstable:
            return np.full((self.n_agents, 2), np.nan), np.full((self.n_agents, 2), np.nan)
        return lookahead_point(self.P, self.V, self.geometry.lookahead_m, self.offset, self.scale)

    def apply(self, u: np.ndarray) -> None:
        """Hold ``u`` (N, 2, strategy units / s^2): ``U = (v', w')`` as the compiled loop writes it."""
        u = check_state_shape("u", u, self.n_agents, 2)
        self.U[:] = lookahead_actuation(self.P, self.V, u, self.geometry.lookahead_m, self.scale)

    def step(self, dt: float) -> None:
        """Advance ``dt`` s: ``dt / timestep`` calls of the C step (the compiled loop's own calls)."""
        n = substeps(self.model, dt)
        self.ints[ws.I_FIELDS.index("substeps")] = n
        for _ in range(n):
            self._step(ws.address(self.ints), ws.address(self.floats))
        self.advanced(1, dt)

    def compiled_form(self, dt: float) -> PlantForm | None:
        """The form the loop steps: ``MAP_LOOKAHEAD`` on ``P``, ``V``, ``U``, and the C step
        :data:`~robots_nash.physics.wheel_step.wheel_step` ``dt / timestep`` times (None when the MuJoCo
        library was not found: :attr:`hook_reason`; then :meth:`step` cannot run either)."""
        if mj_step_address() is None:
            self.hook_reason = "the MuJoCo shared library that the bindings use was not found"
            raise ParameterError("plant.robot", "a MuJoCo library the compiled C step can call", "none found")
        n = substeps(self.model, dt)
        self.ints[ws.I_FIELDS.index("substeps")] = n
        return c_step_form(self.P, self.V, self.U, (ws.wheel_step.address, ws.address(self.ints),
                                                    ws.address(self.floats)), n, offset=self.offset,
                           scale=self.scale, alarm=instability_counters(self.data), map=MAP_LOOKAHEAD,
                           lookahead=self.geometry.lookahead_m)

    def advanced(self, n_steps: int, dt: float) -> None:
        """After a chunk of steps: MuJoCo's warnings into :attr:`warnings` (an instability marks the plant
        unstable)."""
        unstable, self.instability = read_warnings(self.data, self._seen, self.warnings, self.instability)
        self.unstable |= unstable

    def push(self, agent: int, displacement: np.ndarray) -> None:
        """Move robot ``agent`` by ``displacement`` (2,) strategy units now (velocity unchanged)."""
        q = self._adr[agent, 0]
        self.data.qpos[q:q + 2] += self.scale * np.asarray(displacement, dtype=float)
        self.P[agent, :2] = self.data.qpos[q:q + 2]
        mujoco.mj_forward(self.model, self.data)

    def contact_stats(self) -> dict | None:
        """Robot-robot (chassis) contacts since the last :meth:`reset`, from the contact sensor, or None
        when ``collisions`` is off: ``contact_substeps``, ``contacts`` (summed over substeps),
        ``max_simultaneous``."""
        if not self._sensor:
            return None
        return contact_counts(self.stats[self.n_agents])

    def drive_wheels(self, torques: np.ndarray | None) -> None:
        """Drive the motors with these raw torques (N, 2: left, right; N m; still saturated) instead of the
        torque model's, until called with None. The look-ahead law is then bypassed: ``u`` no longer acts,
        and the linearisation error measures how far ``p''`` is from it."""
        raw = torques is not None
        if raw:
            self._tau[:] = check_state_shape("torques", torques, self.n_agents, 2)
        self.ints[ws.I_FIELDS.index("raw")] = int(raw)

    def headings(self) -> np.ndarray:
        """The current headings ``th`` (N,) rad."""
        return self.P[:, 2].copy()

    #: Floats per robot per record row that :meth:`start_record` keeps (the memory budget counts them).
    recorded_floats = ws.BodyRecord.FLOATS

    def start_record(self, record_every: int, n_steps: int) -> None:
        """Record the true headings and wheel speeds at the record steps of a run of ``n_steps`` loop steps
        (every ``record_every`` and the last; row 0: now): the C step writes them
        (:class:`~robots_nash.physics.wheel_step.BodyRecord`). A :meth:`reset` stops it."""
        self._body.start(record_every, n_steps, self.P[:, 2], self.wheel_speeds())

    def body_record(self, steps: np.ndarray, copy: bool = True) -> dict[str, np.ndarray] | None:
        """``headings`` (T, N) rad and ``wheel_speeds`` (T, N, 2) rad/s (left, right; the hinge joints'
        ``qvel``) at the loop steps ``steps`` (T,) of the run's record, None when :meth:`start_record` was
        not called since the last :meth:`reset` (see :meth:`~robots_nash.physics.wheel_step.BodyRecord.aligned`)."""
        return self._body.aligned(steps, copy)

    def wheel_speeds(self) -> np.ndarray:
        """The wheel speeds (N, 2) rad/s, (left, right)."""
        return np.column_stack([self.data.qvel[self._adr[:, 2]], self.data.qvel[self._adr[:, 3]]])

    def realism_stats(self) -> dict:
        """Where the wheels could not deliver ``u``, over every MuJoCo substep since the last reset.

        ``torque_saturated`` / ``speed_limited``: ``substeps`` (robot-substeps with a wheel at the torque
        limit / cut by the torque-speed line), ``robots`` (how many robots ever), ``per_robot``;
        ``slip_m_s``: ``rms``, ``max`` of the largest tyre slip or sideways skid speed (m/s);
        ``linearisation_error``: ``rms``, ``max`` of ``||p'' - u||`` (strategy units / s^2), ``p''`` the
        look-ahead point's mean acceleration over the substep; ``substeps``; the model used, the initial and
        the final headings (rad; :meth:`body_record` has them all).
        """
        st, N = self.stats[:self.n_agents], self.n_agents
        samples = max(1.0, float(st[:, 6].sum()))

        def counted(col: int) -> dict:
            per = st[:, col].astype(int)
            return {"substeps": int(per.sum()), "robots": int(np.count_nonzero(per)), "per_robot": per.tolist()}

        g = self.geometry
        return {"robot": "diff_drive", "substeps": int(st[:, 6].max()) if N else 0,
                "torque_saturated": counted(0), "speed_limited": counted(1),
                "linearisation_error": {"rms": float(np.sqrt(st[:, 2].sum() / samples)), "max": float(st[:, 3].max())},
                "slip_m_s": {"rms": float(np.sqrt(st[:, 4].sum() / samples)), "max": float(st[:, 5].max())},
                "max_wheel_torque_Nm": g.max_wheel_torque_Nm, "max_wheel_speed_rad_s": g.max_wheel_speed_rad_s,
                "lookahead_m": g.lookahead_m, "wheel_radius_m": g.wheel_radius_m, "half_axle_m": g.half_axle_m,
                "scale": self.scale, "headings0_rad": self.headings0.tolist(),
                "final_headings_rad": self.P[:, 2].tolist(), "rigid_model": self.rigid._asdict()}


def make_diff_drive_plant(n_agents: int, dim: int, options: object, *, dt_s: float, **scene_kwargs) -> DiffDrivePlant:
    """A :class:`DiffDrivePlant` of a ``[plant]`` table (``robot = "diff_drive"``): its geometry
    (:func:`~robots_nash.physics.wheels.geometry_from_options`), the scene options of the MuJoCo plant
    (:data:`~robots_nash.physics.mujoco_plant.SCENE_OPTIONS`), substeps of at most
    :data:`WHEEL_MAX_TIMESTEP_S`. Raises :class:`ParameterError` naming the field of a bad geometry."""
    if dim != 2:
        raise ParameterError("dim", "2 (wheeled robots move in the plane)", dim)
    if not (np.isfinite(dt_s) and dt_s > 0):
        raise ParameterError("dt_s", "finite > 0", dt_s)
    g = geometry_from_options(options)
    for field, expected, got in geometry_problems(g, n_agents):
        raise ParameterError(field, expected, got)
    timestep = dt_s / np.ceil(dt_s / WHEEL_MAX_TIMESTEP_S - DT_RTOL)
    skip = ("robot_radius_m", "mass_kg", "ctrl_limit", "damping", "friction")
    kwargs = {k: getattr(options, k) for k in SCENE_OPTIONS if hasattr(options, k) and k not in skip} | scene_kwargs
    scene = build_scene(n_agents, 2, timestep_s=float(timestep), wheels=WheeledBodies(g), **kwargs)
    return DiffDrivePlant(scene, float(timestep))

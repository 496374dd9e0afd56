"""The geometry of a differential-drive robot and its rigid-body model, without MuJoCo.

A wheeled robot is a body on two driven wheels (radius ``r``, axle length ``2 b``) and two ball
casters, steered at its look-ahead point ``p = (X, Y) + l (cos th, sin th)``, ``l`` ahead of the
axle centre (Robotarium's projection distance). :class:`WheelGeometry` holds the dimensions, the
motor limits and the initial headings; :data:`PRESETS` the two robots it ships (TurtleBot3
Burger, the default, and Robotarium's GRITSbot); :func:`geometry_problems` checks a ``[plant]``
table against them (one ``"plant.<field>: expected ..., got ..."`` per problem).

The torque model (:class:`RigidModel`): with forward speed ``v`` of the axle centre, yaw rate ``w``,
total mass ``m``, yaw inertia ``J`` about the axle centre, the centre of mass ``d`` ahead of the
axle and each wheel's spin inertia ``I_w``, rolling without slip gives (Lagrange, quasi-velocities
``v, w``)::

    (m + 2 I_w / r^2) v' - m d w^2     = (tau_R + tau_L) / r
    (J + 2 I_w b^2 / r^2) w' + m d v w = b (tau_R - tau_L) / r

so the wheel torques that realise ``(v', w')`` are
``tau_R,L = r / 2 (F +- T / b)`` with ``F``, ``T`` the left-hand sides. The inertias are read from
the compiled MJCF (:func:`robots_nash.physics.diff_drive.rigid_model`).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from ..errors import ParameterError

__all__ = ["CASTER_GAP_M", "PRESETS", "RigidModel", "WheelGeometry", "body_frames", "geometry_from_options",
           "geometry_problems", "headings", "reconstruct_headings", "wheel_arrays"]

#: Height of the casters above the floor while the robot stands level (m): the wheels carry the
#: weight and a caster only catches the body when it pitches.
CASTER_GAP_M = 0.0


@dataclass(frozen=True)
class WheelGeometry:
    """Dimensions, limits and initial headings of N identical differential-drive robots.

    Attributes
    ----------
    lookahead_m : float
        ``l``, distance of the steered point ahead of the axle centre (m), > 0.
    wheel_radius_m : float
        ``r`` (m), less than ``body_radius_m``.
    axle_length_m : float
        ``2 b``, distance between the wheel centres (m); the wheels lie inside the body.
    body_radius_m : float
        Radius of the cylindrical body (m): robot-robot contacts start at twice this.
    mass_kg : float
        Total mass (m), body, wheels and casters.
    wheel_width_m : float
        Width of each wheel (m).
    max_wheel_torque_Nm : float
        Motor torque limit (N m) of each wheel.
    max_wheel_speed_rad_s : float
        No-load speed (rad/s): a motor's torque in the direction it turns falls linearly to 0 there.
    heading0_rad : float, sequence or "random"
        Initial heading of every robot (rad), one per robot, or "random" (uniform, ``heading_seed``).
    heading_seed : int
        Seed of the random headings.
    wheel_friction : float
        Sliding friction coefficient of the tyres on the floor (the casters': 0.02).
    """

    lookahead_m: float = 0.1
    wheel_radius_m: float = 0.033
    axle_length_m: float = 0.16
    body_radius_m: float = 0.105
    mass_kg: float = 1.0
    wheel_width_m: float = 0.018
    max_wheel_torque_Nm: float = 1.4
    max_wheel_speed_rad_s: float = 6.4
    heading0_rad: float | tuple[float, ...] | str = 0.0
    heading_seed: int = 0
    wheel_friction: float = 1.0

    @property
    def half_axle_m(self) -> float:
        """``b`` (m)."""
        return 0.5 * self.axle_length_m


#: The shipped robots. ``turtlebot3_burger``: ROBOTIS TurtleBot3 Burger (wheel radius 0.033 m,
#: axle 0.160 m, ~1 kg, body radius 0.105 m; Dynamixel XL430-W250 at 12 V: stall torque 1.4 N m,
#: no-load speed 61 rpm = 6.4 rad/s). ``gritsbot``: Robotarium's GRITSbot X (wheel radius 0.016 m,
#: base length 0.105 m, body radius 0.06 m (its 0.11 m width with the wheels inside), ~0.15 kg;
#: Robotarium's wheel speed limit 0.2 m/s / 0.016 m = 12.5 rad/s; projection distance 0.05 m).
PRESETS: dict[str, WheelGeometry] = {
    "turtlebot3_burger": WheelGeometry(),
    "gritsbot": WheelGeometry(lookahead_m=0.05, wheel_radius_m=0.016, axle_length_m=0.105, body_radius_m=0.06,
                              mass_kg=0.15, wheel_width_m=0.008, max_wheel_torque_Nm=0.05,
                              max_wheel_speed_rad_s=12.5),
}

#: ``[plant]`` fields that override a preset's value when given (None: the preset's).
_OVERRIDES = ("lookahead_m", "wheel_radius_m", "axle_length_m", "body_radius_m", "max_wheel_torque_Nm",
              "max_wheel_speed_rad_s")


def geometry_from_options(options: object) -> WheelGeometry:
    """The :class:`WheelGeometry` of a ``[plant]`` table: its ``preset`` with the fields the table sets (not
    None): ``lookahead_m`` ... ``max_wheel_speed_rad_s``, ``body_radius_m``, ``body_mass_kg`` (the mass)."""
    name = getattr(options, "preset", None) or "turtlebot3_burger"
    if name not in PRESETS:
        raise ParameterError("preset", f"one of {sorted(PRESETS)}", name)
    base = PRESETS[name]
    changes = {k: getattr(options, k) for k in _OVERRIDES if getattr(options, k, None) is not None}
    if getattr(options, "body_mass_kg", None) is not None:
        changes["mass_kg"] = float(options.body_mass_kg)
    heading = getattr(options, "heading0_rad", None)
    heading = 0.0 if heading is None else heading
    changes["heading0_rad"] = tuple(heading) if isinstance(heading, (list, tuple)) else heading
    changes["heading_seed"] = int(getattr(options, "heading_seed", None) or 0)
    return replace(base, **changes)


def geometry_problems(g: WheelGeometry, n_agents: int | None = None) -> list[tuple[str, str, object]]:
    """What is wrong with ``g``: ``(field, expected, got)`` per problem (the ``[plant]`` field's name),
    [] when nothing."""
    out: list[tuple[str, str, object]] = []
    for name in ("lookahead_m", "wheel_radius_m", "axle_length_m", "body_radius_m", "mass_kg",
                 "max_wheel_torque_Nm", "max_wheel_speed_rad_s"):
        val = getattr(g, name)
        if not (np.isfinite(val) and val > 0):
            out.append(("body_mass_kg" if name == "mass_kg" else name, "> 0", val))
    if out:
        return out
    if g.wheel_radius_m >= g.body_radius_m:
        out.append(("wheel_radius_m", f"less than the body radius (body_radius_m = {g.body_radius_m:g} m)",
                    g.wheel_radius_m))
    if g.half_axle_m + 0.5 * g.wheel_width_m >= g.body_radius_m:
        out.append(("axle_length_m", f"the wheels (width {g.wheel_width_m:g} m) inside the body: axle_length_m / 2 "
                    f"+ width / 2 < body_radius_m = {g.body_radius_m:g} m", g.axle_length_m))
    if g.axle_length_m <= g.wheel_width_m:
        out.append(("axle_length_m", f"more than the wheel width {g.wheel_width_m:g} m", g.axle_length_m))
    h = g.heading0_rad
    if isinstance(h, str):
        if h != "random":
            out.append(("heading0_rad", "a number, one per robot or \"random\"", h))
    elif isinstance(h, tuple):
        if n_agents is not None and len(h) != n_agents:
            out.append(("heading0_rad", f"{n_agents} headings (one per robot)", f"{len(h)} headings"))
        elif not all(np.isfinite(x) for x in h):
            out.append(("heading0_rad", "finite numbers", list(h)))
    elif not np.isfinite(h):
        out.append(("heading0_rad", "a finite number", h))
    return out


def headings(g: WheelGeometry, n_agents: int) -> np.ndarray:
    """The initial headings (N,) rad of ``g``: one value for all, one per robot, or seeded uniform in
    [-pi, pi) (``numpy.random.default_rng(heading_seed)``)."""
    h = g.heading0_rad
    if isinstance(h, str):
        return np.random.default_rng(g.heading_seed).uniform(-np.pi, np.pi, n_agents)
    arr = np.broadcast_to(np.asarray(h, dtype=float), (n_agents,)).copy()
    return arr


class RigidModel(NamedTuple):
    """The planar rigid-body model of one robot (SI units), read from the compiled MJCF.

    Attributes
    ----------
    mass_kg : float
        ``m``, total.
    yaw_inertia : float
        ``J`` (kg m^2) about the vertical through the axle centre.
    com_ahead_m : float
        ``d``, the centre of mass ahead of the axle centre (m).
    wheel_inertia : float
        ``I_w`` (kg m^2), one wheel about its axle (with the joint's armature).
    """

    mass_kg: float
    yaw_inertia: float
    com_ahead_m: float
    wheel_inertia: float

    def effective(self, r: float, b: float) -> tuple[float, float, float]:
        """``(m + 2 I_w / r^2, J + 2 I_w b^2 / r^2, m d)``: the coefficients of the torque map."""
        return (self.mass_kg + 2 * self.wheel_inertia / r**2,
                self.yaw_inertia + 2 * self.wheel_inertia * b**2 / r**2, self.mass_kg * self.com_ahead_m)


def reconstruct_headings(times: np.ndarray, velocities: np.ndarray, theta0: np.ndarray, lookahead_m: float,
                         scale: float = 1.0) -> np.ndarray:
    """Headings (T, N) rad along a record of look-ahead velocities, from the initial headings.

    A unicycle's look-ahead point moves at ``p' = R(th) [v, l w]^T``, so ``th' = w = (-sin th, cos th) . p' / l``:
    integrated with classical RK4 over each record interval, ``p'`` (``scale * velocities``, (T, N, 2))
    linear in between. Exact for the ideal twin up to that interpolation; a wheeled robot that skids
    sideways, or is turned by a bump, drifts from it. ``trajectory.npz`` does not use it: the plants record
    the true headings (:attr:`~robots_nash.sim.record.RunRecord.headings`); it says what the look-ahead
    record alone implies, e.g. to measure how far the bodies turned without their look-ahead points
    saying so.
    """
    t = np.asarray(times, dtype=float)
    pd = scale * np.asarray(velocities, dtype=float)
    out = np.empty(pd.shape[:2])
    th = np.asarray(theta0, dtype=float).copy()
    out[0] = th

    def rate(th, q):
        return (np.cos(th) * q[:, 1] - np.sin(th) * q[:, 0]) / lookahead_m

    for k in range(1, len(t)):
        h, a, b = t[k] - t[k - 1], pd[k - 1], pd[k]
        mid = 0.5 * (a + b)
        k1 = rate(th, a)
        k2 = rate(th + 0.5 * h * k1, mid)
        k3 = rate(th + 0.5 * h * k2, mid)
        k4 = rate(th + h * k3, b)
        th = th + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k] = th
    return out


def wheel_arrays(record) -> dict[str, np.ndarray]:
    """The ``trajectory.npz`` members of a wheeled run ({} for point masses): ``headings`` (T, N) rad and
    ``wheel_speeds`` (T, N, 2) rad/s, (left, right), as the plant recorded them at the record steps
    (:attr:`~robots_nash.sim.record.RunRecord.headings`, :attr:`~robots_nash.sim.record.RunRecord.wheel_speeds`:
    MuJoCo's true body yaw and wheel joint velocities, or the ideal twin's exact state)."""
    th, speeds = getattr(record, "headings", None), getattr(record, "wheel_speeds", None)
    if th is None or speeds is None:
        return {}
    return {"headings": np.asarray(th, dtype=float), "wheel_speeds": np.asarray(speeds, dtype=float)}


def body_frames(scene, record, t_frames: np.ndarray, X: np.ndarray):
    """``(qpos_adr, qpos)`` that draw wheeled bodies at frame times ``t_frames`` (F,): each robot's free joint
    (7 coordinates: axle centre at ``scale X + offset - l (cos th, sin th)``, height ``r``, yaw quaternion), with
    the recorded true headings (:attr:`~robots_nash.sim.record.RunRecord.headings`, unwrapped) interpolated
    between the finite rows; ``X`` (F, N, 2) the look-ahead points at the frames. None for a scene of point
    masses or a record without headings."""
    g, recorded = getattr(scene, "wheels", None), getattr(record, "headings", None)
    if g is None or recorded is None:
        return None
    recorded = np.asarray(recorded, dtype=float)
    finite = np.isfinite(recorded).all(axis=1)  # a diverged run's appended last row has none
    if not finite.any():
        return None
    th_rec = np.unwrap(recorded[finite], axis=0)
    times = np.asarray(record.times_s, dtype=float)[finite]
    th = np.stack([np.interp(t_frames, times, th_rec[:, i]) for i in range(th_rec.shape[1])], axis=1)
    p = scene.scale * np.asarray(X, dtype=float) + scene.offset
    F, N = th.shape
    q = np.empty((F, N, 7))
    q[..., 0] = p[..., 0] - g.lookahead_m * np.cos(th)
    q[..., 1] = p[..., 1] - g.lookahead_m * np.sin(th)
    q[..., 2] = g.wheel_radius_m
    q[..., 3], q[..., 4], q[..., 5], q[..., 6] = np.cos(th / 2), 0.0, 0.0, np.sin(th / 2)
    adr = (np.asarray(scene.qpos_adr)[:, :1] + np.arange(7)).ravel()
    return adr, q.reshape(F, N * 7)

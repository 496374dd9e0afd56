"""The compiled steps of wheeled robots: C-callable functions ``void f(void *ints, void *floats)``.

The loop steps a plant with ``MAP_LOOKAHEAD`` by writing the unicycle accelerations ``U = (v', w')``
(N, 2) that make the look-ahead point's acceleration ``p'' = u`` and calling the plant's C step
(:func:`robots_nash.sim.phases.io.plant_step`). Both steps here are numba ``cfunc`` s whose two
arguments are the addresses of a plant's own int64 and float64 context arrays (layouts:
``I_*`` and ``F_*`` below), so the loop runs them with no Python per step:

* :data:`wheel_step` (the MuJoCo robot): at the first substep of a loop step it recovers the rule's
  ``u`` from ``U`` and the state (``u = R(th) [v' - l w^2, l w' + v w]^T / scale``) and holds it; at
  every substep it recomputes ``(v', w')`` from the current state, maps them to wheel torques with
  the rigid-body model (:mod:`robots_nash.physics.wheels`), saturates them (torque limit, then the
  motor's linear torque-speed line), calls ``mj_step`` and reads ``(X, Y, th)``, ``(X', Y', w)``
  back from the free joint. It also keeps the realism counters (:data:`STAT_FIELDS`).
* :data:`twin_step` (the ideal twin): one classical RK4 step of the exact unicycle
  ``X' = v cos th, Y' = v sin th, th' = w`` with ``(v', w')`` recomputed from the held ``u`` at every
  stage, so its look-ahead point is the double integrator up to RK4's error.

Both record the robots' true state at the loop's record steps (:class:`BodyRecord`, the context's
:data:`REC_FIELDS`): after the last substep of loop step ``k``, when ``k % record_every == 0`` or
``k == n_steps`` (the rule of :func:`robots_nash.sim.phases.io.check_and_record`), the heading ``th``
and the wheel speeds (left, right) go into the next row. The loop itself records nothing more, so its
per-step path is the same for every plant.
"""
from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import carray, cfunc, njit, types
from numba.extending import intrinsic

from ..sim.budget import record_rows
from ..sim.phases.io import call_c_step

__all__ = ["F_FIELDS", "I_FIELDS", "REC_FIELDS", "STAT_FIELDS", "TWIN_F_FIELDS", "TWIN_I_FIELDS", "BodyRecord",
           "address", "c_call", "lookahead_u", "twin_step", "wheel_step"]

#: The record part of both steps' int64 contexts (last in each): the addresses of the headings (R, N) rad
#: and wheel speeds (R, N, 2) rad/s, the loop steps finished since the record started, ``record_every``,
#: ``n_steps``, the rows written and the capacity R (0: recording nothing).
REC_FIELDS = ("rec_headings", "rec_wheel_speeds", "rec_step", "rec_every", "rec_n", "rec_row", "rec_cap")

#: int64 context of :data:`wheel_step`: addresses (MuJoCo's ``mj_step``, ``mjModel``, ``mjData``, the
#: ``qpos``, ``qvel``, ``ctrl`` and ``sensordata`` buffers, the plant's ``P``, ``V``, ``U``, held ``u``
#: (N, 2), scratch (N, 2), stats (N + 1, K) and index (N, 6) arrays), then N, substeps, the substep
#: counter, whether a contact sensor exists, the buffer sizes, and whether the raw torques at ``tau``
#: (N, 2, left and right, N m) replace the torque model (still saturated); then :data:`REC_FIELDS`.
I_FIELDS = ("mj_step", "model", "data", "qpos", "qvel", "ctrl", "sensordata", "P", "V", "U", "u", "pd",
            "stats", "adr", "N", "substeps", "substep", "sensor", "nq", "nv", "nu", "raw", "tau", *REC_FIELDS)
#: float64 context of :data:`wheel_step`: ``l``, ``r``, ``b``, ``m + 2 I_w / r^2``, ``J + 2 I_w b^2 / r^2``,
#: ``m d``, torque limit, no-load speed, timestep, scale (plant units per strategy unit).
F_FIELDS = ("ell", "r", "b", "m_eff", "j_eff", "md", "tau_max", "omega_max", "h", "scale")
#: Columns of the stats array, per robot (row N: the whole team's contact counters in columns 0-2):
#: substeps with a torque-saturated wheel, with a speed-limited wheel, the sum of squared and the
#: largest linearisation error ``||p'' - u||`` (strategy units / s^2), the sum of squared and the
#: largest slip speed (m/s), the number of substeps.
STAT_FIELDS = ("torque_saturated", "speed_limited", "lin_sq", "lin_max", "slip_sq", "slip_max", "samples")
#: int64 context of :data:`twin_step`: ``P``, ``V``, ``U`` addresses, N, then :data:`REC_FIELDS`.
TWIN_I_FIELDS = ("P", "V", "U", "N", *REC_FIELDS)
#: float64 context of :data:`twin_step`: ``l``, ``dt``, scale, and the wheel radius ``r`` and half axle
#: ``b`` (m) of the rolling wheel speeds it records.
TWIN_F_FIELDS = ("ell", "dt", "scale", "r", "b")

_I = {k: i for i, k in enumerate(I_FIELDS)}
_F = {k: i for i, k in enumerate(F_FIELDS)}
_NI, _NF, _NS = len(I_FIELDS), len(F_FIELDS), len(STAT_FIELDS)
_TNI, _TNF = len(TWIN_I_FIELDS), len(TWIN_F_FIELDS)
_REC, _TREC = _I["rec_headings"], TWIN_I_FIELDS.index("rec_headings")
#: Offsets of the record's counters from the start of its fields.
_R_STEP, _R_EVERY, _R_N, _R_ROW, _R_CAP = (REC_FIELDS.index(k) for k in ("rec_step", "rec_every", "rec_n", "rec_row",
                                                                         "rec_cap"))
(_QPOS, _QVEL, _CTRL, _SENS, _P, _V, _U, _UH, _PD, _ST, _ADR, _N, _SUB, _K, _HAS, _NQ, _NV, _NU, _RAW, _TAU) = (
    _I[k] for k in ("qpos", "qvel", "ctrl", "sensordata", "P", "V", "U", "u", "pd", "stats", "adr", "N",
                    "substeps", "substep", "sensor", "nq", "nv", "nu", "raw", "tau"))


@intrinsic
def _data_address(typingctx, arr):
    """The address of ``arr``'s first element (an int64)."""
    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        return builder.ptrtoint(ary.data, ir.IntType(64))

    return types.int64(arr), codegen


@njit(cache=True)
def address(arr) -> int:
    """The address of the data of the numpy array ``arr`` (which must stay alive while it is used)."""
    return _data_address(arr)


@njit(cache=True)
def _call(fn, a, b):
    call_c_step(np.uint64(fn), np.uint64(a), np.uint64(b))


def c_call(fn: int):
    """A Python callable ``f(a, b)`` of the C function ``void fn(void *a, void *b)`` at address ``fn``, the
    integers ``a`` and ``b`` passed as pointers (the Python path of a plant the loop steps by that function)."""
    return lambda a, b: _call(fn, a, b)


@intrinsic
def _ptr(typingctx, address):
    """The integer ``address`` as a ``void *`` (for :func:`numba.carray`)."""
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], ir.IntType(8).as_pointer())

    return types.voidptr(types.int64), codegen


@njit(cache=True, inline="always")
def lookahead_u(th, xd, yd, w, vdot, wdot, ell):
    """The look-ahead acceleration ``R(th) [v' - l w^2, l w' + v w]^T`` (plant units / s^2) of a unicycle
    at heading ``th``, world velocity ``(xd, yd)``, yaw rate ``w``, with accelerations ``(v', w')``."""
    c, s = math.cos(th), math.sin(th)
    v = xd * c + yd * s
    a1, a2 = vdot - ell * w * w, ell * wdot + v * w
    return c * a1 - s * a2, s * a1 + c * a2


@njit(cache=True, inline="always")
def _pose(qpos, qvel, q, d):
    """``(X, Y, th, X', Y', w)`` of the free joint at ``qpos[q:q + 7]``, ``qvel[d:d + 6]``: ``th`` the
    heading of the body's x axis in the plane, ``w`` the world yaw rate (MuJoCo's angular velocity of a
    free joint is in the body frame)."""
    qw, qx, qy, qz = qpos[q + 3], qpos[q + 4], qpos[q + 5], qpos[q + 6]
    th = math.atan2(2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qy * qy + qz * qz))
    w = (2.0 * (qx * qz - qw * qy) * qvel[d + 3] + 2.0 * (qy * qz + qw * qx) * qvel[d + 4]
         + (1.0 - 2.0 * (qx * qx + qy * qy)) * qvel[d + 5])
    return qpos[q], qpos[q + 1], th, qvel[d], qvel[d + 1], w


@njit(cache=True, inline="always")
def _limit(tau, omega, tau_max, omega_max):
    """``(torque, torque-saturated, speed-limited)``: ``tau`` clipped to +-``tau_max``, then, in the
    direction the wheel turns at ``omega``, to ``tau_max (1 - |omega| / omega_max)`` (>= 0)."""
    sat = abs(tau) > tau_max
    t = max(-tau_max, min(tau_max, tau))
    slow = False
    if t * omega > 0.0:
        room = tau_max * max(0.0, 1.0 - abs(omega) / omega_max)
        if abs(t) > room:
            t = room if t > 0.0 else -room
            slow = True
    return t, sat, slow


@njit(cache=True)
def _gather(qpos, qvel, adr, P, V, uh, pd, st, fv):
    """``P``, ``V`` from the free joints after a substep, and the linearisation error and slip of it."""
    ell, r, b, h, scale = fv[0], fv[1], fv[2], fv[8], fv[9]
    for i in range(P.shape[0]):
        X, Y, th, xd, yd, w = _pose(qpos, qvel, adr[i, 0], adr[i, 1])
        P[i, 0], P[i, 1], P[i, 2] = X, Y, th
        V[i, 0], V[i, 1], V[i, 2] = xd, yd, w
        c, s = math.cos(th), math.sin(th)
        ex = ((xd - ell * w * s - pd[i, 0]) / h - uh[i, 0]) / scale
        ey = ((yd + ell * w * c - pd[i, 1]) / h - uh[i, 1]) / scale
        e2 = ex * ex + ey * ey
        v, lateral = xd * c + yd * s, yd * c - xd * s
        slip = max(abs(r * qvel[adr[i, 3]] - (v + b * w)), abs(r * qvel[adr[i, 2]] - (v - b * w)), abs(lateral))
        st[i, 2] += e2
        st[i, 3] = max(st[i, 3], math.sqrt(e2))
        st[i, 4] += slip * slip
        st[i, 5] = max(st[i, 5], slip)
        st[i, 6] += 1.0


@njit(cache=True, inline="always")
def _record_row(iv, at):
    """Count a finished loop step ``k`` (in the context's :data:`REC_FIELDS`, from ``iv[at]``) and
    return the record row due now, -1 when none: ``k % record_every == 0 or k == n_steps`` while rows remain."""
    k = iv[at + _R_STEP] + 1
    iv[at + _R_STEP] = k
    row = iv[at + _R_ROW]
    if row >= iv[at + _R_CAP] or (k % iv[at + _R_EVERY] != 0 and k != iv[at + _R_N]):
        return -1
    iv[at + _R_ROW] = row + 1
    return row


@njit(cache=True)
def _record_wheels(iv, P, qvel, adr, row):
    """Row ``row`` of the record: the headings ``P[:, 2]`` (MuJoCo's yaw of each free joint) and the hinge
    joints' ``qvel`` (left, right)."""
    n, cap = P.shape[0], iv[_REC + _R_CAP]
    th = carray(_ptr(iv[_REC]), (cap, n), dtype=np.float64)
    speeds = carray(_ptr(iv[_REC + 1]), (cap, n, 2), dtype=np.float64)
    for i in range(n):
        th[row, i] = P[i, 2]
        speeds[row, i, 0], speeds[row, i, 1] = qvel[adr[i, 2]], qvel[adr[i, 3]]


@cfunc(types.void(types.voidptr, types.voidptr), cache=True)
def wheel_step(ints_p, floats_p):
    """One MuJoCo substep of N wheeled robots under the held look-ahead accelerations (see the module)."""
    iv = carray(ints_p, _NI, dtype=np.int64)
    fv = carray(floats_p, _NF, dtype=np.float64)
    n = iv[_N]
    qpos = carray(_ptr(iv[_QPOS]), iv[_NQ], dtype=np.float64)
    qvel = carray(_ptr(iv[_QVEL]), iv[_NV], dtype=np.float64)
    ctrl = carray(_ptr(iv[_CTRL]), iv[_NU], dtype=np.float64)
    P = carray(_ptr(iv[_P]), (n, 3), dtype=np.float64)
    V = carray(_ptr(iv[_V]), (n, 3), dtype=np.float64)
    U = carray(_ptr(iv[_U]), (n, 2), dtype=np.float64)
    uh = carray(_ptr(iv[_UH]), (n, 2), dtype=np.float64)
    pd = carray(_ptr(iv[_PD]), (n, 2), dtype=np.float64)
    st = carray(_ptr(iv[_ST]), (n + 1, _NS), dtype=np.float64)
    adr = carray(_ptr(iv[_ADR]), (n, 6), dtype=np.int64)
    tau = carray(_ptr(iv[_TAU]), (n, 2), dtype=np.float64)
    raw = iv[_RAW] != 0
    ell, r, b, m_eff, j_eff, md = fv[0], fv[1], fv[2], fv[3], fv[4], fv[5]
    tau_max, omega_max = fv[6], fv[7]
    if iv[_K] == 0:  # the loop wrote U for this state: recover and hold its u (plant units)
        for i in range(n):
            uh[i, 0], uh[i, 1] = lookahead_u(P[i, 2], V[i, 0], V[i, 1], V[i, 2], U[i, 0], U[i, 1], ell)
    iv[_K] = (iv[_K] + 1) % iv[_SUB]
    for i in range(n):
        X, Y, th, xd, yd, w = _pose(qpos, qvel, adr[i, 0], adr[i, 1])
        c, s = math.cos(th), math.sin(th)
        v = xd * c + yd * s
        a1 = c * uh[i, 0] + s * uh[i, 1]
        a2 = c * uh[i, 1] - s * uh[i, 0]
        force = m_eff * (a1 + ell * w * w) - md * w * w
        torque = j_eff * (a2 - v * w) / ell + md * v * w
        want_r = tau[i, 1] if raw else 0.5 * r * (force + torque / b)
        want_l = tau[i, 0] if raw else 0.5 * r * (force - torque / b)
        tr, sat_r, slow_r = _limit(want_r, qvel[adr[i, 3]], tau_max, omega_max)
        tl, sat_l, slow_l = _limit(want_l, qvel[adr[i, 2]], tau_max, omega_max)
        ctrl[adr[i, 4]], ctrl[adr[i, 5]] = tl, tr
        st[i, 0] += 1.0 if sat_r or sat_l else 0.0
        st[i, 1] += 1.0 if slow_r or slow_l else 0.0
        pd[i, 0], pd[i, 1] = xd - ell * w * s, yd + ell * w * c
    call_c_step(np.uint64(iv[0]), np.uint64(iv[1]), np.uint64(iv[2]))
    if iv[_HAS]:
        found = carray(_ptr(iv[_SENS]), 1, dtype=np.float64)[0]
        st[n, 0] += 1.0 if found > 0 else 0.0
        st[n, 1] += found
        st[n, 2] = max(st[n, 2], found)
    _gather(qpos, qvel, adr, P, V, uh, pd, st, fv)
    if iv[_K] == 0:  # the loop step's last substep: its record row, if one is due
        row = _record_row(iv, _REC)
        if row >= 0:
            _record_wheels(iv, P, qvel, adr, row)


@njit(cache=True, inline="always")
def _unicycle_rate(th, v, w, ux, uy, ell):
    """``(X', Y', th', v', w')`` of the unicycle whose look-ahead point accelerates at ``(ux, uy)``."""
    c, s = math.cos(th), math.sin(th)
    return v * c, v * s, w, c * ux + s * uy + ell * w * w, (c * uy - s * ux - v * w) / ell


@njit(cache=True)
def _record_twin(iv, P, V, r, b, row):
    """Row ``row`` of the twin's record: its headings and the wheel speeds ``(v -+ b w) / r`` of rolling
    without slip (exact for the twin, which has no slip), ``v`` the forward speed, ``w`` the yaw rate."""
    n, cap = P.shape[0], iv[_TREC + _R_CAP]
    th = carray(_ptr(iv[_TREC]), (cap, n), dtype=np.float64)
    speeds = carray(_ptr(iv[_TREC + 1]), (cap, n, 2), dtype=np.float64)
    for i in range(n):
        h = P[i, 2]
        v, w = V[i, 0] * math.cos(h) + V[i, 1] * math.sin(h), V[i, 2]
        th[row, i] = h
        speeds[row, i, 0], speeds[row, i, 1] = (v - b * w) / r, (v + b * w) / r


@cfunc(types.void(types.voidptr, types.voidptr), cache=True)
def twin_step(ints_p, floats_p):
    """One RK4 step (``dt``) of N exact unicycles under the held look-ahead acceleration (see the module)."""
    iv = carray(ints_p, _TNI, dtype=np.int64)
    fv = carray(floats_p, _TNF, dtype=np.float64)
    n = iv[3]
    P = carray(_ptr(iv[0]), (n, 3), dtype=np.float64)
    V = carray(_ptr(iv[1]), (n, 3), dtype=np.float64)
    U = carray(_ptr(iv[2]), (n, 2), dtype=np.float64)
    ell, dt = fv[0], fv[1]
    for i in range(n):
        th0, w0 = P[i, 2], V[i, 2]
        v0 = V[i, 0] * math.cos(th0) + V[i, 1] * math.sin(th0)
        ux, uy = lookahead_u(th0, V[i, 0], V[i, 1], w0, U[i, 0], U[i, 1], ell)
        k1 = _unicycle_rate(th0, v0, w0, ux, uy, ell)
        k2 = _unicycle_rate(th0 + 0.5 * dt * k1[2], v0 + 0.5 * dt * k1[3], w0 + 0.5 * dt * k1[4], ux, uy, ell)
        k3 = _unicycle_rate(th0 + 0.5 * dt * k2[2], v0 + 0.5 * dt * k2[3], w0 + 0.5 * dt * k2[4], ux, uy, ell)
        k4 = _unicycle_rate(th0 + dt * k3[2], v0 + dt * k3[3], w0 + dt * k3[4], ux, uy, ell)
        g = dt / 6.0
        P[i, 0] += g * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        P[i, 1] += g * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        th = th0 + g * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
        v = v0 + g * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
        P[i, 2] = th
        V[i, 0], V[i, 1] = v * math.cos(th), v * math.sin(th)
        V[i, 2] = w0 + g * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
    row = _record_row(iv, _TREC)
    if row >= 0:
        _record_twin(iv, P, V, fv[3], fv[4], row)


class BodyRecord:
    """The true headings and wheel speeds that a wheeled plant's C step records at the loop's record steps.

    The buffers' addresses and the counters live in the plant's int64 context (``ints[at:at + 7]``:
    :data:`REC_FIELDS`); :meth:`start` writes row 0 (the state at t = 0) from Python, the C step the
    others (:func:`_record_row`). Row ``i`` holds loop step ``min(i record_every, n_steps)``, so the rows
    line up with the loop's own record (:attr:`~robots_nash.sim.record.RunRecord.times_s`).

    Attributes
    ----------
    headings : (R, N) array
        rad: MuJoCo's yaw of each free joint, in (-pi, pi]; the twin's heading, unwrapped.
    wheel_speeds : (R, N, 2) array
        rad/s, (left, right): MuJoCo's hinge joint velocities; the twin's rolling speeds ``(v -+ b w) / r``.
    """

    #: Floats per robot per row (a heading, two wheel speeds): what the memory budget counts.
    FLOATS = 3

    def __init__(self, ints: np.ndarray, at: int, n_agents: int):
        self._ints, self._at = ints, at
        self.headings, self.wheel_speeds = np.zeros((0, n_agents)), np.zeros((0, n_agents, 2))
        self.record_every, self.n_steps, self.started = 1, 0, False
        self._set(address(self.headings), address(self.wheel_speeds), 0, 1, 0, 0, 0)

    def _set(self, *values: int) -> None:
        self._ints[self._at:self._at + len(REC_FIELDS)] = values

    def stop(self) -> None:
        """Record nothing (capacity 0) until :meth:`start` (a plant reset outside a simulation)."""
        self._ints[self._at + _R_CAP] = 0
        self.started = False

    def start(self, record_every: int, n_steps: int, headings: np.ndarray, wheel_speeds: np.ndarray) -> None:
        """Record a run of ``n_steps`` loop steps every ``record_every`` steps (and its last): row 0 now, the
        current ``headings`` (N,) rad and ``wheel_speeds`` (N, 2) rad/s; the step counter from 0. The
        buffers of an earlier run of the same size are reused (as the loop's own)."""
        every = int(min(max(1, record_every), n_steps + 1))
        cap = record_rows(n_steps, every)  # the loop's record capacity
        if self.headings.shape[0] != cap:
            N = self.headings.shape[1]
            self.headings, self.wheel_speeds = np.zeros((cap, N)), np.zeros((cap, N, 2))
        self.headings[0], self.wheel_speeds[0] = headings, wheel_speeds
        self.record_every, self.n_steps, self.started = every, int(n_steps), True
        self._set(address(self.headings), address(self.wheel_speeds), 0, every, int(n_steps), 1, cap)

    @property
    def rows(self) -> int:
        """Rows written so far."""
        return int(self._ints[self._at + _R_ROW])

    def aligned(self, steps: np.ndarray, copy: bool = True) -> dict[str, np.ndarray] | None:
        """``{"headings": (T, N), "wheel_speeds": (T, N, 2)}`` at the loop steps ``steps`` (T,) of a record,
        nan in a row not recorded here (a diverged run's last finite state, which the loop adds), or
        None when nothing was started since the plant's reset. ``copy=False``: views of the buffers where
        every row lines up."""
        if not self.started:
            return None
        steps = np.asarray(steps, dtype=np.int64)
        T, m = steps.size, min(steps.size, self.rows)
        ok = np.minimum(np.arange(m) * self.record_every, self.n_steps) == steps[:m]
        if m == T and ok.all():
            th, speeds = self.headings[:T], self.wheel_speeds[:T]
            return {"headings": th.copy() if copy else th, "wheel_speeds": speeds.copy() if copy else speeds}
        th, speeds = np.full((T, *self.headings.shape[1:]), np.nan), np.full((T, *self.wheel_speeds.shape[1:]), np.nan)
        rows = np.flatnonzero(ok)
        th[rows], speeds[rows] = self.headings[rows], self.wheel_speeds[rows]
        return {"headings": th, "wheel_speeds": speeds}

"""The loop's inputs and outputs: the plant (read, actuate, step) and the record, compiled.

:func:`read_plant` maps the plant's state to the strategies ``x, v`` and :func:`plant_step` maps
the control ``u`` to the plant's actuation and steps it, both by the map the plant's form names
(:class:`~robots_nash.sim.plant.PlantForm`): ``MAP_AFFINE``, strategy ``(P - offset) / scale``
and actuation ``u``; ``MAP_LOOKAHEAD``, the look-ahead point ``p = (x, y) + l (cos th, sin th)``
of a unicycle and the accelerations ``(v', w')`` that give ``p'' = u`` exactly. The plant is
stepped by the exact zero-order hold of the point mass or by its own C function
(:func:`call_c_step`). :func:`check_and_record` checks for divergence and keeps the record and
the convergence counters; :func:`log_events` the broadcasts.
"""
from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

from ...model.compiled import njit_callee, njit_inline
from ..forms import Counter
from ..plant import MAP_LOOKAHEAD
from ..record import STEP_TOLERANCES
from .estimates import materialise_row

__all__ = ["ABOVE_SQ", "above_threshold", "call_c_step", "check_and_record", "log_events", "plant_step",
           "read_plant"]

_REC, _EST, _EVENTS, _CONV = Counter.REC, Counter.EST, Counter.EVENTS, Counter.CONV


def above_threshold(tol: float) -> float:
    """The smallest double ``w`` with ``sqrt(w) >= tol``: ``sqrt(w) < tol`` exactly when
    ``w < above_threshold(tol)`` (``sqrt`` is correctly rounded and monotone), so the loop compares
    the squared error and takes no square root."""
    w = tol * tol
    while math.sqrt(w) >= tol:
        w = math.nextafter(w, 0.0)
    while math.sqrt(w) < tol:
        w = math.nextafter(w, math.inf)
    return w


#: :func:`above_threshold` of each tolerance of :data:`~robots_nash.sim.record.STEP_TOLERANCES`
#: (a constant of the compiled loop).
ABOVE_SQ = tuple(above_threshold(t) for t in STEP_TOLERANCES)


@intrinsic
def call_c_step(typingctx, fptr, a, b):
    """Call ``void f(void *a, void *b)`` given the three addresses as integers.

    The loop steps MuJoCo with it (``mj_step(model, data)``, the addresses from
    :func:`robots_nash.physics.mujoco_plant.c_step_handles`); nothing here knows MuJoCo.
    """
    sig = types.void(types.uintp, types.uintp, types.uintp)

    def codegen(context, builder, signature, args):
        fp, pa, pb = args
        i8p = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i8p])
        f = builder.inttoptr(fp, fnty.as_pointer())
        builder.call(f, [builder.inttoptr(pa, i8p), builder.inttoptr(pb, i8p)])
        return context.get_dummy_value()

    return sig, codegen


# ---- the plant ---------------------------------------------------------------------------------
@njit_inline
def read_plant(par, plant, store, work):
    """``x, v`` (N, n) from the plant's buffers through the form's map (``MAP_AFFINE``:
    ``x = (P - offset) / scale``, ``v = V / scale``, a plain copy for the identity; ``MAP_LOOKAHEAD``:
    :func:`_read_lookahead`); own estimates are the true strategies (eager store)."""
    par_lazy = par.lazy
    plant_P = plant.P
    plant_V = plant.V
    plant_offset = plant.offset
    plant_scale = plant.scale
    store_X = store.X
    work_v = work.v
    work_x = work.x
    N, n = work_x.shape
    if plant.map == MAP_LOOKAHEAD:
        _read_lookahead(plant_P, plant_V, plant_offset, plant_scale, plant.lookahead, work_x, work_v)
    identity = plant_scale == 1.0  # p - 0.0 = p and p / 1.0 = p exactly: the copy gives the same numbers
    for a in range(n):
        identity &= plant_offset[a] == 0.0
    affine = plant.map != MAP_LOOKAHEAD
    for i in range(N):
        for a in range(n):
            if affine:
                if identity:
                    work_x[i, a] = plant_P[i, a]
                    work_v[i, a] = plant_V[i, a]
                else:
                    work_x[i, a] = (plant_P[i, a] - plant_offset[a]) / plant_scale
                    work_v[i, a] = plant_V[i, a] / plant_scale
            if not par_lazy:
                store_X[i, i * n + a] = work_x[i, a]


@njit_inline
def _read_lookahead(P, V, offset, scale, ell, x, v):
    """The look-ahead point of a unicycle and its velocity, in strategy units (n = 2):
    ``x_i = ((X_i, Y_i) + l (cos th_i, sin th_i) - offset) / scale`` and
    ``v_i = ((X_i', Y_i') + l w_i (-sin th_i, cos th_i)) / scale``, from ``P`` (N, 3)
    ``(X, Y, th)`` (plant units, rad) and ``V`` (N, 3) ``(X', Y', w)`` (per second, world frame);
    ``ell`` is ``l`` (plant units)."""
    for i in range(x.shape[0]):
        c, s = math.cos(P[i, 2]), math.sin(P[i, 2])
        w = V[i, 2]
        x[i, 0] = (P[i, 0] + ell * c - offset[0]) / scale
        x[i, 1] = (P[i, 1] + ell * s - offset[1]) / scale
        v[i, 0] = (V[i, 0] - ell * w * s) / scale
        v[i, 1] = (V[i, 1] + ell * w * c) / scale


@njit_inline
def _actuate_lookahead(P, V, scale, ell, u, U):
    """The unicycle's accelerations that realise ``p'' = u`` at the look-ahead point exactly: with
    ``a = R(th)^T scale u`` and forward speed ``v = X' cos th + Y' sin th``, ``U_i = (v', w') =
    (a_1 + l w^2, (a_2 - v w) / l)`` (from ``p'' = R(th) [v' - l w^2, l w' + v w]^T``; ``ell`` is
    ``l``), into ``U`` (N, 2); ``u`` (N, 2) in strategy units / s^2."""
    for i in range(u.shape[0]):
        c, s = math.cos(P[i, 2]), math.sin(P[i, 2])
        w = V[i, 2]
        ax, ay = scale * u[i, 0], scale * u[i, 1]
        speed = V[i, 0] * c + V[i, 1] * s
        U[i, 0] = c * ax + s * ay + ell * w * w
        U[i, 1] = (c * ay - s * ax - speed * w) / ell


@njit_inline
def plant_step(par, plant, work):
    """Hold ``u`` over one step: ``ctrl`` = the actuation of ``u`` (by the form's map) and
    ``substeps`` calls of the plant's C step (``plant.c_step``: MuJoCo's ``mj_step``), or the
    exact zero-order hold ``x += dt v + dt^2/2 u, v += dt u`` of the point mass (the identity map).

    Returns False when the C step raised an instability alarm (``plant.alarm`` grew: MuJoCo
    ignored the control or reset the state), True otherwise."""
    par_dt = par.dt
    plant_P = plant.P
    plant_U = plant.U
    plant_V = plant.V
    plant_alarm = plant.alarm
    work_u = work.u
    N, n = work_u.shape
    if plant.c_step:
        if plant.map == MAP_LOOKAHEAD:
            _actuate_lookahead(plant_P, plant_V, plant.scale, plant.lookahead, work_u, plant_U)
        else:
            for i in range(N):
                for a in range(n):
                    plant_U[i, a] = work_u[i, a]
        before = 0
        for k in range(plant_alarm.size):
            before += plant_alarm[k]
        for _ in range(plant.substeps):
            call_c_step(np.uint64(plant.step_fn), np.uint64(plant.model), np.uint64(plant.data))
        after = 0
        for k in range(plant_alarm.size):
            after += plant_alarm[k]
        return after == before
    h = 0.5 * par_dt * par_dt  # the point mass's exact zero-order hold (eq. ad)
    for i in range(N):
        for a in range(n):
            plant_U[i, a] = work_u[i, a]
            plant_P[i, a] += par_dt * plant_V[i, a] + h * work_u[i, a]
            plant_V[i, a] += par_dt * work_u[i, a]
    return True


# ---- the record --------------------------------------------------------------------------------
@njit_inline
def check_and_record(s, par, store, rec, work, ctr):
    """Record step ``s`` (positions every ``record_every``, estimates every ``est_every``, and
    the last step; the convergence to the tracked tolerances at every step);
    False if a state is non-finite or beyond ``bound`` (then nothing is kept)."""
    par_bound = par.bound
    par_dt = par.dt
    par_est_every = par.est_every
    par_n_steps = par.n_steps
    par_record_every = par.record_every
    rec_est_buf = rec.est_buf
    rec_est_t = rec.est_t
    rec_last_v = rec.last_v
    rec_last_x = rec.last_x
    rec_ne = rec.ne
    rec_pos = rec.pos
    rec_times = rec.times
    rec_vel = rec.vel
    work_row = work.row
    work_v = work.v
    work_x = work.x
    x, v = work_x, work_v
    N, n = x.shape
    final = s == par_n_steps
    snap = (s % par_est_every == 0 or final) and rec_est_buf.shape[0] > 0  # estimate_frames = 0: none
    sane = True  # no return from inside the loop (cheaper, as in control)
    for i in range(N):
        for a in range(n):
            sane &= abs(x[i, a]) <= par_bound and abs(v[i, a]) <= par_bound
    if not sane:
        return False
    if snap:
        e_r = ctr[_EST]
        for i in range(N):
            materialise_row(i, s, par, store, x, work_row)
            for c in range(work_row.size):
                rec_est_buf[e_r, i, c] = work_row[c]
                sane &= abs(work_row[c]) <= par_bound
        if not sane:
            return False
        rec_est_t[e_r] = s * par_dt
        ctr[_EST] = e_r + 1
    if rec_ne.shape[0] > 0:
        _track_convergence(s, x, rec_ne, ctr)
    if s % par_record_every == 0 or final:
        r = ctr[_REC]
        _copy_state(x, v, rec_pos[r], rec_vel[r])
        rec_times[r] = s * par_dt
        ctr[_REC] = r + 1
    _copy_state(x, v, rec_last_x, rec_last_v)
    return True


@njit_inline
def _track_convergence(s, x, ne, ctr):
    """Note step ``s`` in the counters: ``ctr[CONV] = s`` and ``ctr[CONV + 1 + k] = s`` where the
    error ``max_i ||x_i - x_i*||`` is not below tolerance k (:data:`ABOVE_SQ`). The squared error is
    bit for bit numpy's of the record (:func:`_sq_dist`; the max of the square roots is the root of
    the max), so the times agree with the recorded errors at every recorded step."""
    N = x.shape[0]
    worst = 0.0
    for i in range(N):
        d2 = _sq_dist(x, ne, i)
        if d2 > worst:  # finite: the state passed the divergence check
            worst = d2
    ctr[_CONV] = s
    for k in range(len(ABOVE_SQ)):
        if not (worst < ABOVE_SQ[k]):
            ctr[_CONV + 1 + k] = s


@njit_inline
def _sq_dist(x, ne, i):
    """``||x_i - ne_i||^2`` summed in numpy's order (``np.linalg.norm``'s ``add.reduce``): in turn
    below 8 terms, else numpy's 8 partial sums (its pairwise sum for up to 128 terms; the caller
    tracks nothing beyond, :meth:`~robots_nash.sim.simulation.Simulation._tracked_ne`)."""
    n = x.shape[1]
    if n < 8:
        d2 = 0.0
        for a in range(n):
            d = x[i, a] - ne[i, a]
            d2 += d * d
        return d2
    r0, r1, r2, r3 = _sq1(x, ne, i, 0), _sq1(x, ne, i, 1), _sq1(x, ne, i, 2), _sq1(x, ne, i, 3)
    r4, r5, r6, r7 = _sq1(x, ne, i, 4), _sq1(x, ne, i, 5), _sq1(x, ne, i, 6), _sq1(x, ne, i, 7)
    a = 8
    while a < n - n % 8:
        r0 += _sq1(x, ne, i, a)
        r1 += _sq1(x, ne, i, a + 1)
        r2 += _sq1(x, ne, i, a + 2)
        r3 += _sq1(x, ne, i, a + 3)
        r4 += _sq1(x, ne, i, a + 4)
        r5 += _sq1(x, ne, i, a + 5)
        r6 += _sq1(x, ne, i, a + 6)
        r7 += _sq1(x, ne, i, a + 7)
        a += 8
    d2 = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while a < n:
        d2 += _sq1(x, ne, i, a)
        a += 1
    return d2


@njit_inline
def _sq1(x, ne, i, a):
    d = x[i, a] - ne[i, a]
    return d * d


@njit_inline
def _copy_state(x, v, x_out, v_out):
    """``x_out[:] = x``, ``v_out[:] = v`` (N, n) as element loops (a slice assignment costs more than
    5 robots' copy)."""
    for i in range(x.shape[0]):
        for a in range(x.shape[1]):
            x_out[i, a] = x[i, a]
            v_out[i, a] = v[i, a]


@njit_callee
def log_events(s, nw, par, rec, work, ctr):
    """Append this step's broadcasters to the event log and the per-agent counts."""
    par_every_step = par.every_step
    rec_ev_a = rec.ev_a
    rec_ev_s = rec.ev_s
    work_counts = work.counts
    work_who = work.who
    for q in range(nw):
        work_counts[work_who[q]] += 1
        if not par_every_step:
            rec_ev_s[ctr[_EVENTS]] = s
            rec_ev_a[ctr[_EVENTS]] = work_who[q]
            ctr[_EVENTS] += 1

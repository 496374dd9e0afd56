"""The loop's protocol: statuses that must be known, behaviour read from the forms' flags, the plant seam.

The loop never asks which scheme, game or plant it runs; it reads what their forms say they do
(:class:`~robots_nash.model.communication.SchemeForm`, :class:`~robots_nash.sim.plant.PlantForm`).
These tests build forms the built-in objects do not (a periodic event-triggered rule from flags,
a unicycle steered at its look-ahead point) and check them against plain Python.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from numba import carray, cfunc, types

from robots_nash import graphs
from robots_nash.errors import ParameterError
from robots_nash.model.communication import SCHEME_EVENT, DynamicEvent, Periodic, Scheme, SchemeForm
from robots_nash.model.games import CoverageGame
from robots_nash.sim.plant import MAP_LOOKAHEAD, c_step_form, check_form, ideal_form, strategies
from robots_nash.sim.simulation import Simulation
from robots_nash.sim.status import Status

DT = 0.01


def coverage(scheme, duration_s=3.0, **kw):
    return Simulation(CoverageGame.demo(), graphs.ring(8), k=3.0, alpha=3.0, scheme=scheme, duration_s=duration_s,
                      dt_s=DT, **kw)


# ---- statuses ---------------------------------------------------------------------------------------
def test_a_status_no_member_has_raises():
    assert Status.of(0) is Status.RUNNING and Status.of(10) is Status.GRAPH_FULL
    with pytest.raises(RuntimeError, match="status 99, which no Status has"):
        Status.of(99)


# ---- schemes: flags, not kinds ------------------------------------------------------------------------
class FlagPeriodicEvent(DynamicEvent):
    """Eq. der evaluated only at multiples of ``every`` steps, eq. eta every step: flags only."""

    def __init__(self, every: int, **kw):
        super().__init__(**kw)
        self.every = every

    def compiled_form(self) -> SchemeForm:
        return SchemeForm.build(SCHEME_EVENT, self.n_agents, m2=np.array(self.m2, dtype=float), eta=self.eta,
                                reads_errors=True, every=self.every, trigger=True, dynamic=True, rho=self.rho,
                                decay=self.decay, gain=self.forcing_gain)


class PythonPeriodicEvent(Scheme):
    """The same rule written from eqs. der and eta in numpy, run through the loop's Python hook."""

    def __init__(self, every: int, b: float = 0.01, rho: float = 3.0, eta0: float = 1.0):
        self.every, self.b, self.rho, self.eta0 = every, b, rho, eta0

    def reset(self, graph, k, alpha, dt, n_agents):
        super().reset(graph, k, alpha, dt, n_agents)
        beta1 = alpha * graph.norm_RL / k
        beta2 = (alpha - 1.0) * k * graph.norm_L / 2.0
        self.m2 = beta1 + beta2 + 2.0 * graph.degrees
        self.eta = np.full(n_agents, self.eta0)
        self.decay = math.exp(-self.b * dt)
        self.gain = (1.0 - self.decay) / self.b
        self.err2 = np.zeros(n_agents)  # at t = 0 every agent has just broadcast
        self.instants = []

    def decide(self, step, err2, net):
        self.err2 = err2
        if step % self.every:
            return None
        self.instants.append(step)
        return (self.m2 * err2 >= net.dis + self.rho * self.eta) & (err2 > 0.0)

    def broadcasted(self, who, err2, net):
        self.err2 = err2

    def advance(self, net):
        self.eta = self.decay * self.eta + self.gain * (net.dis - self.m2 * self.err2)


def test_periodic_evaluation_flags_broadcast_only_at_sample_instants_as_eq_der_says():
    every = 7
    flags, hooked = coverage(FlagPeriodicEvent(every)), coverage(PythonPeriodicEvent(every))
    assert flags.hooks == {} and "scheme" in hooked.hooks
    flags.run()
    hooked.run()
    a, b = flags.record(), hooked.record()
    steps = np.rint(a.events.times_s / DT).astype(int)
    assert steps.size > 50 and np.all(steps % every == 0)
    per_instant = np.bincount(steps // every)
    assert np.any(per_instant[1:] < 8)  # the trigger picks agents, not everyone
    np.testing.assert_array_equal(a.events.agents, b.events.agents)
    np.testing.assert_array_equal(a.events.times_s, b.events.times_s)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(flags.eta, hooked.scheme.eta)
    assert not np.allclose(flags.eta, 1.0)  # eta moved: eq. eta ran every step
    assert len(hooked.scheme.instants) == 300 // every


def test_the_loop_reads_no_kind_label():
    """A periodic form labelled with a kind no scheme has runs as the periodic scheme."""

    class Relabelled(Periodic):
        def compiled_form(self):
            return super().compiled_form()._replace(kind=99)

    a, b = coverage(Periodic(0.05), 1.0), coverage(Relabelled(0.05), 1.0)
    a.run(), b.run()
    np.testing.assert_array_equal(a.record().positions, b.record().positions)
    assert a.record().events.counts().sum() == b.record().events.counts().sum() == 8 * 20


def test_scheme_form_refuses_a_bad_sample_count():
    with pytest.raises(ParameterError, match="SchemeForm.every"):
        SchemeForm.build(SCHEME_EVENT, 4, every=0)
    with pytest.raises(ParameterError, match="SchemeForm.eta"):
        SchemeForm.build(SCHEME_EVENT, 4, eta=np.zeros(3))


def test_pausing_at_control_across_a_full_event_buffer_is_an_uninterrupted_run():
    """Every step's broadcasts fill the event log (1024 entries) after 128 steps: the loop returns to
    grow it at the start of a step and must resume there, also after a pause at the control."""
    plain, paused = coverage(Periodic(DT)), coverage(Periodic(DT))
    plain.run()
    paused.step_to_control(0)
    while not paused.finished:
        paused.step_to_control(1)
    a, b = plain.record(), paused.record()
    assert a.events.counts().sum() == 8 * 300
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.events.times_s, b.events.times_s)


# ---- the plant seam: a unicycle steered at its look-ahead point ------------------------------------------
N_BOTS, ELL, SCALE = 8, 0.3, 2.0
_STEP_DT = 0.01


@cfunc(types.void(types.voidptr, types.voidptr))
def _unicycle_euler(model, data):
    """One explicit Euler step of unicycles with accelerations ``(v', w')``; ``data`` holds
    ``P (N, 3) | V (N, 3) | U (N, 2)`` back to back, ``model`` ``(dt, N)``."""
    par = carray(model, 2, dtype=np.float64)
    dt, n = par[0], int(par[1])
    buf = carray(data, 8 * n, dtype=np.float64)
    for i in range(n):
        p, q, u = 3 * i, 3 * n + 3 * i, 6 * n + 2 * i
        th = buf[p + 2]
        speed = buf[q] * math.cos(th) + buf[q + 1] * math.sin(th)
        buf[p] += dt * buf[q]
        buf[p + 1] += dt * buf[q + 1]
        buf[p + 2] = th + dt * buf[q + 2]
        speed += dt * buf[u]
        buf[q + 2] += dt * buf[u + 1]
        buf[q] = speed * math.cos(buf[p + 2])
        buf[q + 1] = speed * math.sin(buf[p + 2])


class Unicycles:
    """A plant of the test's own: unicycles in metres (``SCALE`` per strategy unit), strategies at the
    look-ahead point ``ELL`` ahead, stepped by :func:`_unicycle_euler` through the compiled loop."""

    def __init__(self, headings):
        self.n_agents, self.dim = N_BOTS, 2
        self.buf = np.zeros(8 * N_BOTS)
        self.P = self.buf[:3 * N_BOTS].reshape(N_BOTS, 3)
        self.V = self.buf[3 * N_BOTS:6 * N_BOTS].reshape(N_BOTS, 3)
        self.U = self.buf[6 * N_BOTS:].reshape(N_BOTS, 2)
        self.par = np.array([_STEP_DT, N_BOTS], dtype=float)
        self.headings = np.asarray(headings, dtype=float)

    def reset(self, x0, v0):
        th, p, pd = self.headings, SCALE * np.asarray(x0), SCALE * np.asarray(v0)
        e, e_perp = np.stack([np.cos(th), np.sin(th)], 1), np.stack([-np.sin(th), np.cos(th)], 1)
        speed, w = np.sum(pd * e, axis=1), np.sum(pd * e_perp, axis=1) / ELL  # [v, l w] = R^T p'
        self.P[:] = np.column_stack([p - ELL * e, th])
        self.V[:] = np.column_stack([speed[:, None] * e, w])
        self.U[:] = 0.0

    def positions(self):
        return strategies(self.compiled_form(_STEP_DT))[0]

    def velocities(self):
        return strategies(self.compiled_form(_STEP_DT))[1]

    def apply(self, u):
        raise AssertionError("the compiled loop steps this plant")

    step = apply

    def compiled_form(self, dt):
        return c_step_form(self.P, self.V, self.U, (_unicycle_euler.address, self.par.ctypes.data,
                                                    self.buf.ctypes.data), 1, scale=SCALE, map=MAP_LOOKAHEAD,
                           lookahead=ELL)


def test_a_lookahead_plant_is_read_actuated_and_stepped_through_its_form():
    game = CoverageGame.demo()
    rng = np.random.default_rng(3)
    x0, v0 = rng.normal(size=(N_BOTS, 2)), rng.normal(size=(N_BOTS, 2))
    headings = rng.uniform(-np.pi, np.pi, N_BOTS)
    plant = Unicycles(headings)
    sim = Simulation(game, graphs.ring(N_BOTS), k=3.0, alpha=3.0, scheme=DynamicEvent(), duration_s=1.0, dt_s=DT,
                     plant=plant, x0=x0, v0=v0)
    assert sim.hooks == {}
    np.testing.assert_allclose(sim.positions, x0, rtol=0, atol=1e-12)  # the map inverts the reset
    np.testing.assert_allclose(sim.velocities, v0, rtol=0, atol=1e-12)
    u = rng.normal(size=(N_BOTS, 2))
    sim.set_controls(u)
    P0, V0 = plant.P.copy(), plant.V.copy()
    sim.step(1)
    # By hand: a = R(th)^T scale u, v' = a_1 + l w^2, w' = (a_2 - v w) / l
    X, Y, th = P0.T
    Xd, Yd, w = V0.T
    c, s = np.cos(th), np.sin(th)
    ax, ay = SCALE * u[:, 0], SCALE * u[:, 1]
    speed = Xd * c + Yd * s
    vdot, wdot = c * ax + s * ay + ELL * w**2, (-s * ax + c * ay - speed * w) / ELL
    np.testing.assert_allclose(plant.U, np.column_stack([vdot, wdot]), rtol=1e-14, atol=1e-14)
    # p'' = R(th) [v' - l w^2, l w' + v w]^T is the control asked for
    pdd = np.column_stack([c * (vdot - ELL * w**2) - s * (ELL * wdot + speed * w),
                           s * (vdot - ELL * w**2) + c * (ELL * wdot + speed * w)]) / SCALE
    np.testing.assert_allclose(pdd, u, rtol=0, atol=1e-12)
    # One Euler step of the unicycle, then the look-ahead point of the new state
    th1, speed1, w1 = th + DT * w, speed + DT * vdot, w + DT * wdot
    X1, Y1 = X + DT * Xd, Y + DT * Yd
    x1 = np.column_stack([X1 + ELL * np.cos(th1), Y1 + ELL * np.sin(th1)]) / SCALE
    v1 = np.column_stack([speed1 * np.cos(th1) - ELL * w1 * np.sin(th1),
                          speed1 * np.sin(th1) + ELL * w1 * np.cos(th1)]) / SCALE
    np.testing.assert_allclose(sim.positions, x1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.velocities, v1, rtol=0, atol=1e-12)
    sim.step(1)  # the loop read the state the C step left: its record holds the look-ahead points
    np.testing.assert_allclose(sim.record().positions[1], x1, rtol=0, atol=1e-12)


def test_plant_forms_refuse_buffers_their_map_cannot_read():
    P, V, U = np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((4, 2))
    with pytest.raises(ParameterError, match="PlantForm.lookahead"):
        c_step_form(P, V, U, (1, 1, 1), 1, map=MAP_LOOKAHEAD, lookahead=0.0)
    with pytest.raises(ParameterError, match="PlantForm.U"):
        c_step_form(P, V, np.zeros((4, 3)), (1, 1, 1), 1, map=MAP_LOOKAHEAD, lookahead=0.1)
    with pytest.raises(ParameterError, match="PlantForm.map"):
        check_form(ideal_form(np.zeros((4, 2)), np.zeros((4, 2)), np.zeros((4, 2)))._replace(
            P=P, V=V, U=U, map=MAP_LOOKAHEAD, lookahead=0.1))
    with pytest.raises(ParameterError, match="PlantForm.V"):
        ideal_form(np.zeros((4, 2)), np.zeros((4, 3)), np.zeros((4, 2)))

"""Tests of robots_nash.physics.mujoco_plant: MuJoCo against the exact double integrator, and the knobs."""
from __future__ import annotations

import os
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from robots_nash.errors import ParameterError
from robots_nash.physics.mujoco_plant import MuJoCoPlant, make_mujoco_plant
from robots_nash.sim.plant import IdealPlant, Plant

CASES = [(2, 1.0, None), (2, 0.37, [1.0, -2.0]), (1, 2.5, 0.3)]  # (dim, scale, offset)
N, DT, H = 5, 0.05, 0.01  # agents, control period (s), MuJoCo timestep (s)


def sinusoids(n_agents: int, dim: int, seed: int = 0):
    """Open-loop control u(t) = A sin(w t + phase), one sinusoid per coordinate."""
    rng = np.random.default_rng(seed)
    amp, w, ph = (rng.uniform(lo, hi, (n_agents, dim)) for lo, hi in ((0.5, 2), (0.5, 3), (0, 6)))
    return lambda t: amp * np.sin(w * t + ph)


def initial_state(dim: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.normal(size=(N, dim)), rng.normal(size=(N, dim))


def run_pair(mj: MuJoCoPlant, ideal: IdealPlant, control, steps: int = 400):
    """Drive both plants with ``control(plant, t)`` for ``steps`` periods of DT.

    Returns the max |x_mj - x_ideal| and |v_mj - v_ideal| over the run.
    """
    ex = ev = 0.0
    for k in range(steps):
        for p in (mj, ideal):
            p.apply(control(p, k * DT))
            p.step(DT)
        ex = max(ex, np.abs(mj.positions() - ideal.positions()).max())
        ev = max(ev, np.abs(mj.velocities() - ideal.velocities()).max())
    return ex, ev


def open_loop(dim):
    u = sinusoids(N, dim)
    return lambda plant, t: u(t)


def closed_loop(plant, t, k=2.0):
    """u = -k v - x from the plant's own state."""
    return -k * plant.velocities() - plant.positions()


def test_is_a_plant():
    assert isinstance(MuJoCoPlant.build(2, 2), Plant)


@pytest.mark.parametrize("integrator", ["RK4", "Euler"])
@pytest.mark.parametrize("dim, scale, offset", CASES)
def test_qacc_equals_u(dim, scale, offset, integrator):
    """The motor gear is mass * scale, so qacc / scale == u (any integrator, knobs off)."""
    p = MuJoCoPlant.build(N, dim, scale=scale, offset=offset, integrator=integrator, mass_kg=1.7)
    p.reset(*initial_state(dim))
    u_of_t = sinusoids(N, dim, seed=3)
    worst = 0.0
    for k in range(300):
        u = u_of_t(k * H) * 10 ** np.sin(k)  # varied over three decades
        p.apply(u)
        p.step(H)
        worst = max(worst, np.abs(p.qacc() - u).max())
    assert worst <= 1e-9


@pytest.mark.parametrize("dim, scale, offset", CASES)
@pytest.mark.parametrize("loop", ["open", "closed"])
def test_rk4_reproduces_exact_zoh_double_integrator(dim, scale, offset, loop):
    """RK4 with the control held over each 10 ms substep reproduces IdealPlant to 1e-12.

    Under a held control the state is a quadratic polynomial in time, and RK4 is exact for
    polynomials of degree <= 4, so only floating-point rounding separates the two plants:
    ~1e-16 relative per substep, summed over 2000 substeps on |x| up to ~40 (open loop drifts)
    gives a few 1e-13. 1e-12 therefore leaves a margin yet would catch any integration error
    (the Euler test below shows the O(h) error is ~1e-2 on the same runs).
    """
    mj = MuJoCoPlant.build(N, dim, scale=scale, offset=offset, integrator="RK4", timestep_s=H)
    ideal = IdealPlant(N, dim)
    x0, v0 = initial_state(dim)
    mj.reset(x0, v0)
    ideal.reset(x0, v0)
    ex, ev = run_pair(mj, ideal, open_loop(dim) if loop == "open" else closed_loop)
    assert ex < 1e-12 and ev < 1e-12
    assert mj.time_s == pytest.approx(ideal.time_s, abs=1e-9)


@pytest.mark.parametrize("dim, scale, offset", CASES)
def test_euler_has_the_semi_implicit_position_error(dim, scale, offset):
    """Euler (semi-implicit) adds h**2/2 u per substep to x, i.e. x_E - x = (h/2)(v - v0).

    Open loop the velocity stays exact and the position error is exactly (h/2)(v(T) - v0)
    (to rounding); it is O(h), so halving h halves it; and it is far above the RK4 error.
    """
    x0, v0 = initial_state(dim)
    errors = []
    for h in (H, H / 2):
        mj = MuJoCoPlant.build(N, dim, scale=scale, offset=offset, integrator="Euler",
                               timestep_s=h)
        ideal = IdealPlant(N, dim)
        mj.reset(x0, v0)
        ideal.reset(x0, v0)
        ex, ev = run_pair(mj, ideal, open_loop(dim))
        assert ev < 1e-12
        predicted = (h / 2) * (ideal.velocities() - v0)
        np.testing.assert_allclose(mj.positions() - ideal.positions(), predicted, atol=1e-11)
        errors.append(ex)
    assert errors[0] > 1e-3  # ~1e9 times the RK4 deviation
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=0.05)

    mj = MuJoCoPlant.build(N, dim, scale=scale, offset=offset, integrator="Euler", timestep_s=H)
    ideal = IdealPlant(N, dim)
    mj.reset(x0, v0)
    ideal.reset(x0, v0)
    ex, _ = run_pair(mj, ideal, closed_loop)
    assert 1e-3 < ex < 0.05  # closed loop: O(h) deviation, bounded by the stable feedback


def test_reset_places_robots_and_zeroes_time():
    p = MuJoCoPlant.build(3, 2, scale=0.5, offset=[1.0, 2.0])
    p.step(0.1)
    x0, v0 = np.array([[0.0, 1.0], [2.0, -1.0], [0.5, 0.5]]), np.ones((3, 2))
    p.reset(x0, v0)
    assert p.time_s == 0.0
    np.testing.assert_allclose(p.positions(), x0, atol=1e-15)
    np.testing.assert_allclose(p.velocities(), v0, atol=1e-15)
    np.testing.assert_allclose(p.data.site_xpos[p.scene.site_ids], p.scene.world_positions(x0))
    np.testing.assert_allclose(p.data.qpos.reshape(3, 2), 0.5 * x0 + [1.0, 2.0])


def closed_loop_run(plant: MuJoCoPlant, x0, target, T: float, k: float = 2.0):
    """Run u = -k v - (x - target) from rest for T seconds; return x(T), v(T), max |qacc|."""
    plant.reset(x0, np.zeros_like(x0))
    amax = 0.0
    for _ in range(round(T / DT)):
        plant.apply(-k * plant.velocities() - (plant.positions() - target))
        plant.step(DT)
        amax = max(amax, np.abs(plant.qacc()).max())
    return plant.positions().copy(), plant.velocities().copy(), amax


X0, TARGET = np.zeros((1, 2)), np.array([[1.0, 0.0]])


def test_ctrl_limit_saturates_and_slows_convergence():
    limit = 0.2
    x_free, _, amax_free = closed_loop_run(MuJoCoPlant.build(1, 2), X0, TARGET, T=4.0)
    assert amax_free > 0.9  # the unsaturated control starts at |u| = 1
    x_sat, _, amax = closed_loop_run(MuJoCoPlant.build(1, 2, ctrl_limit=limit), X0, TARGET, T=4.0)
    assert amax <= limit + 1e-12
    assert np.abs(x_sat - TARGET).max() > 1.5 * np.abs(x_free - TARGET).max()


def test_damping_reduces_speed_as_predicted():
    """Constant u against damping d: v(t) = (m u / d)(1 - exp(-d t / m)) in strategy units."""
    m, d, u, t = 1.3, 0.8, 1.0, 2.0
    speeds = {}
    for damping in (0.0, d):
        p = MuJoCoPlant.build(1, 2, mass_kg=m, scale=0.5, damping=damping)
        p.apply(np.array([[u, 0.0]]))
        p.step(t)
        speeds[damping] = p.velocities()[0, 0]
    assert speeds[0.0] == pytest.approx(u * t, abs=1e-12)
    assert speeds[d] < speeds[0.0]
    assert speeds[d] == pytest.approx(m * u / d * (1 - np.exp(-d * t / m)), abs=1e-8)


def test_friction_leaves_robot_stuck_under_weak_push():
    friction = 0.5  # N; force of the push is mass * scale * u
    p = MuJoCoPlant.build(1, 2, friction=friction)
    p.apply(np.array([[0.3, 0.0]]))  # 0.3 N < 0.5 N: stays (MuJoCo's soft friction creeps slowly)
    p.step(5.0)
    assert abs(p.positions()[0, 0]) < 1e-2
    p.reset(X0, X0)
    p.apply(np.array([[0.8, 0.0]]))  # 0.8 N > 0.5 N: accelerates at (0.8 - 0.5) / m
    p.step(1.0)
    assert p.velocities()[0, 0] == pytest.approx(0.3, abs=1e-3)

    x_free, _, _ = closed_loop_run(MuJoCoPlant.build(1, 2), X0, TARGET, T=30.0)
    x_fric, v_fric, _ = closed_loop_run(MuJoCoPlant.build(1, 2, friction=0.3), X0, TARGET, T=30.0)
    assert np.abs(x_free - TARGET).max() < 1e-3
    assert 0.05 < TARGET[0, 0] - x_fric[0, 0] <= 0.3 + 1e-3  # stopped short, spring < friction
    assert np.abs(v_fric).max() < 1e-2


@pytest.mark.parametrize("collisions", [False, True])
def test_collisions_keep_robots_apart(collisions):
    r = 0.05
    p = MuJoCoPlant.build(2, 2, collisions=collisions, robot_radius_m=r)
    x0, target = np.array([[-0.5, 0.05], [0.5, -0.05]]), np.zeros((1, 2))
    p.reset(x0, np.zeros_like(x0))
    dmin = np.inf
    for _ in range(400):
        p.apply(-2.0 * p.velocities() - (p.positions() - target))
        p.step(DT)
        dmin = min(dmin, np.linalg.norm(p.positions()[0] - p.positions()[1]))
    if collisions:
        assert dmin >= 2 * r - 0.1 * r  # soft contacts penetrate a little (~1 % of r here)
    else:
        assert dmin < 0.1 * r  # they pass through each other to the common target


def test_bad_dt_raises():
    p = MuJoCoPlant.build(2, 2, timestep_s=H)
    for dt in (0.015, 0.0, -0.01, 0.004):
        with pytest.raises(ParameterError, match="^dt: expected a positive integer multiple"):
            p.step(dt)
    p.step(0.03)  # 0.03 / 0.01 = 2.9999999999999996 in floating point: still 3 steps
    assert p.time_s == pytest.approx(0.03)


@pytest.mark.parametrize("method, args", [
    ("reset", (np.zeros((2, 2)), np.zeros((3, 2)))),
    ("reset", (np.zeros((3, 1)), np.zeros((3, 2)))),
    ("apply", (np.zeros((3,)),)),
    ("apply", (np.zeros((2, 3)),)),
])
def test_wrong_shapes_raise(method, args):
    p = MuJoCoPlant.build(3, 2)
    with pytest.raises(ParameterError, match="shape"):
        getattr(p, method)(*args)


@pytest.mark.parametrize("dt_s, timestep", [(0.01, 0.01), (0.05, 0.01), (0.005, 0.005),
                                             (0.025, 0.025 / 3)])
def test_make_mujoco_plant_from_options(dt_s, timestep):
    options = SimpleNamespace(scale=2.0, offset=[0.5, 0.0], damping=0.1, collisions=True)
    p = make_mujoco_plant(3, 2, options, dt_s=dt_s, ne_positions=np.ones((3, 2)))
    assert p.model.opt.timestep == pytest.approx(timestep)
    assert p.scale == 2.0 and p.model.dof_damping[0] == 0.1 and len(p.scene.ne_geom_ids) == 3
    p.step(dt_s)  # always a whole number of substeps
    assert p.time_s == pytest.approx(dt_s)


@pytest.mark.slow
def test_imports_and_runs_without_gl():
    """The plant never needs a GL context: it runs with rendering disabled outright.

    (Importing robots_nash picks a headless backend only when the user has set none; with
    ``MUJOCO_GL=disable`` no GL library is ever loaded.)"""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY")}
    env["MUJOCO_GL"] = "disable"
    code = ("import os, numpy as np; from robots_nash.physics.mujoco_plant import MuJoCoPlant; "
            "p = MuJoCoPlant.build(2, 2); p.apply(np.ones((2, 2))); p.step(0.1); "
            "assert os.environ['MUJOCO_GL'] == 'disable'; assert np.all(p.positions() > 0)")
    subprocess.run([sys.executable, "-c", code], check=True, env=env,
                   cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

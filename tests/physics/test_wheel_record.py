"""The true headings and wheel speeds that the wheeled plants record themselves (``trajectory.npz``).

The MuJoCo robot's rows are checked against MuJoCo's own state (the yaw of each free joint's quaternion,
the hinge joints' ``qvel``) read after every chunk of ``record_every`` steps, the twin's against its state;
the old reconstruction from the look-ahead velocities misses a body turned by a bump.
"""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from robots_nash import graphs
from robots_nash.app import outputs
from robots_nash.app.config import load_setup
from robots_nash.model.communication import Periodic
from robots_nash.model.games import CoverageGame
from robots_nash.physics.unicycle_twin import UnicycleTwin
from robots_nash.physics.wheels import WheelGeometry, body_frames, reconstruct_headings
from robots_nash.sim.simulation import Simulation

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "coverage_diffdrive.toml"
#: 12 s of the wheeled coverage demo: 17 robot-robot contacts (MuJoCo's contact sensor).
BUMPY = ["simulation.duration_s=12"]
N = 8


def mujoco_truth(plant) -> tuple[np.ndarray, np.ndarray]:
    """Yaw (N,) of each robot's free joint from ``data.qpos`` and its wheels' ``qvel`` (N, 2), by name."""
    m, d, obj = plant.model, plant.data, mujoco.mjtObj
    yaw, speeds = [], []
    for i in range(plant.n_agents):
        q = m.jnt_qposadr[mujoco.mj_name2id(m, obj.mjOBJ_JOINT, f"robot_{i}_root")]
        w, x, y, z = d.qpos[q + 3:q + 7]
        yaw.append(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
        speeds.append([d.qvel[m.jnt_dofadr[mujoco.mj_name2id(m, obj.mjOBJ_JOINT, f"robot_{i}_spin_{s}")]]
                       for s in "lr"])
    return np.array(yaw), np.array(speeds)


def stepped_in_chunks(sim, chunk, truth):
    """Step ``sim`` ``chunk`` steps at a time to its end; ``truth(plant)`` after each chunk (and at t = 0)."""
    seen = [truth(sim.plant)]
    while not sim.finished:
        sim.step(chunk)
        seen.append(truth(sim.plant))
    return seen


def test_mujoco_records_its_true_headings_and_wheel_speeds_through_bumps(tmp_path):
    every = 7  # 1200 steps: rows at 0, 7, ..., 1197 and the last step, 1200
    setup = load_setup(SCENARIO, [*BUMPY, f"simulation.record_every={every}"])
    sim = setup.simulation()
    seen = stepped_in_chunks(sim, every, mujoco_truth)
    rec = sim.record()
    assert rec.meta["contacts"]["contacts"] > 10
    steps = np.rint(rec.times_s / rec.dt_s).astype(int)
    np.testing.assert_array_equal(steps, [*range(0, 1200, every), 1200])
    yaw, speeds = map(np.array, zip(*seen))
    assert rec.headings.shape == (len(steps), N) and rec.wheel_speeds.shape == (len(steps), N, 2)
    np.testing.assert_allclose(rec.headings, yaw, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(rec.wheel_speeds, speeds)
    # what trajectory.npz held before: the headings integrated from the look-ahead velocities
    r = rec.meta["realism"]
    old = reconstruct_headings(rec.times_s, rec.velocities, np.asarray(r["headings0_rad"]), r["lookahead_m"],
                               r["scale"])
    gap = np.abs(np.angle(np.exp(1j * (old[-1] - yaw[-1]))))
    assert gap.max() > 0.05  # measured 0.09 rad: the bumps turned bodies without their look-ahead points
    # one run (recording every step) gives the same arrays as the chunks; the npz and the video read them
    whole = load_setup(SCENARIO, BUMPY).run()
    np.testing.assert_array_equal(whole.headings[steps], rec.headings)
    np.testing.assert_array_equal(whole.wheel_speeds[steps], rec.wheel_speeds)
    with outputs.output_batch(tmp_path) as batch:
        path = batch.write_trajectory("t.npz", rec)
    z = np.load(path)
    np.testing.assert_array_equal(z["headings"], rec.headings)
    np.testing.assert_array_equal(z["wheel_speeds"], rec.wheel_speeds)
    _, q = body_frames(sim.plant.scene, rec, rec.times_s[-1:], rec.positions[-1:])
    drawn = 2 * np.arctan2(q[0, 6::7], q[0, 3::7])  # the yaw quaternions (cos th/2, 0, 0, sin th/2)
    np.testing.assert_allclose(np.angle(np.exp(1j * (drawn - yaw[-1]))), 0, atol=1e-9)


def twin_simulation(duration_s=0.5, record_every=3, dt=0.01):
    g = WheelGeometry(lookahead_m=0.1, heading0_rad=tuple(np.linspace(-3.0, 3.0, N)))
    x0 = np.column_stack([np.linspace(-1.75, 1.75, N), np.full(N, -2.2)])
    return Simulation(CoverageGame.demo(), graphs.ring(N), k=3.0, alpha=3.0, scheme=Periodic(dt),
                      duration_s=duration_s, dt_s=dt, plant=UnicycleTwin(N, g, dt), x0=x0,
                      record_every=record_every)


def twin_truth(twin):
    """The twin's heading and, by hand from its state, the rolling wheel speeds ``(v -+ b w) / r``."""
    g, th = twin.geometry, twin.headings()
    v = np.hypot(twin.V[:, 0], twin.V[:, 1]) * np.sign(twin.V[:, 0] * np.cos(th) + twin.V[:, 1] * np.sin(th))
    w = twin.V[:, 2]
    return th, np.column_stack([v - g.half_axle_m * w, v + g.half_axle_m * w]) / g.wheel_radius_m


def test_the_twin_records_its_state_at_the_record_steps_in_chunks_as_in_one_run():
    sim = twin_simulation()  # 50 steps every 3: rows at 0, 3, ..., 48 and 50
    seen = stepped_in_chunks(sim, 3, twin_truth)
    rec = sim.record()
    np.testing.assert_array_equal(np.rint(rec.times_s / rec.dt_s), [*range(0, 50, 3), 50])
    th, speeds = map(np.array, zip(*seen))
    np.testing.assert_array_equal(rec.headings, th)
    np.testing.assert_allclose(rec.wheel_speeds, speeds, rtol=1e-12, atol=1e-12)
    assert np.ptp(rec.headings[:, 0]) > 0.1  # the headings did change
    whole = twin_simulation()
    whole.run()
    for chunks in ((1, 2, 4, 50), (5, 5, 40, 1)):
        part = twin_simulation()
        for n in chunks:
            part.step(n)
        for other in (whole.record(), part.record()):
            np.testing.assert_array_equal(other.headings, rec.headings)
            np.testing.assert_array_equal(other.wheel_speeds, rec.wheel_speeds)
    # the memory budget counts the rows (18 of N headings and 2 N wheel speeds), twice as the loop's own
    rows = sim._rec
    assert sim.footprint["records"] == 2 * (rows.times.nbytes + rows.pos.nbytes + rows.vel.nbytes) + 2 * 8 * 18 * 3 * N
    # a reset (the environment's) records the run again, from row 0
    sim.reset()
    sim.run()
    np.testing.assert_array_equal(sim.record().headings, rec.headings)


class HookedTwin(UnicycleTwin):
    """The twin without a compiled form: the loop asks Python to step it (``NEED_PLANT_STEP``)."""

    def compiled_form(self, dt):
        return None


def test_a_plant_stepped_from_python_records_the_same_rows():
    compiled = twin_simulation(duration_s=0.2, record_every=4)
    hooked = twin_simulation(duration_s=0.2, record_every=4)
    hooked.plant = HookedTwin(N, compiled.plant.geometry, 0.01)
    hooked.reset()
    a, b = (s.run() and s.record() for s in (compiled, hooked))
    assert "plant" in hooked.hooks and compiled.hooks == {}
    np.testing.assert_array_equal(a.times_s, b.times_s)
    np.testing.assert_allclose(b.headings, a.headings, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.wheel_speeds, a.wheel_speeds, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(b.headings[-1], hooked.plant.headings())


def test_rows_the_plant_did_not_record_are_nan_and_a_bare_reset_records_nothing():
    twin = UnicycleTwin(2, WheelGeometry(heading0_rad=(0.0, 1.0)), 0.01)
    twin.reset(np.zeros((2, 2)), np.array([[0.1, 0.0], [0.0, 0.2]]))
    twin.start_record(3, 10)
    for _ in range(10):  # stepped from Python (a plant without a compiled form is stepped so)
        twin.apply(np.array([[0.5, 0.0], [0.0, -0.5]]))
        twin.step(0.01)
    full = twin.body_record(np.array([0, 3, 6, 9, 10]))
    np.testing.assert_array_equal(full["headings"][-1], twin.headings())
    # a diverged run's record ends with its last finite state, at a step the plant did not record
    cut = twin.body_record(np.array([0, 3, 6, 8]))
    np.testing.assert_array_equal(cut["headings"][:3], full["headings"][:3])
    assert np.isnan(cut["headings"][3]).all() and np.isnan(cut["wheel_speeds"][3]).all()
    twin.reset(np.zeros((2, 2)), np.zeros((2, 2)))
    assert twin.body_record(np.array([0])) is None


def test_the_loader_counts_the_wheeled_rows_the_simulation_allocates():
    """The scenario loader's memory check (``simulation.memory_gib``) counts the rows a wheeled plant records
    itself: the smallest budget the loader accepts builds a Simulation, whose own check counts them too (a
    loader that left them out accepted 0.98 GiB for this run, which the Simulation then refused)."""
    from robots_nash.app.config import ScenarioError
    from robots_nash.model.registry import ROBOTS
    from robots_nash.physics.wheel_step import BodyRecord

    assert ROBOTS["diff_drive"].facts["recorded_floats"] == BodyRecord.FLOATS
    base = ["simulation.plant=ideal", "simulation.duration_s=20000"]

    def loads(gib: float) -> bool:
        try:
            load_setup(SCENARIO, [*base, f"simulation.memory_gib={gib!r}"])
        except ScenarioError:
            return False
        return True

    lo, hi = 0.01, 10.0
    while hi - lo > 1e-6 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if loads(mid) else (mid, hi)
    load_setup(SCENARIO, [*base, f"simulation.memory_gib={hi!r}"]).simulation()  # not refused
    rows = 2_000_001  # 20,000 s at dt = 0.01 s, every step recorded
    assert hi * 2**30 >= 2 * 8 * rows * (1 + 2 * 2 * N + 3 * N)  # times, positions, velocities, body rows

"""Honest numbers: times to a tolerance at step resolution whatever ``record_every``, MuJoCo's
instability warnings end a run as diverged, ``compare`` exits 3 and agrees with stderr, every JSON is
strict, no third-party warning reaches stderr raw, and a safety distance the walls cannot hold is
refused up front."""
import json
import math
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from robots_nash.app import plots
from robots_nash.app.config import load_setup
from robots_nash.errors import RobotsNashError
from robots_nash.sim.record import EventLog, RunRecord

ROOT = Path(__file__).parent.parent.parent
PAPER = ROOT / "scenarios" / "cournot_paper.toml"
CROWDED = ROOT / "scenarios" / "coverage_crowded.toml"
NO_VIDEO = ["output.video=false"]


def cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "robots_nash", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout)


def strict_json(path: Path):
    """``json.loads`` refusing NaN / Infinity (what a strict parser does)."""
    def refuse(name):
        raise ValueError(f"{path.name}: non-standard JSON constant {name}")
    return json.loads(path.read_text(), parse_constant=refuse)


def time_to_by_hand(times: np.ndarray, errors: np.ndarray, tol: float) -> float:
    """The first recorded time after which the error stays below ``tol`` (nan: not by the end)."""
    bad = [k for k in range(errors.size) if not errors[k] < tol]
    if not bad:
        return float(times[0])
    return float(times[bad[-1] + 1]) if bad[-1] + 1 < times.size else math.nan


# ---- (a) times to a tolerance at step resolution ----------------------------------------------------
@pytest.mark.parametrize("plant", ["mujoco", "ideal"])
def test_time_to_does_not_depend_on_record_every(plant):
    base = [f'simulation.plant="{plant}"', "simulation.duration_s=60"] + NO_VIDEO
    fine = load_setup(PAPER, base + ["simulation.record_every=1"]).run(raise_on_divergence=False)
    assert fine.times_s.size == 6001
    # independent of the loop's tracking: the errors recomputed from the positions, the definition by hand
    err = np.sqrt(((fine.positions - fine.nash_equilibrium) ** 2).sum(-1)).max(-1)
    want = {tol: time_to_by_hand(fine.times_s, err, tol) for tol in (1e-2, 1e-3)}
    assert all(0 < t < 59 for t in want.values()), want  # reached within the horizon, not at t = 0
    assert fine.time_to(1e-2) == want[1e-2] and fine.time_to(1e-3) == want[1e-3]
    for every in (37, 5999):
        rec = load_setup(PAPER, base + [f"simulation.record_every={every}"]).run(raise_on_divergence=False)
        assert rec.times_s.size < 200  # decimated: the record alone could not say
        assert rec.time_to(1e-2) == want[1e-2] and rec.time_to(1e-3) == want[1e-3], every
        s = rec.summary()
        assert s["time_to_1e-2"] == want[1e-2] and s["time_to_1e-3"] == want[1e-3]


@pytest.mark.parametrize("n", [1, 2, 3, 7, 8, 9, 16, 21, 128])
def test_the_loops_error_is_numpys_bit_for_bit(n):
    """The per-step error the loop compares with the tolerances sums the squares in numpy's order
    (sequential below 8 terms, numpy's 8 partial sums from 8 on): any other order differs in the last bit
    for some rows, and a time to tol could then differ from the record's at K = 1."""
    from robots_nash.sim.phases import _sq_dist
    rng = np.random.default_rng(n)
    x = rng.normal(size=(400, n)) * rng.uniform(0.1, 100, size=(400, 1))
    ne = rng.normal(size=(400, n))
    want = np.linalg.norm(x - ne, axis=-1)
    got = np.array([math.sqrt(_sq_dist(x, ne, i)) for i in range(400)])
    assert np.array_equal(got, want)


@pytest.mark.parametrize("tol", [1e-2, 1e-3])
def test_the_loops_squared_comparison_is_the_square_roots(tol):
    """The loop compares the squared error with a threshold instead of the error with tol: the same
    answer for every double near the boundary (where tol ** 2 itself would answer wrongly for 1e-2)."""
    from robots_nash.sim.phases import ABOVE_SQ
    from robots_nash.sim.record import STEP_TOLERANCES
    m = ABOVE_SQ[STEP_TOLERANCES.index(tol)]
    near = [m]
    for direction in (0.0, 1.0):
        w = m
        for _ in range(200):
            w = math.nextafter(w, direction)
            near.append(w)
    near = np.array(near + [tol * tol, 0.0, 1.0])
    assert np.array_equal(np.sqrt(near) < tol, near < m)


@pytest.mark.slow
def test_time_to_on_the_command_line_ignores_record_every(tmp_path):
    got = {}
    for every in (1, 5999):
        out = tmp_path / f"k{every}"
        res = cli("run", PAPER, "--no-video", "--out", out, "--set", "simulation.plant=ideal",
                  "--set", "simulation.duration_s=60", "--set", f"simulation.record_every={every}")
        assert res.returncode == 0, res.stderr
        s = strict_json(out / "summary.json")
        got[every] = (s["time_to_1e-2"], s["time_to_1e-3"])
    assert got[1] == got[5999] and None not in got[1] and got[1][1] < 59.0


# ---- (b) MuJoCo's instability warnings end the run ---------------------------------------------------
def _mujoco_sim(bindings: bool):
    setup = load_setup(PAPER, ["simulation.duration_s=1"] + NO_VIDEO)
    plant = setup.make_plant()
    if bindings:  # a subclass that overrides step(): the loop steps it through the Python bindings
        from robots_nash.physics.mujoco_plant import MuJoCoPlant

        class Stepped(MuJoCoPlant):
            def step(self, dt):
                super().step(dt)
        plant = Stepped(plant.scene)
    sim = setup.simulation(plant=plant)
    assert bool(sim.hooks) == bindings, sim.hooks
    return sim


@pytest.mark.parametrize("bindings", [False, True], ids=["compiled", "bindings"])
def test_a_control_mujoco_ignores_ends_the_run_as_diverged(bindings):
    sim = _mujoco_sim(bindings)
    sim.step(10)
    sim.set_control_override(2, [1e11])  # finite, but beyond MuJoCo's 1e10: it zeroes the force (BADCTRL)
    sim.run()
    rec = sim.record()
    assert sim.diverged and rec.diverged
    assert "BADCTRL" in rec.message and "CTRL" in rec.message.replace("BADCTRL", ""), rec.message
    assert "step 11" in rec.message  # the step the override first acted on, on both paths
    assert rec.times_s[-1] == pytest.approx(10 * sim.dt_s) and np.isfinite(rec.positions).all()


@pytest.mark.slow
def test_badctrl_through_the_command_line_exits_3(tmp_path):
    # k = 1e6 (u = -k v - ...) asks MuJoCo for a control beyond 1e10 while the state is still inside the
    # divergence bound (4.8e7): MuJoCo zeroes the force and, before, the robot coasted on
    res = cli("run", PAPER, "--no-video", "--out", tmp_path / "o", "--set", "simulation.duration_s=1",
              "--set", "rule.k=1e6", "--set", "rule.alpha=1")
    assert res.returncode == 3, res.stderr
    err = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(err) == 1 and "BADCTRL" in err[0] and "CTRL at ACTUATOR" in err[0], res.stderr
    assert strict_json(tmp_path / "o" / "summary.json")["diverged"] is True


# ---- (c) compare exits 3 and agrees with stderr -------------------------------------------------------
DIVERGING = ["--schemes", "event,periodic", "--set", "communication.period_s=0.5", "--set",
             "simulation.plant=ideal", "--set", "simulation.duration_s=20"]


@pytest.fixture(scope="module")
def diverging_compare(tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp") / "out"
    return out, cli("compare", PAPER, "--out", out, *DIVERGING)


def test_compare_with_a_diverging_scheme_exits_3_and_writes_its_outputs(diverging_compare):
    out, res = diverging_compare
    assert res.returncode == 3, res.stderr
    assert {p.name for p in out.iterdir()} >= {"compare.md", "compare.png", "compare.json"}
    facts = strict_json(out / "compare.json")["schemes"]
    assert facts["periodic"]["diverged"] is True and facts["event"]["diverged"] is False


def test_compare_table_says_what_stderr_says(diverging_compare):
    out, res = diverging_compare
    said = [ln for ln in res.stderr.splitlines() if ln.startswith("error:") and "periodic" in ln]
    assert len(said) == 1, res.stderr
    t_err = re.search(r"diverged at t = ([0-9.e+-]+) s \(step (\d+)\)", said[0])
    row = next(ln for ln in res.stdout.splitlines() if ln.startswith("| periodic |"))
    t_tab = re.search(r"diverged at t = ([0-9.e+-]+) s \(step (\d+)\)", row)
    assert t_err and t_tab and t_err.groups() == t_tab.groups(), (said[0], row)
    dt = 0.01  # the scenario's step: the time is that of the step named
    assert float(t_tab[1]) == pytest.approx(int(t_tab[2]) * dt)
    assert row in (out / "compare.md").read_text()


# ---- (e) nothing but the program's own lines on stderr -----------------------------------------------
OWN = ("warning:", "error:", "note:")


def _only_own_lines(stderr: str) -> list[str]:
    progress = re.compile(r"^\S+: \d+ steps of dt = \S+ s on the \w+ plant \.\.\.$"
                          r"|^sweep: \d+ runs on the \w+ engine; a line as each one finishes$"
                          r"|^sweep: \d+/\d+ done after ")  # sweep's progress, a line per run
    return [ln for ln in stderr.splitlines() if ln and not ln.startswith(OWN) and not progress.match(ln)]


def test_compare_with_a_diverging_scheme_prints_only_its_own_lines(diverging_compare):
    _, res = diverging_compare
    assert _only_own_lines(res.stderr) == [], res.stderr


@pytest.mark.slow
def test_sweep_where_every_point_diverges_prints_only_its_own_lines(tmp_path):
    res = cli("sweep", PAPER, "--grid", "communication.b=0.01,0.02", "--set", "rule.k=1e6", "--set",
              "rule.alpha=1e6", "--set", "simulation.plant=ideal", "--set", "simulation.duration_s=1",
              "--out", tmp_path / "sw", "--workers", "1")
    assert res.returncode in (0, 3), res.stderr
    assert _only_own_lines(res.stderr) == [], res.stderr
    rows = strict_json(tmp_path / "sw" / "sweep.json")["rows"]
    assert rows and all(r["diverged"] for r in rows)


def _one_instant_record() -> RunRecord:
    """A run that diverged at its first step: one record, at t = 0."""
    N, dt = 3, 0.01
    pos = np.ones((1, N, 1))
    return RunRecord(times_s=np.zeros(1), positions=pos, velocities=np.zeros_like(pos), errors=np.ones(1),
                     estimates=np.ones((1, N, N, 1)), estimate_times_s=np.zeros(1),
                     final_estimates=np.ones((N, N, 1)),
                     events=EventLog(n_agents=N, agents=np.zeros(0, int), times_s=np.zeros(0), dt_s=dt),
                     nash_equilibrium=np.zeros((N, 1)), dt_s=dt, diverged=True,
                     message="the run diverged at t = 0.01 s (step 1): test")


def test_figures_of_a_run_that_diverged_at_once_raise_no_warning():
    rec = _one_instant_record()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for draw in plots.RUN_FIGURES.values():
            draw(rec).canvas.draw()
        plots.compare({"a": rec, "b": rec}).canvas.draw()


# ---- (d) strict JSON --------------------------------------------------------------------------------
@pytest.mark.slow
def test_bench_json_is_strict(tmp_path):
    out = tmp_path / "bench"
    res = cli("bench", "--quick", "--sizes", "5", "--no-render", "--out", out)
    assert res.returncode == 0, res.stderr
    doc = strict_json(out / "bench.json")
    assert doc["loop"] and "exponent" in doc  # one size: no exponent to fit, null rather than NaN
    assert all(v is None or math.isfinite(v) for v in doc["exponent"].values())


# ---- (f) a safety distance the walls cannot hold ----------------------------------------------------
def _walls_m() -> tuple[float, float]:
    """The crowded scenario's walls (m): the top camera's 16:9 rectangle of half height
    ``plant.arena_half_size_m`` (2 m), ``safety.arena_margin_m`` (0.15 m) inside."""
    half, margin = 2.0, 0.15
    return 2 * (half * 16 / 9 - margin), 2 * (half - margin)


@pytest.mark.slow
def test_a_safety_distance_the_walls_cannot_hold_is_refused(tmp_path):
    W, H = _walls_m()
    # 5 discs of diameter D inside the walls grown by D/2: 5 pi D^2 / 4 <= (W + D)(H + D) is necessary
    q = 5 * math.pi / 4 - 1
    bound = ((W + H) + math.sqrt((W + H) ** 2 + 4 * q * W * H)) / (2 * q)
    assert bound < math.hypot(W, H)
    too_far = math.ceil(bound + 0.1)
    out = tmp_path / "o"
    res = cli("run", CROWDED, "--no-video", "--out", out, "--set", f"safety.min_distance_m={too_far}")
    assert res.returncode == 2, res.stderr
    assert "safety.min_distance_m" in res.stderr and f"got {too_far}" in res.stderr, res.stderr
    assert f"at most {bound:.4g} m" in res.stderr, res.stderr
    assert not out.exists()  # refused before anything was simulated or written
    load_setup(CROWDED, [f"safety.min_distance_m={bound * 0.99}"])  # just below the bound: accepted
    with pytest.raises(RobotsNashError, match="safety.min_distance_m"):
        load_setup(CROWDED, [f"safety.min_distance_m={bound * 1.01}"])

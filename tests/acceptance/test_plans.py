"""Plans checked before work: a video whose frames or memory come from a typo'd ``output.speed`` /
``output.fps`` is refused up front (exit 2, nothing simulated, nothing written), not after the run
by the kernel's OOM killer or a traceback.

Every subprocess runs under an address-space limit (:data:`AS_LIMIT`), so a build that does
allocate the plan fails with a MemoryError instead of taking the machine down.
"""
import math
import os
import resource
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenarios" / "cournot_paper.toml"
#: Address space a CLI subprocess may take (numba and MuJoCo need a few GiB of it to start).
AS_LIMIT = 6 * 2**30
#: Hang guard: a refusal comes in seconds; a build that simulates and renders takes far longer.
REFUSAL_S = 120


def _limit() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (AS_LIMIT, AS_LIMIT))


def cli(*args):
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    return subprocess.run([sys.executable, "-m", "robots_nash", *map(str, args)], capture_output=True, text=True,
                          timeout=REFUSAL_S, preexec_fn=_limit, env=env)


def paper_duration() -> float:
    return float(tomllib.loads(PAPER.read_text())["simulation"]["duration_s"])


def assert_refused_before_work(res, out: Path, *words: str) -> None:
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr, res.stderr
    assert "simulating" not in res.stderr  # the progress line of the run: nothing was simulated
    assert not out.exists()  # nothing written
    for w in words:
        assert w in res.stderr, (w, res.stderr)


@pytest.mark.slow
@pytest.mark.parametrize("speed", ["1e-6", "1e-300"])
def test_a_tiny_speed_is_refused_before_simulating(tmp_path, speed):
    out = tmp_path / "out"
    res = cli("run", PAPER, "--out", out, "--set", f"output.speed={speed}")
    frames = math.floor(paper_duration() * 30 / float(speed)) + 1  # the module's timing rule, 30 fps default
    assert_refused_before_work(res, out, "output.speed", "output.fps", f"{frames:.4g} frames", "1,000,000")


@pytest.mark.slow
def test_a_high_fps_is_refused_too(tmp_path):
    out = tmp_path / "out"
    # 240 fps at speed 1e-3: 3.6e6 frames of a 15 s run
    res = cli("run", PAPER, "--out", out, "--set", "output.fps=240", "--set", "output.speed=0.001")
    frames = math.floor(paper_duration() * 240 / 0.001) + 1
    assert_refused_before_work(res, out, "output.fps", f"{frames:.4g} frames")


@pytest.mark.slow
def test_the_memory_budget_is_checked_with_the_bytes_and_the_limit(tmp_path):
    out = tmp_path / "out"
    # 22 501 frames of 5 robots fit the frame limit, not a 0.01 GiB budget (each frame's plan is > 1 kB)
    res = cli("run", PAPER, "--out", out, "--set", "output.speed=0.02", "--set", "simulation.memory_gib=0.01")
    assert_refused_before_work(res, out, "output.speed", "0.01 GiB", "GiB", f"{math.floor(15 * 30 / 0.02) + 1:.4g}")


@pytest.mark.slow
def test_no_video_runs_whatever_the_video_settings(tmp_path):
    out = tmp_path / "out"
    res = cli("run", PAPER, "--out", out, "--no-video", "--set", "output.speed=1e-300", "--set", "output.width=641",
              "--set", "simulation.plant=ideal", "--set", "simulation.duration_s=0.5")
    assert res.returncode == 0, res.stderr
    assert (out / "summary.json").is_file()


@pytest.mark.slow
def test_an_odd_frame_is_refused_before_the_run_when_a_video_is_made(tmp_path):
    out = tmp_path / "out"
    res = cli("run", PAPER, "--out", out, "--set", "output.width=1281")
    assert_refused_before_work(res, out, "output.width", "even", "1281")


def test_write_video_refuses_a_huge_plan_before_allocating():
    from robots_nash.app.config import load_setup
    from robots_nash.errors import ParameterError
    from robots_nash.render.video import write_video

    setup = load_setup(PAPER, ["simulation.plant='ideal'", "simulation.duration_s=0.5"])
    record = setup.run()
    with pytest.raises(ParameterError, match="speed") as info:
        write_video(record, "/nonexistent-dir/never.mp4", graph=setup.graph, speed=1e-300)
    frames = math.floor(float(record.times_s[-1]) * 30 / 1e-300) + 1
    assert f"{frames:.4g} frames" in str(info.value)


def test_plan_size_counts_frames_as_the_video_draws_them():
    """The estimate's frame count is the one the overlay plan makes, and its bytes bound what the
    plan's per-frame arrays take (measured on a small plan)."""
    from robots_nash.app.config import load_setup
    from robots_nash.physics.scene import build_scene
    from robots_nash.render.overlay import Plan
    from robots_nash.render.video import plan_size

    setup = load_setup(PAPER, ["simulation.plant='ideal'", "simulation.duration_s=1.3"])
    record = setup.run()
    scene = build_scene(5, 1)
    plan = Plan(scene, record, record.times_s, record.positions, setup.graph, fps=240, speed=0.05, trail_s=3.0,
                flash_s=0.2)
    size = plan_size(float(record.times_s[-1]), 5, 1, fps=240, speed=0.05, width=640, height=480, trail_s=3.0)
    assert size.frames == plan.n_frames
    held = sum(a.nbytes for a in vars(plan).values() if isinstance(a, np.ndarray))
    assert held <= size.bytes


def test_env_render_refuses_a_huge_trail_grid_before_any_gl():
    from robots_nash.app.config import ScenarioError
    from robots_nash.env import parallel_env

    env = parallel_env(PAPER, render_mode="rgb_array", **{"simulation.plant": "ideal", "simulation.duration_s": 1.0,
                                                          "output.speed": 1e-300})
    env.reset(seed=0)
    with pytest.raises(ScenarioError, match="output.speed"):
        env.render()

"""``robots-nash watch`` (robots_nash.app.watch), Simulation.set_scheme and the shared overlay module.

The window tests run the real viewer under Debian's Xvfb (``xvfb-run``, installed by .ci/run) with
Mesa's software GL and take screenshots with ImageMagick's ``import``; they are skipped, saying
why, only where those programs are missing. Everything else runs headless.
"""
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from guards import HANG_S
from reference_loop import reference_run

from robots_nash import graphs
from robots_nash.app.config import load_setup
from robots_nash.model.communication import Continuous, DynamicEvent, Periodic
from robots_nash.model.games import CoverageGame
from robots_nash.sim.simulation import Simulation

ROOT = Path(__file__).resolve().parents[2]
COVERAGE = ROOT / "scenarios" / "coverage.toml"
XVFB_ARGS = "-screen 0 1280x1024x24 +extension GLX +render -noreset -br"
HAVE_X = shutil.which("xvfb-run") is not None and shutil.which("import") is not None
needs_x = pytest.mark.skipif(not HAVE_X, reason="Debian's xvfb (xvfb-run) and imagemagick (import) are not "
                                                "installed: `apt-get install xvfb xauth imagemagick`")


# ---- Simulation.set_scheme against the reference loop ----------------------------------------------
def test_set_scheme_mid_run_matches_the_reference_loop():
    """event -> continuous -> periodic -> event at steps 100, 180, 240: the same trajectory (1e-9) and
    broadcasts as the plain reference loop whose scheme changes at those steps."""
    game, graph = CoverageGame.demo(), graphs.ring(8)
    k = alpha = 3.0
    switches = {100: ("continuous", Continuous()), 180: ("periodic", Periodic(period_s=0.1)),
                240: ("event", DynamicEvent())}

    def scheme_at(s):
        return next((switches[b][0] for b in sorted(switches, reverse=True) if s >= b), "event")

    ref, ref_events = reference_run(game, graph, k=k, alpha=alpha, scheme=scheme_at, period_s=0.1,
                                    duration_s=3.0, dt_s=0.01)
    sim = Simulation(game, graph, k=k, alpha=alpha, scheme=DynamicEvent(), duration_s=3.0, dt_s=0.01)
    for step in sorted(switches):
        sim.step(step - sim.step_index)
        sim.set_scheme(switches[step][1])
    sim.run()
    rec = sim.record()
    np.testing.assert_allclose(rec.positions, ref, atol=1e-9, rtol=0)
    counts = np.bincount([a for _, a in ref_events], minlength=8)
    np.testing.assert_array_equal(sim.broadcasts, counts)
    logged = sorted(zip((rec.events.times_s / 0.01).round().astype(int).tolist(), rec.events.agents.tolist()))
    assert logged == sorted(e for e in ref_events if not 100 <= e[0] < 180)  # continuous: counted, not logged
    assert any(100 <= s < 180 for s, _ in ref_events) and any(s >= 240 for s, _ in ref_events)


# ---- the live run (headless) -------------------------------------------------------------------
@pytest.fixture(scope="module")
def coverage_setup():
    return load_setup(COVERAGE, ["simulation.duration_s=30"])


def live_run(setup, **options):
    from robots_nash.app.watch import LiveRun, WatchOptions

    return LiveRun(setup, setup.make_plant("mujoco"), WatchOptions(**options))


def test_perturbation_force_reaches_the_physics(coverage_setup):
    """A force in data.xfrc_applied (what the viewer's Ctrl+drag writes) moves the robot by
    F / m dt^2 / 2 in one step (RK4 is exact for a held control and force) and is not cleared."""
    a, b = coverage_setup.make_plant("mujoco"), coverage_setup.make_plant("mujoco")
    sa, sb = coverage_setup.simulation(plant=a), coverage_setup.simulation(plant=b)
    body = int(b.scene.body_ids[2])
    F = np.array([0.6, -0.3, 0.0])
    b.data.xfrc_applied[body, :3] = F
    sa.step(1)
    sb.step(1)
    m, dt, scale = b.model.body_subtreemass[body], 0.01, b.scene.scale
    expect = np.zeros((8, 2))
    expect[2] = 0.5 * F[:2] / m * dt**2 / scale
    np.testing.assert_allclose(sb.positions - sa.positions, expect, atol=1e-12)
    sb.step(10)
    np.testing.assert_array_equal(b.data.xfrc_applied[body, :3], F)


def test_keys_pause_speed_restart_scheme_and_kick(coverage_setup):
    run = live_run(coverage_setup, speed=2.0, kick_agent=3, kick_size=0.5)
    x0 = run.sim.positions.copy()
    assert run.advance(0.5, budget_s=5.0) == 100  # 0.5 wall s at 2x: 1 simulated s
    assert run.sim.time_s == pytest.approx(1.0)
    run.on_key(32)  # space
    run.apply_actions()
    assert run.paused and run.advance(0.5, budget_s=5.0) == 0
    run.on_key(32)
    for key in (61, 61, 45):  # '=' / '+', '+', '-'
        run.on_key(key)
    run.apply_actions()
    assert not run.paused and run.speed == 4.0
    before = run.sim.positions.copy()
    run.on_key(75)  # K
    run.apply_actions()
    moved = np.linalg.norm(run.sim.positions - before, axis=1)
    assert moved[3] == pytest.approx(0.5) and np.all(np.delete(moved, 3) == 0)
    run.on_key(67)  # C: event -> continuous
    run.apply_actions()
    assert run.scheme_name == "continuous" and isinstance(run.sim.scheme, Continuous)
    b0 = run.sim.broadcasts.copy()
    run.advance(0.05, budget_s=5.0)  # 0.2 simulated s = 20 steps, every agent at every step
    np.testing.assert_array_equal(run.sim.broadcasts - b0, 20)
    run.on_key(82)  # R
    run.apply_actions()
    assert run.sim.time_s == 0 and np.array_equal(run.sim.positions, x0)
    run.on_key(ord("Q"))  # not ours: nothing happens
    run.apply_actions()
    assert run.sim.time_s == 0


def test_scripted_kick_fires_at_its_time_and_the_error_decays(coverage_setup):
    run = live_run(coverage_setup, speed=8.0, kick_at=(10.0,), kick_agent=0, kick_size=1.0)
    errors = []
    while not run.sim.finished:
        run.advance(0.1, budget_s=5.0)
        errors.append((run.sim.time_s, run.sim.error))
    (kick,) = run.kicks
    assert kick["t"] == pytest.approx(10.0) and kick["agent"] == 0
    t, e = np.array(errors).T
    before = e[t <= 10.0][-1]
    assert kick["error_after"] > before + 0.6  # the spike: a robot 1.0 away from where it was
    assert e[-1] < 0.1 * kick["error_after"]  # ... decays again


def test_viewer_and_video_draw_with_the_same_overlay_function(coverage_setup, monkeypatch, tmp_path):
    """Overlay.geoms is the one function: the viewer's user_scn gets exactly its visible geoms, and
    the video calls it once per frame."""
    import mujoco

    from robots_nash.render import overlay as ov

    calls = []
    real = ov.Overlay.geoms
    monkeypatch.setattr(ov.Overlay, "geoms", lambda self, frame: calls.append(frame) or real(self, frame))
    run = live_run(coverage_setup)
    run.advance(1.0, budget_s=5.0)
    scn = mujoco.MjvScene(run.plant.model, maxgeom=2000)
    n = run.draw(scn)
    assert len(calls) == 1 and n == scn.ngeom > 8
    g = real(run.overlay, calls[0])
    visible = np.flatnonzero(g.rgba[:, 3] > 0)
    assert n == visible.size
    got = np.array([scn.geoms[i].rgba for i in range(n)])
    np.testing.assert_allclose(got, g.rgba[visible], atol=1e-6)
    size = g.size.copy()
    disc = run.overlay.slices["flash"]
    size[disc] = np.column_stack([size[disc, 0], size[disc, 0], size[disc, 1]])  # a cylinder in mjvGeom: (r, r, h)
    np.testing.assert_allclose([scn.geoms[i].size for i in range(n)], size[visible], atol=1e-7)
    np.testing.assert_allclose([scn.geoms[i].pos for i in range(n)], g.pos[visible], atol=1e-6)

    from robots_nash.render.glbackend import gl_status
    if not gl_status()[0]:
        pytest.skip(f"no OpenGL context for the video half: {gl_status()[1]}")
    from robots_nash.render.video import write_video

    rec = coverage_setup.run(duration_s=1.0, plant="ideal")
    calls.clear()
    res = write_video(rec, tmp_path / "v.mp4", graph=coverage_setup.graph, fps=10, width=64, height=48,
                      **coverage_setup.scene_extras())
    assert len(calls) == res["frames"] == 11


# ---- the command without a display ------------------------------------------------------------------
def watch_cli(args, env, timeout=HANG_S):
    return subprocess.run([sys.executable, "-m", "robots_nash", "watch", str(COVERAGE), *args], capture_output=True,
                          text=True, env=env, cwd=ROOT, timeout=timeout)


@pytest.mark.slow
@pytest.mark.parametrize("display", [None, ":4242"], ids=["no DISPLAY", "no X server"])
def test_no_display_is_one_line_exit_2(display):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    if display:
        env["DISPLAY"] = display
    res = watch_cli(["--for", "1"], env)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr
    assert lines[0].startswith("error: watch: no ")
    assert ("DISPLAY is not set" if display is None else "no OpenGL window on display ':4242'") in lines[0]
    assert "robots-nash run" in lines[0]


@pytest.mark.slow
def test_bad_options_exit_2_before_anything_runs():
    res = watch_cli(["--speed", "0"], dict(os.environ))
    assert res.returncode == 2 and "--speed: expected a number in" in res.stderr and "Traceback" not in res.stderr
    res = watch_cli(["--kick-agent", "8"], dict(os.environ))
    assert res.returncode == 2 and "--kick-agent: expected a robot index in 0..7, got 8" in res.stderr


# ---- the window, under Xvfb -------------------------------------------------------------------------
SESSION = textwrap.dedent("""\
    set -u
    export MUJOCO_GL=glfw LIBGL_ALWAYS_SOFTWARE=1
    "$PY" -m robots_nash watch "$SCENARIO" --for 7 --speed 8 --kick-at 10 --kick-agent 0 --kick-size 1.0 \\
        --trace "$OUT/trace.json" > "$OUT/stdout.txt" 2> "$OUT/stderr.txt" &
    pid=$!
    k=0
    while kill -0 $pid 2>/dev/null; do
        sleep 0.5
        k=$((k + 1))
        import -window root "$OUT/shot_$(printf %03d $k).png" 2>/dev/null || true
    done
    wait $pid
    echo "exit=$?"
""")


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """One `watch --for 7` session on the coverage demo under Xvfb, with a scripted kick at 10 s and a
    root-window screenshot every half second."""
    out = tmp_path_factory.mktemp("watch")
    env = dict(os.environ, PY=sys.executable, SCENARIO=str(COVERAGE), OUT=str(out))
    env.pop("WAYLAND_DISPLAY", None)
    res = subprocess.run(["xvfb-run", "-a", "-s", XVFB_ARGS, "bash", "-c", SESSION], capture_output=True, text=True,
                         env=env, cwd=ROOT, timeout=300)
    return res, out


def window_shots(out: Path) -> list[np.ndarray]:
    import imageio.v3 as iio

    shots = [iio.imread(p)[..., :3] for p in sorted(out.glob("shot_*.png"))]
    return [s for s in shots if s.max() > 0]  # before the window opens / after it closes: black root


@needs_x
def test_watch_window_shows_every_robot_where_it_projects(session):
    res, out = session
    assert res.returncode == 0 and "exit=0" in res.stdout, res.stdout + res.stderr + (out / "stderr.txt").read_text()
    assert "Traceback" not in (out / "stderr.txt").read_text()
    trace = json.loads((out / "trace.json").read_text())
    shots = window_shots(out)
    assert len(shots) >= 3, "the viewer window never showed up in the screenshots"
    shot = shots[-2].astype(int)  # the run ended (t = 40 s) at about 5 s: robots at rest at final_world
    rows, cols = np.nonzero(shot.max(axis=-1) > 0)
    W, H = trace["viewport"]
    assert (cols.max() - cols.min() + 1, rows.max() - rows.min() + 1) == (W, H)  # the window, no decoration
    top, left = rows.min(), cols.min()
    from robots_nash.physics.scene import build_scene
    from robots_nash.render.overlay import top_light_gain

    gain = top_light_gain(build_scene(8, 2).model)  # headlight + sun on an upward face
    px = H / (2 * trace["arena_half_size_m"])  # camera 'top' is orthographic: its fovy is the visible height
    cx, cy = trace["arena_center_m"]
    colors = np.clip(gain * np.array(trace["colors"])[:, :3], 0, 1) * 255
    floor = shot[top:top + 8, left + W // 2]  # a strip of floor, for contrast
    for i, (x, y, _) in enumerate(trace["final_world"]):
        c, r = int(round(left + W / 2 + (x - cx) * px)), int(round(top + H / 2 - (y - cy) * px))
        patch = shot[r - 1:r + 2, c - 1:c + 2].reshape(-1, 3)
        dist = np.abs(patch - colors[i]).max(axis=1)
        assert dist.min() <= 12, (i, (r, c), patch.tolist(), colors[i].tolist())
        assert np.abs(floor - colors[i]).max(axis=1).min() > 12  # a colour the floor does not have


@needs_x
def test_watch_scripted_kick_spikes_and_decays_and_keeps_real_time(session):
    res, out = session
    assert res.returncode == 0, res.stderr
    trace = json.loads((out / "trace.json").read_text())
    (kick,) = trace["kicks"]
    assert kick["t"] == pytest.approx(10.0) and kick["agent"] == 0
    log = trace["frames_log"]
    t = np.array([f["t"] for f in log])
    e = np.array([f["error"] for f in log])
    before = e[t < 10.0]
    after = e[t >= 10.0]
    assert before.size and after.size
    assert after.max() > before[-1] + 0.6  # the spike (a kick of 1.0)
    assert e[-1] < 0.05 * after.max()  # decays again by the end (t = 40 s)
    assert t[-1] == pytest.approx(40.0)
    assert trace["frames"] > 20 and 0 < trace["viewer_fps"][0] <= trace["viewer_fps"][1]
    assert 0.5 < trace["sim_per_wall"] / 8.0 < 1.2  # speed 8 kept up with (within the frame-budget rule)


@pytest.mark.slow
def test_cli_help_lists_the_keys():
    res = subprocess.run([sys.executable, "-m", "robots_nash", "watch", "--help"], capture_output=True, text=True,
                         cwd=ROOT, timeout=HANG_S)
    assert res.returncode == 0
    for key in ("space", "+ / -", "R ", "K ", "C ", "Ctrl+right drag", "--kick-at", "--for", "--speed"):
        assert key in res.stdout

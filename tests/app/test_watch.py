"""``robots-nash watch`` (robots_nash.app.watch), Simulation.set_scheme and the shared overlay module.

The window tests run the real viewer under Debian's Xvfb (``xvfb-run``, installed by .ci/run) with
Mesa's software GL, take screenshots with ImageMagick's ``import`` and press keys through the X
server's XTest extension (``libXtst``, by ctypes); they are skipped, saying why, only where those
are missing. Everything else runs headless (the P key's pictures and the plots' axes off-screen,
skipped without an OpenGL context).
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
    assert len(calls) == 1 and n > 8 and scn.ngeom == n + 8  # the overlay's geoms, then the 8 robot numbers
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


# ---- ticks, robot numbers, key help, screenshots (headless) ------------------------------------------
def tick_labels(lo, hi, n, fmt):
    from robots_nash.app.watch_view import tick_text

    return [tick_text(fmt, lo + (hi - lo) * i / (n - 1)) for i in range(n)]


def test_tick_text_is_mujocos_label_text():
    """MuJoCo's rule, by hand: printf, then trailing zeros dropped only after a decimal point."""
    from robots_nash.app.watch_view import tick_text

    assert tick_text("%.2g", 250) == "2.5e+02"  # MuJoCo's default y format: what the issue saw
    assert [tick_text("%.0f", 250), tick_text("%.0f", 100), tick_text("%.1f", 2.0), tick_text("%.2f", 0.5)] == \
        ["250", "100", "2", "0.5"]
    assert [tick_text("10^%.0f", v) for v in (-3, 0, -10, 2)] == ["10^-3", "10^0", "10^-10", "10^2"]


@pytest.mark.parametrize("lo, hi, mujoco_y, expect", [
    (0, 250, False, ["0", "50", "100", "150", "200", "250"]),
    (0, 0.001, False, ["0", "0.0002", "0.0004", "0.0006", "0.0008", "0.001"]),
    (0, 1e5, False, ["0", "20000", "40000", "60000", "80000", "100000"]),
    (0, 3.7, False, ["0", "1", "2", "3", "4"]),
    (0, 237, True, ["0", "100", "200", "300"]),  # MuJoCo widens y to multiples of 100 anyway
    (0, 1e5, True, ["0", "20000", "40000", "60000", "80000", "100000"]),
])
def test_ticks_read_as_plain_numbers(lo, hi, mujoco_y, expect):
    from robots_nash.app.watch_view import axis_ticks, mujoco_y_range

    a, b, n, fmt = axis_ticks(lo, hi, mujoco_y=mujoco_y)
    labels = tick_labels(a, b, n, fmt)
    assert labels == expect and a <= lo and b >= hi
    if mujoco_y:  # MuJoCo keeps the range as given: what is drawn is what the labels say
        assert mujoco_y_range(a, b) == (a, b)


def test_log_axis_ticks_are_powers_of_ten():
    from robots_nash.app.watch_view import axis_ticks, mujoco_y_range

    a, b, n, fmt = axis_ticks(-3.2, 0.4, mujoco_y=True, power=True)
    assert tick_labels(a, b, n, fmt) == ["10^-4", "10^-3", "10^-2", "10^-1", "10^0", "10^1"]
    for lo, hi in ((-0.3, 0.5), (-7.1, 0.2), (-15.5, 1.0), (2.0, 2.0)):
        a, b, n, fmt = axis_ticks(lo, hi, mujoco_y=True, power=True)
        ticks = [a + (b - a) * i / (n - 1) for i in range(n)]
        assert mujoco_y_range(a, b) == (a, b) and 3 <= n <= 6 and a <= lo and b >= hi
        assert all(t == round(t) for t in ticks), ticks  # every label an exact power of ten


def gl_or_skip():
    from robots_nash.render.glbackend import gl_status

    ok, why = gl_status()
    if not ok:
        pytest.skip(f"no OpenGL context: {why}")
    import mujoco

    return mujoco


def test_mujoco_draws_the_axes_we_chose(coverage_setup):
    """mjr_figure itself (off-screen) reports the ranges it drew (xaxisdata / yaxisdata): ours."""
    mujoco = gl_or_skip()
    from robots_nash.app.watch_view import mj_figures

    run = live_run(coverage_setup)
    for _ in range(30):
        run.advance(0.2, budget_s=5.0)
        run.sample_figures()
    model = run.plant.model
    gl = mujoco.GLContext(640, 480)
    gl.make_current()
    con = mujoco.MjrContext(model, 100)
    try:
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
        rect = mujoco.MjrRect(0, 0, 640, 480)
        figs = mj_figures(mujoco, run.figure_data(), rect)
        for frect, fig in figs:
            asked = (tuple(fig.range[0]), tuple(fig.range[1]))
            mujoco.mjr_figure(frect, fig, con)
            assert (tuple(fig.xaxisdata), tuple(fig.yaxisdata)) == asked
        (_, err), (_, bc) = figs
        assert err.yformat == "10^%.0f" and bc.yformat == "%.0f" and err.xformat == "%.0f"
    finally:
        con.free()
        gl.free()


def test_robot_numbers_are_label_geoms_beside_each_robot(coverage_setup):
    import mujoco

    run = live_run(coverage_setup)
    run.advance(1.0, budget_s=5.0)
    scn = mujoco.MjvScene(run.plant.model, maxgeom=2000)
    n = run.draw(scn)
    labels = [scn.geoms[i] for i in range(scn.ngeom) if scn.geoms[i].label]
    assert [g.label for g in labels] == [str(i) for i in range(8)]
    assert all(g.type == mujoco.mjtGeom.mjGEOM_LABEL for g in labels) and scn.ngeom == n + 8
    r = coverage_setup.make_plant("mujoco").scene.robot_radius_m
    world = run.scene.world_positions(run.sim.positions)
    np.testing.assert_allclose([g.pos for g in labels], world + [1.3 * r, 1.3 * r, r], atol=1e-6)


def spot_rect(spot, box, w, h):
    """The help box's (left, top, right, bottom) pixels at a grid position, worked out here."""
    bw, bh = box
    return {"mjGRID_BOTTOMRIGHT": (w - bw, h - bh, w, h), "mjGRID_BOTTOMLEFT": (0, h - bh, bw, h),
            "mjGRID_LEFT": (0, (h - bh) / 2, bw, (h + bh) / 2),
            "mjGRID_BOTTOM": ((w - bw) / 2, h - bh, (w + bw) / 2, h)}[spot]


def robot_pixels(scene, positions, w, h):
    px = h / (2 * scene.arena_half_size_m)
    world = scene.world_positions(positions)
    cx, cy = scene.arena_center_m
    return np.column_stack([w / 2 + (world[:, 0] - cx) * px, h / 2 - (world[:, 1] - cy) * px])


@pytest.mark.parametrize("t_s", [0.0, 6.0])
def test_help_is_hidden_until_h_and_then_clear_of_the_robots(coverage_setup, t_s):
    from robots_nash.app.watch_view import box_size_px

    run = live_run(coverage_setup)
    run.view_size = (853, 682)
    run.advance(t_s, budget_s=10.0)
    assert run.texts()[1] is None and run.help_spot is None  # off at the start
    assert "H help" in run.texts()[0][1]  # ... and the HUD says how to get it
    run.on_key(72)  # H
    run.apply_actions()
    (_, keys) = run.texts()
    assert keys is not None and "H" in keys[0] and "save a PNG screenshot" in keys[1]
    x0, y0, x1, y1 = spot_rect(run.help_spot, box_size_px(*keys), 853, 682)
    c, r = robot_pixels(run.scene, run.sim.positions, 853, 682).T
    assert not np.any((c > x0) & (c < x1) & (r > y0) & (r < y1)), (run.help_spot, c, r)
    run.on_key(72)
    run.apply_actions()
    assert run.texts()[1] is None


def test_p_screenshots_are_numbered_never_overwrite_and_show_the_robots(coverage_setup, tmp_path):
    """Off-screen, as the viewer loop does on P: each PNG is a new file (an existing watch-0001.png,
    not ours, is kept as it was), the window's size, and each robot is where it projects, in its
    colour; H's box shows in the picture too."""
    mujoco = gl_or_skip()
    import imageio.v3 as iio

    from robots_nash.app.watch_shot import Screenshots
    from robots_nash.physics.scene import build_scene
    from robots_nash.render.frames import fixed_camera
    from robots_nash.render.overlay import top_light_gain

    (tmp_path / "watch-0001.png").write_bytes(b"someone else's file")
    run = live_run(coverage_setup)
    run.view_size = (853, 682)
    run.advance(3.0, budget_s=10.0)
    run.draw(mujoco.MjvScene(run.plant.model, maxgeom=2000))
    shots = Screenshots(tmp_path)
    view = (fixed_camera(mujoco, run.scene.camera_ids["top"]), mujoco.MjvOption(), None)
    try:
        first = shots.take(mujoco, run, view, run.view_size)
        run.on_key(72)
        run.apply_actions()
        second = shots.take(mujoco, run, view, run.view_size)
        big = shots.render(mujoco, run, view, (3840, 2160))
    finally:
        shots.close()
    assert (first.name, second.name) == ("watch-0002.png", "watch-0003.png")
    assert (tmp_path / "watch-0001.png").read_bytes() == b"someone else's file"
    a, b = iio.imread(first)[..., :3].astype(int), iio.imread(second)[..., :3].astype(int)
    assert a.shape == b.shape == (682, 853, 3) and big.shape == (1080, 1920, 3)
    assert len(np.unique(a.reshape(-1, 3), axis=0)) > 50  # a picture, not a blank frame
    gain = top_light_gain(build_scene(8, 2).model)
    colors = np.clip(gain * np.asarray(run.scene.colors)[:, :3], 0, 1) * 255
    for i, (c, r) in enumerate(robot_pixels(run.scene, run.sim.positions, 853, 682).round().astype(int)):
        patch = a[r - 1:r + 2, c - 1:c + 2].reshape(-1, 3)
        assert np.abs(patch - colors[i]).max(axis=1).min() <= 12, (i, patch.tolist(), colors[i].tolist())
    from robots_nash.app.watch_view import box_size_px

    x0, y0, x1, y1 = (int(v) for v in spot_rect(run.help_spot, box_size_px(*run.help_columns()), 853, 682))
    inside = np.abs(a[y0 + 10:y1 - 10, x0 + 10:x1 - 10] - b[y0 + 10:y1 - 10, x0 + 10:x1 - 10]).mean()
    outside = np.abs(a[: y0 - 10] - b[: y0 - 10]).mean()
    assert inside > 20 and outside < 2, (inside, outside)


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
    res = watch_cli(["--out", str(COVERAGE)], dict(os.environ))  # a file where the screenshots' directory goes
    assert res.returncode == 2 and "--out: expected a directory for the screenshots" in res.stderr
    assert "(a file)" in res.stderr and "Traceback" not in res.stderr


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


#: Presses keys in the X server as a person would (XTest, the extension xdotool uses; libXtst is
#: what Xvfb's clients link): the pointer moves into the viewer window (which then has the focus:
#: no window manager, focus follows the pointer), then each key named on the command line goes
#: down and up.
XKEYS = textwrap.dedent("""\
    import ctypes, sys
    x11, xtst = ctypes.CDLL("libX11.so.6"), ctypes.CDLL("libXtst.so.6")
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XStringToKeysym.restype = ctypes.c_ulong
    x11.XKeysymToKeycode.argtypes = [ctypes.c_void_p, ctypes.c_ulong]
    xtst.XTestFakeMotionEvent.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_ulong]
    xtst.XTestFakeKeyEvent.argtypes = [ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_ulong]
    x11.XFlush.argtypes = x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    d = x11.XOpenDisplay(None)
    xtst.XTestFakeMotionEvent(d, -1, 300, 200, 0)
    for name in sys.argv[1:]:
        code = x11.XKeysymToKeycode(d, x11.XStringToKeysym(name.encode()))
        xtst.XTestFakeKeyEvent(d, code, 1, 0)
        xtst.XTestFakeKeyEvent(d, code, 0, 0)
    x11.XFlush(d)
    x11.XCloseDisplay(d)
""")
HAVE_XTEST = HAVE_X and any(Path(d, "libXtst.so.6").exists() for d in ("/usr/lib/x86_64-linux-gnu", "/usr/lib64",
                                                                       "/usr/lib", "/usr/lib/aarch64-linux-gnu"))
needs_keys = pytest.mark.skipif(not HAVE_XTEST, reason="no xvfb-run, ImageMagick import or libXtst.so.6 (XTest): "
                                                       "`apt-get install xvfb xauth imagemagick libxtst6`")

KEY_SESSION = textwrap.dedent("""\
    set -u
    export MUJOCO_GL=glfw LIBGL_ALWAYS_SOFTWARE=1
    key() { "$PY" -c "$XKEYS" "$@"; }
    "$PY" -m robots_nash watch "$SCENARIO" --for 18 --speed 0.5 --out "$OUT/shots" --trace "$OUT/trace.json" \\
        > "$OUT/stdout.txt" 2> "$OUT/stderr.txt" &
    pid=$!
    for k in $(seq 1 240); do  # until the window shows (the root is black before)
        sleep 0.5
        import -window root "$OUT/probe.png" 2>/dev/null || continue
        "$PY" -c "import sys; from PIL import Image; im = Image.open('$OUT/probe.png').convert('L')
    sys.exit(im.getextrema()[1] == 0)" && break
    done
    sleep 2
    import -window root "$OUT/a.png"
    key h; sleep 3; import -window root "$OUT/b.png"
    key p; sleep 2; key p; sleep 2
    key h; sleep 3; import -window root "$OUT/c.png"
    wait $pid
    echo "exit=$?"
""")


@pytest.fixture(scope="module")
def key_session(tmp_path_factory):
    """A `watch` session under Xvfb in which H, P, P, H are pressed (XTest), with a root-window
    screenshot before H, after it and after the second H; the screenshot directory already holds a
    watch-0001.png that is not ours."""
    out = tmp_path_factory.mktemp("watch_keys")
    (out / "shots").mkdir()
    (out / "shots" / "watch-0001.png").write_bytes(b"not ours")
    env = dict(os.environ, PY=sys.executable, SCENARIO=str(COVERAGE), OUT=str(out), XKEYS=XKEYS)
    env.pop("WAYLAND_DISPLAY", None)
    res = subprocess.run(["xvfb-run", "-a", "-s", XVFB_ARGS, "bash", "-c", KEY_SESSION], capture_output=True,
                         text=True, env=env, cwd=ROOT, timeout=600)
    return res, out


@needs_keys
def test_watch_keys_h_and_p_in_the_window(key_session):
    import imageio.v3 as iio

    res, out = key_session
    assert res.returncode == 0 and "exit=0" in res.stdout, res.stdout + res.stderr + (out / "stderr.txt").read_text()
    assert "Traceback" not in (out / "stderr.txt").read_text()
    trace = json.loads((out / "trace.json").read_text())
    W, H = trace["viewport"]
    spots = [f["help"] for f in trace["frames_log"]]
    shown = sorted({s for s in spots if s})
    assert spots[0] is None and spots[-1] is None and len(shown) == 1  # hidden, shown once, hidden again
    # P, P: two new files, the one in the way kept; each the window's size and a real picture
    stdout = (out / "stdout.txt").read_text()
    assert "saved screenshot: " + str(out / "shots" / "watch-0002.png") in stdout
    assert "saved screenshot: " + str(out / "shots" / "watch-0003.png") in stdout
    assert (out / "shots" / "watch-0001.png").read_bytes() == b"not ours"
    assert sorted(p.name for p in (out / "shots").iterdir()) == ["watch-0001.png", "watch-0002.png", "watch-0003.png"]
    for name in ("watch-0002.png", "watch-0003.png"):
        img = iio.imread(out / "shots" / name)[..., :3]
        assert img.shape == (H, W, 3) and len(np.unique(img.reshape(-1, 3), axis=0)) > 50
    # H: the help area changes when the box comes and goes (the window sits at the root's top left)
    a, b, c = (iio.imread(out / f"{k}.png")[:H, :W, :3].astype(int) for k in "abc")
    from robots_nash.app.watch import LiveRun
    from robots_nash.app.watch_view import box_size_px

    x0, y0, x1, y1 = (int(v) for v in spot_rect(shown[0], box_size_px(*LiveRun.help_columns()), W, H))
    region = (slice(y0 + 10, y1 - 10), slice(x0 + 10, x1 - 10))
    came, went = np.abs(b[region] - a[region]).mean(), np.abs(c[region] - b[region]).mean()
    assert came > 15 and went > 15, (came, went)
    # the P picture matches the window: the same robots at the same places (within a few pixels)
    shot = iio.imread(out / "shots" / "watch-0003.png")[..., :3].astype(int)
    assert np.abs(shot[:40, :40] - c[:40, :40]).mean() < 40  # the HUD's corner


@pytest.mark.slow
def test_cli_help_lists_the_keys():
    res = subprocess.run([sys.executable, "-m", "robots_nash", "watch", "--help"], capture_output=True, text=True,
                         cwd=ROOT, timeout=HANG_S)
    assert res.returncode == 0
    for key in ("space", "+ / -", "R ", "K ", "C ", "Ctrl+right drag", "--kick-at", "--for", "--speed"):
        assert key in res.stdout

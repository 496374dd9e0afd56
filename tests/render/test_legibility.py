"""What a reader can read off the video: the palette against the floor, the legend's key, the flash's
length, the metre scale bar and the powers of ten on the error axis.

Colours are measured as MuJoCo renders them (top camera, the scene's own lights) and compared with the
floor's rendered pixels by the WCAG 2.1 contrast ratio and the CIE 1976 colour difference, both
computed here from their definitions (sRGB, D65). Lengths are checked against the camera's ``fovy``
and the frame size. Rendering tests are skipped only when gl_status() says there is no OpenGL context.
"""
from robots_nash.render.glbackend import choose_backend, gl_status

choose_backend()  # before anything imports mujoco

import math  # noqa: E402

import imageio.v3 as iio  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from robots_nash import graphs  # noqa: E402
from robots_nash.errors import ParameterError  # noqa: E402
from robots_nash.model.communication import DynamicEvent  # noqa: E402
from robots_nash.model.games import CoverageGame  # noqa: E402
from robots_nash.model.nash import solve_nash  # noqa: E402
from robots_nash.physics.scene import GHOST_ALPHA, TARGET_ALPHA, build_scene, palette  # noqa: E402
from robots_nash.sim.record import EventLog, RunRecord  # noqa: E402
from robots_nash.sim.simulation import simulate  # noqa: E402

GL_OK, GL_REASON = gl_status()
needs_gl = pytest.mark.skipif(not GL_OK, reason=f"no OpenGL context: {GL_REASON}")
ROBOT_R, HALF = 0.08, 2.6  # the default demo's robot radius and arena
MIN_CONTRAST = 3.0  # WCAG 2.1 SC 1.4.11: graphical objects against their background
MIN_DELTA_E = 40.0  # CIE76: well beyond "clearly different" (about 10)


def still_record(pos: np.ndarray, T: float = 1.0, event_times=(), ne=None) -> RunRecord:
    """Robots standing at ``pos`` (N, 2) for ``T`` s; robot 0 broadcasts at ``event_times``."""
    N = len(pos)
    t = np.linspace(0.0, T, int(round(T / 0.01)) + 1)
    x = np.broadcast_to(pos, (t.size, N, 2)).copy()
    ev = np.asarray(event_times, float)
    events = EventLog(N, np.zeros(ev.size, int), ev, 0.01, n_steps=t.size - 1)
    return RunRecord(times_s=t, positions=x, velocities=np.zeros_like(x), errors=np.linspace(1.0, 0.5, t.size),
                     estimates=np.zeros((1, N, N, 2)), estimate_times_s=np.zeros(1),
                     final_estimates=np.zeros((N, N, 2)), events=events, nash_equilibrium=ne, dt_s=0.01)


# ---- colour science, from the definitions ---------------------------------------------------------
def linear(rgb) -> np.ndarray:
    """sRGB in [0, 1] -> linear light (IEC 61966-2-1)."""
    c = np.asarray(rgb, float)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def luminance(rgb) -> np.ndarray:
    return linear(rgb) @ np.array([0.2126, 0.7152, 0.0722])


def contrast_ratio(a, b) -> np.ndarray:
    """WCAG 2.1 contrast ratio (1 to 21) of sRGB colours ``a`` and ``b`` (..., 3) in [0, 1]."""
    la, lb = luminance(a), luminance(b)
    return (np.maximum(la, lb) + 0.05) / (np.minimum(la, lb) + 0.05)


def lab(rgb) -> np.ndarray:
    """sRGB in [0, 1] -> CIELAB (D65)."""
    m = np.array([[0.4124564, 0.3575761, 0.1804375], [0.2126729, 0.7151522, 0.0721750],
                  [0.0193339, 0.1191920, 0.9503041]])
    xyz = linear(rgb) @ m.T / np.array([0.95047, 1.0, 1.08883])
    d = 6 / 29
    f = np.where(xyz > d**3, np.cbrt(xyz), xyz / (3 * d * d) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], axis=-1)


def delta_e(a, b) -> np.ndarray:
    return np.linalg.norm(lab(a) - lab(b), axis=-1)


def test_colour_science_matches_known_values():
    white, black = np.ones(3), np.zeros(3)
    assert contrast_ratio(white, black) == pytest.approx(21.0)
    assert contrast_ratio([0.4627] * 3, white) == pytest.approx(4.54, abs=0.02)  # #767676, WCAG's 4.5:1 grey
    np.testing.assert_allclose(lab(white), [100, 0, 0], atol=1e-3)
    np.testing.assert_allclose(lab([1.0, 0, 0]), [53.24, 80.09, 67.20], atol=0.05)


# ---- the palette as rendered ----------------------------------------------------------------------
def rendered_robots(colors: np.ndarray, size: int = 720) -> tuple[np.ndarray, np.ndarray]:
    """Mean rendered colour (N, 3) in [0, 1] inside 0.8 radii of each robot (robots of ``colors`` on a
    grid, the demo's radius and arena, top camera), and the floor's rendered colour (the frame's median:
    most pixels are floor)."""
    import mujoco

    N = len(colors)
    scene = build_scene(N, 2, colors=colors, robot_radius_m=ROBOT_R, arena_half_size_m=HALF)
    model, data = scene.model, mujoco.MjData(scene.model)
    side = math.ceil(math.sqrt(N))
    step = 4.0 / side
    xy = np.array([(-2 + step * (i % side + 0.5), -2 + step * (i // side + 0.5)) for i in range(N)])
    data.qpos[scene.qpos_adr.ravel()] = xy.ravel()
    mujoco.mj_forward(model, data)
    with mujoco.Renderer(model, size, size) as renderer:
        renderer.update_scene(data, camera="top")
        img = renderer.render().astype(float) / 255
    px = size / (2 * HALF)  # orthographic: fovy = 2 HALF metres span the view's height
    col, row = size / 2 + xy[:, 0] * px, size / 2 - xy[:, 1] * px
    rad = 0.8 * ROBOT_R * px
    k = int(math.ceil(rad)) + 1
    dr, dc = np.mgrid[-k:k + 1, -k:k + 1]
    means = []
    for r, c in zip(row, col):  # the pixels within rad of the centre, in a small window round it
        r0, c0 = int(round(r)), int(round(c))
        inside = np.hypot(dr + r0 - r, dc + c0 - c) <= rad
        means.append(img[r0 - k:r0 + k + 1, c0 - k:c0 + k + 1][inside].mean(axis=0))
    return np.array(means), np.median(img.reshape(-1, 3), axis=0)


@needs_gl
def test_every_colour_of_the_first_ten_contrasts_with_the_floor_and_with_each_other():
    robots, floor = rendered_robots(palette(10)[:, :3])
    assert luminance(floor) > 0.7  # the light floor the palette is made for
    cr, de = contrast_ratio(robots, floor), delta_e(robots, floor)
    assert cr.min() >= MIN_CONTRAST, cr.round(2)
    assert de.min() >= MIN_DELTA_E, de.round(1)
    pair = np.linalg.norm(lab(robots)[:, None] - lab(robots)[None], axis=-1) + 1e3 * np.eye(10)
    assert pair.min() >= 25.0, pair.min()  # any two robots differ clearly
    # tab10, the palette before: its grey (robot 8), olive and cyan did not
    old, _ = rendered_robots(np.array([[int(h[k:k + 2], 16) / 255 for k in (0, 2, 4)]
                                       for h in ("7f7f7f", "bcbd22", "17becf")]))
    assert (contrast_ratio(old, floor) < 2.5).all()


@needs_gl
def test_generated_colours_contrast_with_the_floor_up_to_a_thousand_robots():
    """Past ten robots the hues are generated; every one of the thousand (the swarm) is rendered."""
    colors = palette(1000)[:, :3]
    worst = np.inf
    for chunk in np.array_split(colors, 10):
        robots, floor = rendered_robots(chunk)
        worst = min(worst, float(contrast_ratio(robots, floor).min()))
        assert delta_e(robots, floor).min() >= MIN_DELTA_E
    assert worst >= MIN_CONTRAST, worst
    assert len(np.unique(np.round(colors, 6), axis=0)) == 1000  # all distinct, if not all far apart


# ---- the legend's key -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def coverage4():
    targets = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    x0 = np.array([[0.6, 0.0], [0.0, 0.6], [-0.6, 0.0], [0.0, -0.6]])
    game = CoverageGame(targets, beta=0.5, gamma=1.0, kappa=0.2, x0=x0)
    ne = solve_nash(game).x
    rec = simulate(game, graphs.ring(4), k=4, alpha=5, scheme=DynamicEvent(), duration_s=1.0, dt_s=0.01,
                   nash_equilibrium=ne)
    return rec, targets, ne


def compositor(rec, scene):
    import mujoco

    from robots_nash.render.panel import Compositor, frame_layout

    cam = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_CAMERA, "top")
    return Compositor(frame_layout("panel", 1280, 720), rec, rec.times_s[::20], scene, cam, graph=graphs.ring(4))


def test_each_marker_swatch_wears_its_robots_colour(coverage4):
    """The key grid: for every robot a robot, target and NE swatch, painted in that robot's colour (the
    markers as the scene's lights brighten an upward face: headlight ambient + diffuse plus the sun's
    diffuse) with the transparency the view draws the marker with (alpha over the panel's white)."""
    rec, targets, ne = coverage4
    scene = build_scene(4, 2, ne_positions=ne, targets=targets, arena_half_size_m=1.8)
    comp = compositor(rec, scene)
    img = comp.empty.astype(float)
    alpha = {"robot": 1.0, "target": TARGET_ALPHA, "Nash equilibrium x*": GHOST_ALPHA}
    seen = {(label, i) for label, i, _, _ in comp.swatches if i is not None}
    assert seen == {(label, i) for label in alpha for i in range(4)}
    m = scene.model
    gain = float(np.mean(m.vis.headlight.ambient) + np.mean(m.vis.headlight.diffuse)
                 + np.mean(m.light_diffuse, axis=1).sum())
    assert gain == pytest.approx(1.5)  # arena.xml: 0.45 + 0.55 + 0.5
    for label, i, x, y in comp.swatches:
        if i is None:
            continue
        rgb = scene.colors[i, :3] if label == "robot" else np.minimum(gain * scene.colors[i, :3], 1)
        want = 255 * (alpha[label] * rgb + (1 - alpha[label]))
        got = img[int(round(y)), int(round(x))]
        assert np.abs(got - want).max() < 4, (label, i, got, want)
    # the markers that are nobody's: flash and link, drawn round a neutral robot (not robot 1's colour)
    others = [s for s in comp.swatches if s[1] is None]
    assert [s[0] for s in others] == ["broadcast (flash)", "communication link"]
    centre = img[int(round(others[0][3])), int(round(others[0][2]))]
    assert np.ptp(centre) < 6 and np.abs(centre - 255 * scene.colors[0, :3]).max() > 40


def test_many_robots_get_neutral_swatches_for_their_markers():
    from robots_nash.render.legend import KEY_MAX_ROBOTS, NEUTRAL_RGB

    N = KEY_MAX_ROBOTS + 4
    x = np.linspace(-1, 1, N)
    pos = np.stack([x, 0 * x], axis=-1)
    rec = still_record(pos, event_times=[0.5], ne=pos)
    scene = build_scene(N, 2, ne_positions=pos, targets=pos, arena_half_size_m=1.5)
    comp = compositor(rec, scene)
    by_label = {label: (i, x, y) for label, i, x, y in comp.swatches}
    assert by_label["target"][0] is None and by_label["Nash equilibrium x*"][0] is None
    i, x, y = by_label["target"]
    want = 255 * (TARGET_ALPHA * np.asarray(NEUTRAL_RGB) + 1 - TARGET_ALPHA)
    assert np.abs(comp.empty[int(round(y)), int(round(x))] - want).max() < 4


# ---- the error axis -------------------------------------------------------------------------------
def test_log_ticks_read_as_powers_of_ten():
    from matplotlib.mathtext import MathTextParser

    from robots_nash.render.figures import power_label

    cases = {1.0: "$10^{0}$", 0.1: "$10^{-1}$", 1e-3: "$10^{-3}$", 5.0: r"$5{\times}10^{0}$",
             0.2: r"$2{\times}10^{-1}$", 9.9999999e-2: "$10^{-1}$", 1e12: "$10^{12}$"}
    for v, want in cases.items():
        assert power_label(v) == want, v
    assert power_label(0.0) == power_label(float("nan")) == ""
    parser = MathTextParser("path")
    for want in cases.values():
        parser.parse(want)  # valid mathtext


def test_the_panels_error_axis_uses_the_powers_of_ten(coverage4, monkeypatch):
    from robots_nash.render import figures

    rec, targets, ne = coverage4
    scene = build_scene(4, 2, ne_positions=ne, targets=targets, arena_half_size_m=1.8)
    axes = []
    real = figures._style_axes
    monkeypatch.setattr(figures, "_style_axes", lambda sh, ax_e, ax_r, T, tick: (axes.append(ax_e),
                                                                                  real(sh, ax_e, ax_r, T, tick)))
    compositor(rec, scene)
    labels = [t.get_text() for t in axes[0].get_yticklabels() if t.get_text()]
    assert labels and all("10^{" in s and "e" not in s.replace("times", "") for s in labels), labels


# ---- the flash ------------------------------------------------------------------------------------
def plan_flash(flash_s: float, speed: float, fps: float = 30.0) -> np.ndarray:
    """Frames x robots lit by the flash of one broadcast of robot 0 at t = 1 s, as write_video plans it."""
    from robots_nash.render.plan import Plan

    rec = still_record(np.array([[0.5, 0.0], [-0.5, 0.0]]), T=4.0, event_times=[1.0])
    scene = build_scene(2, 2)
    plan = Plan(scene, rec, rec.times_s, rec.positions, None, fps=fps, speed=speed, trail_s=0.0,
                flash_s=flash_s / speed)
    return plan.t, plan.flash


@pytest.mark.parametrize("speed", [0.5, 1.0, 2.0])
def test_the_flash_lasts_flash_s_of_simulated_time(speed):
    for flash_s in (0.2, 0.5):
        t, flash = plan_flash(flash_s, speed)
        lit = t[flash[:, 0] > 0]
        assert lit.min() == pytest.approx(1.0, abs=1e-9) and lit.max() < 1.0 + flash_s + 1e-9
        assert lit.max() >= 1.0 + flash_s - speed / 30 - 1e-9  # the last frame before it ends is lit
        assert not flash[:, 1].any()
    t, flash = plan_flash(0.0, speed)
    assert not flash.any()


def test_a_flash_shorter_than_a_frame_still_shows():
    t, flash = plan_flash(0.001, speed=4.0)  # 0.133 simulated s between frames
    assert (flash[:, 0] > 0).sum() >= 1


def test_output_flash_s_is_checked_and_defaults_to_the_videos():
    from pydantic import ValidationError

    from robots_nash.app.config.schema import OutputConfig
    from robots_nash.render.planning import FLASH_S, VideoOptions

    assert OutputConfig().flash_s == VideoOptions().flash_s == FLASH_S
    for bad in (-0.1, 11.0, "long"):
        with pytest.raises(ValidationError, match="flash_s"):
            OutputConfig(flash_s=bad)


def test_output_flash_s_reaches_the_video_and_the_viewer(tmp_path, monkeypatch):
    from robots_nash.app import cli
    from robots_nash.app.config import load_setup
    from robots_nash.app.outputs import write_run_video
    from robots_nash.render import video

    seen = []

    def spy(record, path, **kwargs):
        seen.append(kwargs["flash_s"])
        raise video.VideoUnavailable("spy")

    monkeypatch.setattr(video, "write_video", spy)
    code = cli.main(["run", "scenarios/coverage.toml", "--out", str(tmp_path / "r"), "--set",
                     "simulation.plant='ideal'", "--set", "simulation.duration_s=0.2", "--set", "output.flash_s=0.35"])
    assert code == 0 and seen == [0.35]
    setup = load_setup("scenarios/coverage.toml", ["simulation.duration_s=0.2", "output.flash_s=0.45"])
    with pytest.raises(video.VideoUnavailable):
        write_run_video(tmp_path / "w", setup, setup.run(plant="ideal"), write_video=spy)
    assert seen[-1] == 0.45


@needs_gl
def test_the_viewer_flashes_for_output_flash_s():
    from robots_nash.app.config import load_setup
    from robots_nash.app.watch import FRAME_HZ, LiveRun, WatchOptions

    setup = load_setup("scenarios/coverage.toml", ["output.flash_s=0.5"])
    run = LiveRun(setup, setup.make_plant("mujoco"), WatchOptions(speed=1.0))
    assert run.trail.flash_sim_s == 0.5
    setup = load_setup("scenarios/coverage.toml", ["output.flash_s=0"])
    run = LiveRun(setup, setup.make_plant("mujoco"), WatchOptions(speed=2.0))
    assert run.trail.flash_sim_s == pytest.approx(1.5 * 2.0 / FRAME_HZ)  # at least 1.5 of its frames


# ---- the scale bar --------------------------------------------------------------------------------
def test_bar_lengths_are_round_and_fit_a_fifth_of_the_view():
    from robots_nash.render.scalebar import bar_label, bar_length_m

    for width_m, want, label in ((5.2, 1.0, "1 m"), (7.0, 1.0, "1 m"), (10.0, 2.0, "2 m"), (4.27, 0.5, "50 cm"),
                                 (26.0, 5.0, "5 m"), (0.012, 0.002, "2 mm"), (120.0, 20.0, "20 m")):
        assert bar_length_m(width_m) == pytest.approx(want), width_m
        assert bar_label(bar_length_m(width_m)) == label


def bar_run(final: np.ndarray, region: tuple[slice, slice]) -> tuple[int, int]:
    """(row, length) of the longest horizontal run of dark pixels in ``region`` of the frame."""
    sub = final[region].astype(float).mean(axis=-1) < 90
    best = (0, 0)
    for r, line in enumerate(sub):
        padded = np.r_[0, line.astype(int), 0]
        d = np.diff(padded)
        starts, ends = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
        if starts.size:
            n = int((ends - starts).max())
            best = max(best, (n, r), key=lambda b: b[0])
    return best[1] + region[0].start, best[0]


@needs_gl
@pytest.mark.parametrize("layout, size, half", [("view", (640, 480), 1.6), ("panel", (1280, 720), 2.6)])
def test_scale_bar_is_as_long_as_the_camera_says(tmp_path, layout, size, half):
    """The bar's dark pixels span ``length / (fovy / view_h)`` pixels: the top camera's ``fovy`` metres
    span the view's height."""
    from robots_nash.render.scalebar import bar_length_m
    from robots_nash.render.video import write_video

    rec = still_record(np.array([[0.3, -0.3], [-0.3, -0.3]]), T=0.2)
    scene = build_scene(2, 2, arena_half_size_m=half)
    W, H = size
    res = write_video(rec, tmp_path / "bar.mp4", scene=scene, fps=10, width=W, height=H, layout=layout, stills=True,
                      trail_s=0.0)
    view_w, view_h = (W, H) if layout == "view" else (H, H)
    fovy = float(scene.model.cam_fovy[scene.camera_ids["top"]])
    assert fovy == pytest.approx(2 * half)
    m_per_px = fovy / view_h
    length_m = bar_length_m(view_w * m_per_px)
    assert res["scale_bar_m"] == length_m
    row, n = bar_run(res["final_frame"], (slice(0, view_h // 4), slice(view_w // 2, view_w)))
    assert abs(n - length_m / m_per_px) <= 1.0, (n, length_m / m_per_px)
    # and in the video itself
    first = iio.imread(tmp_path / "bar.mp4", plugin="FFMPEG", index=0)
    assert abs(bar_run(first, (slice(0, view_h // 4), slice(view_w // 2, view_w)))[1] - n) <= 2


@needs_gl
def test_no_scale_bar_in_a_perspective_view(tmp_path):
    from robots_nash.render.video import write_video

    rec = still_record(np.array([[0.3, -0.3], [-0.3, -0.3]]), T=0.2)
    res = write_video(rec, tmp_path / "p.mp4", scene=build_scene(2, 2), fps=10, width=320, height=240,
                      camera="persp")
    assert res["scale_bar_m"] is None


def test_scale_bar_needs_no_more_than_the_view():
    from robots_nash.render.scalebar import ScaleBar

    bar = ScaleBar(0.01, 64, 20, 0.1)  # a tiny view: the sprite is clipped, never out of bounds
    view = np.full((20, 64, 3), 200, np.uint8)
    bar.paint(view)
    assert (view < 200).any()
    with pytest.raises(ParameterError):
        from robots_nash.render.video import write_video

        write_video(still_record(np.zeros((1, 2))), "x.mp4", flash_s=-1)


def test_the_default_flash_tells_the_robots_apart_on_the_default_demo():
    """scenarios/coverage.toml (40 s, 30 fps at speed 2, a broadcast every 0.24 s per robot): the 0.4 s
    flash of before (0.2 s of video) lit nearly every robot in every frame; the default lights 40 %."""
    from robots_nash.app.config import load_setup
    from robots_nash.render.plan import Plan

    setup = load_setup("scenarios/coverage.toml", ["simulation.plant='ideal'"])
    rec, o = setup.run(), setup.scenario.output
    scene = build_scene(8, 2)

    def lit(flash_sim_s):
        plan = Plan(scene, rec, rec.times_s, rec.positions, None, fps=o.fps, speed=o.speed, trail_s=0.0,
                    flash_s=flash_sim_s / o.speed)
        return plan.flash > 0

    before, now = lit(0.2 * o.speed), lit(o.flash_s)
    assert before.mean() > 0.98 and before.all(axis=1).mean() > 0.95
    assert 0.3 < now.mean() < 0.5 and now.all(axis=1).mean() < 0.05

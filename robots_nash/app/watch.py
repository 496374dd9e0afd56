"""``robots-nash watch``: a scenario live in MuJoCo's own passive viewer, with the video's overlays.

:func:`run_watch` opens :func:`mujoco.viewer.launch_passive` on the scenario's MuJoCo scene and
drives :meth:`Setup.simulation() <robots_nash.app.config.Setup.simulation>` chunk by chunk in
real time x ``speed`` from this (the main) thread; the viewer renders in its own thread.

* Each frame (about ``FRAME_HZ`` per second): the steps that bring simulated time to
  ``speed`` x the wall time run (at most what fits in half a frame; the clock then slips, and
  the trace shows it), under the viewer's lock. Then the overlays of
  :class:`robots_nash.render.overlay.Overlay`, the module the video draws with, go into the
  viewer's ``user_scn`` (trails from a ring buffer of recent positions, flashes from the newest
  broadcasts: :class:`~robots_nash.render.overlay.LiveTrail`; the communication edges current
  now, ``sim.current_edges`` read once per frame, so a changing graph's links appear and
  disappear, a new one highlighted: :class:`~robots_nash.render.overlay.LinkAges`), the HUD into ``set_texts`` and
  two live plots (the error on a log axis, cumulative broadcasts; ticks on round numbers,
  :mod:`robots_nash.app.watch_view`) into ``set_figures``, each robot's number as a label geom,
  and ``sync()`` hands it all to the viewer, which also writes the mouse perturbation (Ctrl+drag)
  into the plant's ``data.xfrc_applied``; the next ``mj_step`` applies it.
* Keys (:data:`KEYS`): space pause, ``+`` / ``-`` speed, R restart, K kick, C cycle the scheme,
  H the key help (hidden at the start; shown where it covers the fewest robots), P a PNG
  screenshot (:mod:`robots_nash.app.watch_shot`). The viewer's own bindings for these keys
  (space: its run flag; R, K, C, H, P: reflection, skybox, contact-point, convex-hull and
  contact-split toggles) still act, and change nothing visible in this scene.
* ``simulation.plant = "ideal"``: the scenario runs on the MuJoCo plant instead (with RK4 and
  no realism knob it reproduces the ideal plant to rounding error) so that dragging acts on
  physics; a note on stderr says so.
* The run stops at ``simulation.duration_s`` (the window stays open; R restarts).

Nothing here runs without a display: :func:`display_problem` says what is missing, and the CLI
exits 2 with that line.
"""
from __future__ import annotations

import collections
import math
import os
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..model.registry import PLANTS, SCHEMES
from ..render.overlay import LINK_NEW_S, TEXT_LABELS, LinkAges, LiveTrail, Overlay
from .display import NoDisplay, display_problem
from .trace import TRACE_FORMAT, TRACE_MARKER, TRACE_READ_MAX_BYTES, trace_problem
from .trace import write_trace as _write_trace
from .watch_shot import Screenshots, viewer_view
from .watch_view import add_robot_labels, box_size_px, help_spot, mj_figures, top_pixels

__all__ = ["FRAME_HZ", "KEYS", "LiveRun", "NoDisplay", "SCHEME_CYCLE", "SPEED_RANGE",
           "TRACE_FORMAT", "TRACE_MARKER", "TRACE_READ_MAX_BYTES", "TRAIL_S", "WatchOptions", "display_problem",
           "key_help", "run_watch", "trace_problem"]

FRAME_HZ = 60.0  # frames per second the loop aims at
TRAIL_S = 3.0  # trail length, seconds of wall time at the start speed
SPEED_RANGE = (1 / 16, 64.0)
#: The schemes the C key cycles through, as at import: the registered ones with ``cycle=True``, in
#: registration order (:meth:`LiveRun.cycle_scheme` reads the registry when the key is pressed).
SCHEME_CYCLE = SCHEMES.where("cycle")
#: GLFW key codes: space, '=' / '+' (and keypad +), '-' (and keypad -), R, K, C, H, P.
_KEY_ACTIONS = {32: "pause", 61: "faster", 43: "faster", 334: "faster", 45: "slower", 333: "slower",
                82: "restart", 75: "kick", 67: "scheme", 72: "help", 80: "shot"}


def key_help(compact: bool = False) -> tuple[tuple[str, str], ...]:
    """The keys and what they do, ``(key, action)`` pairs; C names the registered cycle of schemes
    (``compact``, the window's box: "next scheme", the HUD names the current one)."""
    cycle = "next scheme" if compact else "scheme: " + " > ".join(SCHEMES.where("cycle"))
    return (("space", "pause / resume"), ("+ / -", "speed x2 / x1/2"), ("R", "restart from x(0)"),
            ("K", "kick a robot"), ("C", cycle), ("H", "show / hide this help"), ("P", "save a PNG screenshot"),
            ("Ctrl+right drag", "push the robot double-clicked"))


#: :func:`key_help` as at import.
KEYS = key_help()

@dataclass
class WatchOptions:
    """``robots-nash watch`` options.

    Attributes
    ----------
    speed : float
        Simulated seconds per wall second (``SPEED_RANGE``).
    for_s : float or None
        Close the window after this many wall seconds (None: when the user closes it).
    kick_at : tuple of float
        Simulated times (s) of scripted kicks (as the K key).
    kick_agent : int or None
        The robot a kick displaces (None: a random one each time, seeded by ``simulation.seed``).
    kick_size : float or None
        Kick distance in strategy units (None: a quarter of the visible half-height).
    trace : Path or None
        Write a JSON trace there at the end (per frame: wall and simulated time, error, broadcasts,
        scheme, speed; plus the viewport and the last robot positions).
    ui : bool
        Show the viewer's own side panels.
    shots : Path or None
        Directory of the P key's screenshots (None: the current directory).
    """

    speed: float = 1.0
    for_s: float | None = None
    kick_at: tuple[float, ...] = ()
    kick_agent: int | None = None
    kick_size: float | None = None
    trace: Path | None = None
    ui: bool = False
    shots: Path | None = None


# ---- the live run (no window needed: tested headless) ----------------------------------------
@dataclass
class _Figure:
    """One live plot: a ring of the last points of a line (``power``: y is a base-10 exponent)."""

    title: str
    power: bool
    points: collections.deque = field(default_factory=lambda: collections.deque(maxlen=1000))


class LiveRun:
    """The scenario's :class:`~robots_nash.sim.simulation.Simulation` on the MuJoCo plant, driven
    in real time x ``speed``, with everything the viewer shows.

    Parameters
    ----------
    setup : Setup
    plant : MuJoCoPlant
        The plant whose model and data the viewer shows.
    options : WatchOptions
    """

    def __init__(self, setup, plant, options: WatchOptions):
        self.setup, self.plant, self.options = setup, plant, options
        self.scene = scene = plant.scene
        self.sim = setup.simulation(plant=plant)
        self.speed = float(np.clip(options.speed, *SPEED_RANGE))
        self.scheme_name = setup.scenario.communication.scheme
        self.paused, self.message = False, ""
        self.help_spot: str | None = None  # where the key help shows (an mjtGridPos name), None: hidden
        self.view_size = (640, 480)  # the window's viewport (w, h), pixels: the viewer loop keeps it current
        self.shots_wanted = 0  # P presses not yet served (the viewer loop takes the screenshots)
        self.last_frame = None
        self.rng = np.random.default_rng(setup.scenario.simulation.seed)
        self.kick_size = (float(options.kick_size) if options.kick_size is not None
                          else 0.25 * scene.arena_half_size_m / scene.scale)
        self.trail = LiveTrail(scene.n_agents, trail_sim_s=TRAIL_S * self.speed, flash_sim_s=self._flash_sim_s())
        # a changing graph: its links are dated for the highlight, and the overlay grows when a frame has more
        self.links = (LinkAges(scene.n_agents, new_sim_s=LINK_NEW_S * self.speed)
                      if self.sim.topology is not None else None)
        self.overlay = self._make_overlay(2 * len(self.sim.current_edges) if self.links is not None else 0)
        self.figures = (_Figure("error max|x_i - x_i*|", True), _Figure("broadcasts", False))
        self.trace: list[dict] = []
        self._actions: collections.deque = collections.deque()
        self.kicks: list[dict] = []
        self.restart()

    def _flash_sim_s(self) -> float:
        """``output.flash_s`` (simulated s), at least 1.5 of the viewer's frames at the current speed."""
        return max(float(self.setup.scenario.output.flash_s), 1.5 * self.speed / FRAME_HZ)

    def _make_overlay(self, edge_slots: int) -> Overlay:
        """The overlay of the fixed graph's edges (t = 0 graph), with at least ``edge_slots`` edge slots."""
        scene, log = self.scene, self.sim.options.safety  # safety discs of radius D / 2 (m) when the filter is on
        return Overlay(scene, self.sim.graph.edges, trail_points=self.trail.M, trail_sim_s=TRAIL_S * self.speed,
                       line_m=2.0 * scene.arena_half_size_m / 480,  # as the video at 640 x 480
                       safety_radius_m=0.0 if log is None else log.min_distance * scene.scale / 2,
                       edge_slots=edge_slots)

    # -- keys (called from the viewer's thread: only queued here)
    def on_key(self, key: int) -> None:
        """The viewer's key callback: queue the action of GLFW key code ``key`` (if any)."""
        action = _KEY_ACTIONS.get(int(key))
        if action is not None:
            self._actions.append(action)

    def apply_actions(self) -> None:
        """Carry out the queued key actions (main thread)."""
        handlers = {"pause": self._toggle_pause, "faster": lambda: self._scale_speed(2.0),
                    "slower": lambda: self._scale_speed(0.5), "restart": self.restart, "kick": self.kick,
                    "scheme": self.cycle_scheme, "help": self.toggle_help, "shot": self._want_shot}
        while self._actions:
            handlers[self._actions.popleft()]()

    def _toggle_pause(self) -> None:
        self.paused = not self.paused

    def _scale_speed(self, factor: float) -> None:
        """Speed x ``factor`` within ``SPEED_RANGE``; flashes and link highlights keep their wall length."""
        self.speed = float(np.clip(self.speed * factor, *SPEED_RANGE))
        self.trail.flash_sim_s = self._flash_sim_s()
        if self.links is not None:
            self.links.new_sim_s = LINK_NEW_S * self.speed

    def _want_shot(self) -> None:
        self.shots_wanted += 1

    # -- actions
    def restart(self) -> None:
        """Back to x(0) at t = 0 (scheme and speed as they are now)."""
        self.sim.reset()
        self.clock = 0.0
        self.trail.reset(0.0, self.world(), self.sim.broadcasts)
        if self.links is not None:
            self.links.reset(self.sim.current_edges)
        for f in self.figures:
            f.points.clear()
        self.pending_kicks = sorted(float(t) for t in self.options.kick_at)
        self.message = ""

    def kick(self) -> dict:
        """Displace a robot by ``kick_size`` in a random direction now; returns what was done."""
        N, n = self.sim.n_agents, self.sim.dim
        i = int(self.options.kick_agent) if self.options.kick_agent is not None else int(self.rng.integers(N))
        if n == 1:
            d = np.array([self.kick_size * (1 if self.rng.random() < 0.5 else -1)])
        else:
            ang = self.rng.uniform(0, 2 * np.pi)
            d = self.kick_size * np.array([np.cos(ang), np.sin(ang)] + [0.0] * (n - 2))
        self.sim.push(i, d)
        event = {"t": self.sim.time_s, "agent": i, "displacement": d.tolist(), "error_after": self.sim.error}
        self.kicks.append(event)
        self.message = f"kicked robot {i} by {self.kick_size:.3g}"
        return event

    def cycle_scheme(self) -> str:
        """Switch to the next scheme of ``SCHEME_CYCLE`` from the current state; returns its name.

        A scheme whose parameters ``[communication]`` leaves unset (no ``period_s``) is skipped."""
        com = self.setup.scenario.communication
        names = [name for name in SCHEMES.where("cycle")
                 if all(getattr(com, p, None) is not None for p in SCHEMES[name].fact("params", ()))]
        k = names.index(self.scheme_name) + 1 if self.scheme_name in names else 0
        self.scheme_name = names[k % len(names)]
        self.sim.set_scheme(self.setup.make_scheme(self.scheme_name))
        self.message = f"scheme: {self.scheme_name} from t = {self.sim.time_s:.2f} s"
        return self.scheme_name

    def toggle_help(self) -> str | None:
        """Show the key help where its box covers the fewest robots now, then targets and NE ghosts
        (:func:`help_spot`, in the fixed ``top`` camera's pixels of ``view_size``), or hide it;
        returns the spot or None."""
        if self.help_spot is not None:
            self.help_spot = None
            return None
        w, h = self.view_size
        scene = self.scene
        def pixels(world):
            return top_pixels(world, scene.arena_center_m, scene.arena_half_size_m, w, h)

        marks = np.concatenate([scene.ne_geom_ids, scene.target_geom_ids]).astype(int)
        keys, actions = self.help_columns()
        self.help_spot = help_spot(pixels(self.world()), box_size_px(keys, actions), w, h,
                                   margin=scene.robot_radius_m * h / (2 * scene.arena_half_size_m),
                                   markers=pixels(self.plant.data.geom_xpos[marks]))
        return self.help_spot

    @staticmethod
    def help_columns() -> tuple[str, str]:
        """The key help's two columns (keys, what they do)."""
        shown = key_help(compact=True)
        return "\n".join(k for k, _ in shown), "\n".join(v for _, v in shown)

    # -- time
    def advance(self, wall_dt: float, budget_s: float) -> int:
        """Let ``wall_dt`` seconds of wall time pass: the steps that bring simulated time to the
        clock (``speed`` x wall time), at most what fits in ``budget_s`` (then the clock waits).
        Scripted kicks fire at their step. Returns the steps taken."""
        sim = self.sim
        if self.paused or sim.finished:
            return 0
        self.clock += wall_dt * self.speed
        want = int(math.floor((self.clock - sim.time_s) / sim.dt_s + 1e-9))
        taken, t0 = 0, time.perf_counter()
        while want > taken and not sim.finished:
            chunk = want - taken
            if self.pending_kicks:
                to_kick = int(math.ceil(self.pending_kicks[0] / sim.dt_s - 1e-9)) - sim.step_index
                if to_kick <= 0:
                    self.pending_kicks.pop(0)
                    self.kick()
                    continue
                chunk = min(chunk, to_kick)
            chunk = min(chunk, 200)
            sim.step(chunk)
            taken += chunk
            if time.perf_counter() - t0 > budget_s:
                break
        if sim.time_s < self.clock - sim.dt_s:  # could not keep up: the clock waits for the simulation
            self.clock = sim.time_s
        self.trail.observe(sim.time_s, self.world(), sim.broadcasts)
        return taken

    def world(self) -> np.ndarray:
        """Robot centres (N, 3), metres."""
        return self.scene.world_positions(self.sim.positions)

    # -- what the viewer shows
    def frame(self):
        """This moment's :class:`~robots_nash.render.overlay.OverlayFrame` (a changing graph: with
        the edges current now, ``sim.current_edges`` read once, and how new each link is)."""
        frame = self.trail.frame(self.sim.time_s, self.world(), glow=bool(self.sim.scheme.every_step))
        if self.links is not None:
            edges = self.sim.current_edges
            frame = frame._replace(edges=edges, edge_new=self.links.observe(self.sim.time_s, edges))
        if self.overlay.safety_r > 0:  # a disc lights up while the filter changes its robot's control
            frame = frame._replace(safety=(np.abs(self.sim.control - self.sim.nominal_control).max(axis=1) > 0)
                                   .astype(float))
        return frame._replace(flash=frame.flash * 0) if self.sim.finished else frame  # no flash frozen at the end

    def draw(self, scn) -> int:
        """Replace the geoms of ``scn`` (the viewer's ``user_scn``) by this moment's overlays and
        robot numbers (:meth:`add_geoms`); returns the overlay geoms drawn (numbers not counted)."""
        scn.ngeom = 0
        self.last_frame = self.frame()
        return self.add_geoms(scn)

    def add_geoms(self, scn) -> int:
        """Append the overlays of the moment last drawn (:meth:`draw`; now, if none yet) and one
        label geom per robot, its number, to ``scn``; returns the overlay geoms appended."""
        import mujoco

        frame = self.last_frame if self.last_frame is not None else self.frame()
        if frame.edges is not None and len(frame.edges) > self.overlay.edge_slots:  # more links than ever before
            self.overlay = self._make_overlay(max(2 * self.overlay.edge_slots, len(frame.edges)))
        n = self.overlay.draw(scn, frame)
        add_robot_labels(mujoco, scn, frame.robots, self.scene.robot_radius_m)
        return n

    def geom_budget(self) -> int:
        """Geoms a scene needs for the robot scene, the overlays and the robot numbers."""
        return int(self.plant.model.ngeom + self.overlay.capacity + self.scene.n_agents)

    def text_boxes(self, mujoco) -> list[tuple[int, int, str, str]]:
        """``(font, grid position, left, right)`` of the HUD (top left) and, if shown, the key help:
        what ``set_texts`` gets and the screenshot draws."""
        (hud_l, hud_v), keys = self.texts()
        normal = int(mujoco.mjtFont.mjFONT_NORMAL)
        boxes = [(normal, int(mujoco.mjtGridPos.mjGRID_TOPLEFT), hud_l, hud_v)]
        if keys is not None:
            boxes.append((normal, int(getattr(mujoco.mjtGridPos, self.help_spot)), *keys))
        return boxes

    def texts(self, keys: bool | None = None) -> tuple[tuple[str, str], tuple[str, str] | None]:
        """(HUD labels, values) and (key names, what they do), the latter None unless ``keys``
        (None: while the help is shown, :meth:`toggle_help`)."""
        sim = self.sim
        err = sim.error
        state = ("finished (R restarts)" if sim.finished and not sim.diverged else "diverged (R restarts)"
                 if sim.diverged else "paused" if self.paused else "")
        values = (f"{sim.time_s:.2f} s\n{err:.2e}\n{int(sim.broadcasts.sum())}\n{self.scheme_name}\n"
                  f"{self.speed:g}x {state}")
        labels = TEXT_LABELS + "\nscheme\nspeed\nkeys"
        values += "\nH help, P screenshot"
        if self.message:
            labels, values = labels + "\n ", values + "\n" + self.message
        if not (self.help_spot is not None if keys is None else keys):
            return (labels, values), None
        return (labels, values), self.help_columns()

    def sample_figures(self) -> None:
        """Add this moment to the live plots."""
        t, err = self.sim.time_s, self.sim.error
        if np.isfinite(err) and err > 0:
            self.figures[0].points.append((t, math.log10(err)))
        self.figures[1].points.append((t, float(self.sim.broadcasts.sum())))

    def figure_data(self) -> list[tuple[str, np.ndarray, bool]]:
        """(title, points (P, 2), y is an exponent) of each live plot, copied."""
        return [(f.title, np.array(f.points, dtype=float).reshape(-1, 2), f.power) for f in self.figures]

    def record(self, wall_s: float, steps: int, geoms: int = 0) -> None:
        """One trace entry (see :class:`WatchOptions` ``trace``); ``geoms``: overlay geoms drawn."""
        self.trace.append({"wall_s": round(wall_s, 4), "t": self.sim.time_s, "error": self.sim.error,
                           "broadcasts": int(self.sim.broadcasts.sum()), "scheme": self.scheme_name,
                           "speed": self.speed, "paused": self.paused, "steps": steps, "geoms": geoms,
                           "help": self.help_spot})


# ---- the window --------------------------------------------------------------------------------
class _Hud(threading.Thread):
    """Hands the HUD text and the live plots to the viewer from a thread of its own.

    ``set_texts`` / ``set_figures`` wait until the viewer's render thread has taken them (one
    rendered frame, ~0.1-0.3 s in software GL here), so the stepping loop never calls them; it
    only posts the newest content. ``rounds`` counts the HUD updates (``set_texts``, and
    ``set_figures`` when new plot data came), ``waits`` the calls: each call waits for the
    render loop to take it, so the viewer's frames per second lie between ``rounds / time``
    (both calls served by one frame) and ``waits / time`` (one frame each).
    """

    def __init__(self, handle, mujoco):
        super().__init__(name="robots_nash-watch-hud", daemon=True)
        self.handle, self.mj = handle, mujoco
        self.texts = None
        self.figures = None
        self.waits = self.rounds = 0
        self.first = threading.Event()
        self.stop = threading.Event()

    def post(self, texts, figures=None) -> None:
        """The newest text boxes (:meth:`LiveRun.text_boxes`) and, if not None, plot data."""
        self.texts = texts
        if figures is not None:
            self.figures = figures

    def run(self) -> None:
        mj, h = self.mj, self.handle
        while not self.stop.is_set() and h.is_running():
            boxes, figures = self.texts, self.figures
            if boxes is None:
                time.sleep(0.005)
                continue
            h.set_texts(boxes)
            self.waits += 1
            self.first.set()
            if figures is not None and hasattr(h, "set_figures"):
                viewport = h.viewport
                if viewport is not None:
                    h.set_figures(mj_figures(mj, figures, viewport))
                    self.waits += 1
            self.rounds += 1


def run_watch(setup, options: WatchOptions) -> int:
    """Watch ``setup`` in the passive viewer until the window closes (or ``options.for_s``); 0.

    The clock starts when the viewer has rendered its first frame with the HUD (opening a
    window takes a few seconds in software GL), so ``--for`` counts from there.

    Raises
    ------
    NoDisplay
        No viewer window can be opened here (checked before anything is simulated).
    """
    problem = display_problem()
    if problem is not None:
        raise NoDisplay(f"watch: {problem}; `robots-nash run {setup.source}` writes a video without a display")
    if "mujoco" not in sys.modules:
        os.environ.setdefault("MUJOCO_GL", "glfw")
    shown = PLANTS.where("viewer")[0]  # the plant whose scene MuJoCo's viewer shows
    if setup.scenario.simulation.plant != shown:
        print(f"note: {setup.source}: simulation.plant = \"{setup.scenario.simulation.plant}\": watch runs the "
              f"{shown} plant (with RK4 and no realism knob the same trajectory to rounding error) so that dragging "
              f"a robot acts on physics", file=sys.stderr)
    plant = setup.make_plant(shown)
    run = LiveRun(setup, plant, options)
    run.sim.step(1)  # compile (or load) the loop before the window opens
    run.restart()

    import mujoco
    import mujoco.viewer

    before = set(threading.enumerate())
    handle = mujoco.viewer.launch_passive(plant.model, plant.data, key_callback=run.on_key,
                                          show_left_ui=options.ui, show_right_ui=options.ui)
    viewer_threads = [t for t in threading.enumerate() if t not in before]
    hud = _Hud(handle, mujoco)
    shots = Screenshots(Path.cwd() if options.shots is None else Path(options.shots))
    facts = {"frames": 0, "wall_s": 0.0, "viewport": None, "viewer_fps": None, "sim_per_wall": None}
    try:
        with handle.lock():
            handle.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            handle.cam.fixedcamid = plant.scene.camera_ids["top"]
            if handle.user_scn is not None:
                run.draw(handle.user_scn)
        handle.sync()
        hud.post(run.text_boxes(mujoco), run.figure_data())
        hud.start()
        while handle.is_running() and not hud.first.wait(0.1):
            pass
        facts.update(_loop(handle, run, hud, options, shots))
        viewport = handle.viewport
        facts["viewport"] = None if viewport is None else [int(viewport.width), int(viewport.height)]
    finally:
        hud.stop.set()
        handle.close()
        for t in viewer_threads:  # the viewer's thread frees its window and GL context before we exit
            t.join(timeout=10)
        if hud.is_alive():
            hud.join(timeout=1)  # daemon: a set_texts left waiting for a frame that never comes ends with us
        shots.close()
    if options.trace is not None:
        _write_trace(options.trace, run, **facts)
    return 0


def _serve_shots(mujoco, handle, run: LiveRun, shots: Screenshots) -> None:
    """Take the screenshots P asked for (each a new file; its path on stdout, a failure on stderr)."""
    while run.shots_wanted:
        run.shots_wanted -= 1
        with handle.lock():
            view = viewer_view(handle)
        try:
            path = shots.take(mujoco, run, view, run.view_size)
        except Exception as exc:  # a GL context or a file that cannot be made: the viewer goes on
            print(f"warning: P: no screenshot ({type(exc).__name__}: {exc})", file=sys.stderr)
            run.message = "screenshot failed (see stderr)"
            continue
        print(f"saved screenshot: {path}", flush=True)
        run.message = f"saved {path.name}"


def _loop(handle, run: LiveRun, hud: _Hud, options: WatchOptions, shots: Screenshots) -> dict:
    """Step, draw and sync at ``FRAME_HZ`` until the window closes or ``options.for_s`` passed."""
    import mujoco

    frames, t_run, sim_run = 0, 0.0, 0.0
    start = last = time.perf_counter()
    waits0, rounds0 = hud.waits, hud.rounds
    period = 1.0 / FRAME_HZ
    while handle.is_running():
        now = time.perf_counter()
        if options.for_s is not None and now - start >= options.for_s:
            break
        viewport = handle.viewport
        if viewport is not None:
            run.view_size = (int(viewport.width), int(viewport.height))
        run.apply_actions()
        if run.shots_wanted:
            _serve_shots(mujoco, handle, run, shots)
        with handle.lock():
            t_sim = run.sim.time_s
            steps = run.advance(now - last, 0.5 * period)
            if steps:
                t_run += now - last
                sim_run += run.sim.time_s - t_sim
            geoms = run.draw(handle.user_scn) if handle.user_scn is not None else 0
        last = now
        if frames % 3 == 0:
            run.sample_figures()
        hud.post(run.text_boxes(mujoco), run.figure_data() if frames % 3 == 0 else None)
        handle.sync()
        run.record(now - start, steps, geoms)
        frames += 1
        time.sleep(max(0.0, period - (time.perf_counter() - now)))
    wall = time.perf_counter() - start
    return {"frames": frames, "wall_s": wall, "loop_fps": frames / wall if wall > 0 else None,
            "viewer_fps": [(hud.rounds - rounds0) / wall, (hud.waits - waits0) / wall] if wall > 0 else None,
            "sim_per_wall": sim_run / t_run if t_run > 0 else None}

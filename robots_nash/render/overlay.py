"""The overlay geoms that both the video and the live viewer draw, through MuJoCo's public API.

What is drawn over the robot scene, per frame:

* a fading trail behind each robot (flat ribbons whose alpha decays with age);
* the graph's communication edges (thin grey ribbons between robots): a fixed graph's edges,
  or, for a graph that changes during the run, the edges current at the frame (a link that
  has just formed is drawn in ``LINK_NEW_RGB``, fading to grey over ``LINK_NEW_S`` s of video);
* a flash on each robot when it broadcasts (a flat disc around it that grows and fades), or, for
  schemes that broadcast at every step (the continuous scheme), a steady subtle glow.

The NE ghosts (``ne_i``, geom group 1) and the coverage targets (``target_j``, group 2) are
static geoms of the robot scene itself (:func:`robots_nash.physics.scene.build_scene`), so the
video and the viewer draw them with the robots; :class:`Overlay` draws everything that moves.

How it is drawn (public API only, no address arithmetic on MuJoCo structs): :class:`Overlay`
builds a small MuJoCo model of its own with :class:`mujoco.MjSpec`, one mocap body with one
named geom per overlay element (``edge_e``, ``trail_i_j``, ``flash_i``), never stepped. The
``edge_e`` geoms are *slots*: each frame may name its own edges (:attr:`OverlayFrame.edges`),
drawn in the first slots, the other slots hidden. Each
frame, :meth:`Overlay.geoms` turns an :class:`OverlayFrame` (a small per-frame state: time,
robot positions, recent trail points, flash intensities) into poses, sizes and colours for all
of them at once (numpy); :meth:`Overlay.draw` stores those in ``data.mocap_pos`` /
``data.mocap_quat`` / ``model.geom_size`` / ``model.geom_rgba``, runs ``mj_kinematics`` on the
overlay model and appends its visible geoms (alpha > 0) to *any* :class:`mujoco.MjvScene` with
one ``mujoco.mjv_addGeoms`` call: the off-screen renderer's scene after ``mjv_updateScene``
(the video) or the passive viewer's ``user_scn`` (``robots-nash watch``).

Where the per-frame state comes from:

* a finished :class:`~robots_nash.sim.record.RunRecord`: :class:`Plan` precomputes every frame
  of a video (poses, trail grid, flash intensities, counts, errors, and for a changing graph the
  record's :class:`~robots_nash.sim.record.TopologyLog` segment current at each frame) before
  the first frame;
* a live :class:`~robots_nash.sim.simulation.Simulation`: :class:`LiveTrail` keeps a ring buffer
  of recent positions on the same time grid and the start time of each robot's newest broadcast;
  the viewer reads ``sim.current_edges`` once per frame and :class:`LinkAges` dates the links
  that formed since the frame before.

Geoms are lit like the robots (the scene's headlight and sun); their colours are divided by
the light an upward face receives (:func:`top_light_gain`), so a ribbon seen from above shows
its robot's colour. Nothing here creates a GL context; ``mujoco`` is imported only when an
:class:`Overlay` is built.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..sim.record import EventLog

__all__ = ["EDGE_RGBA", "EDGE_WIDTH", "FLASH_RGB", "GLOW_ALPHA", "LINK_NEW_RGB", "LINK_NEW_S", "LinkAges",
           "LiveTrail", "MAX_TRAIL_GEOMS", "Overlay",
           "OverlayFrame", "OverlayGeoms", "Plan", "SAFETY_ACTIVE_RGBA", "SAFETY_IDLE_ALPHA", "TEXT_LABELS",
           "TRAIL_ALPHA", "TRAIL_SEGMENTS", "TRAIL_WIDTH", "top_light_gain", "trail_segments"]

EDGE_RGBA = (0.45, 0.47, 0.50, 1.0)  # opaque: cheaper to render than blended ribbons
#: A link of a changing graph that has just formed: this colour, fading to ``EDGE_RGBA`` over
#: ``LINK_NEW_S`` seconds of video (of wall time in the viewer at its start speed).
LINK_NEW_RGB, LINK_NEW_S = (0.10, 0.75, 0.95), 0.3
FLASH_RGB = (1.0, 0.85, 0.15)
GLOW_ALPHA = 0.18  # every_step schemes: steady glow instead of flashes
#: Safety discs (radius D/2, so two discs touch at the limit): the robot's colour, faint while
#: the filter leaves its control alone; this colour while the filter changes it.
SAFETY_IDLE_ALPHA = 0.16
SAFETY_ACTIVE_RGBA = (0.95, 0.25, 0.15, 0.55)
TRAIL_ALPHA = 0.85
TRAIL_SEGMENTS = 16  # segments per robot per trail (fewer for large N, see trail_segments)
MAX_TRAIL_GEOMS = 600  # many robots: coarser trails (each ribbon is one GL draw call)
TRAIL_WIDTH, EDGE_WIDTH = 2.0, 1.5  # ribbon widths in line units (a pixel at 640 x 480)
TEXT_LABELS = "time\nerror max|x_i - x_i*|\nbroadcasts"
_THICKNESS = 0.02  # half-height of a ribbon, in robot radii (flat from above, thin from the side)


def trail_segments(n_agents: int) -> int:
    """Trail segments per robot (``TRAIL_SEGMENTS``, fewer when N robots would exceed
    ``MAX_TRAIL_GEOMS``, at least 4)."""
    return int(max(4, min(TRAIL_SEGMENTS, MAX_TRAIL_GEOMS // n_agents)))


def top_light_gain(model) -> float:
    """The light an upward-facing surface receives in ``model``: headlight ambient + diffuse
    plus the diffuse of every light (mean over r, g, b), at least 1e-3."""
    head = model.vis.headlight
    gain = float(np.mean(np.asarray(head.ambient) + np.asarray(head.diffuse)))
    if model.nlight:
        gain += float(np.sum(np.mean(np.asarray(model.light_diffuse), axis=1)))
    return max(gain, 1e-3)


# ---- the per-frame state ---------------------------------------------------------------------
class OverlayFrame(NamedTuple):
    """What one frame's overlays depend on (world coordinates, metres; times in simulated s).

    Attributes
    ----------
    t : float
        Simulated time of the frame (s).
    robots : numpy.ndarray
        (N, 3) robot centres.
    trail : numpy.ndarray
        (N, M, 3) earlier trail points, oldest first; the trail runs through them to ``robots``.
    trail_t : numpy.ndarray
        (M,) their times (s); ``nan`` marks a point that does not exist (yet).
    flash : numpy.ndarray
        (N,) flash intensity in [0, 1] (1 at the broadcast, 0 when over).
    glow : bool
        Draw the steady glow of an every-step scheme instead of flashes.
    safety : numpy.ndarray, optional
        (N,) in [0, 1]: how strongly the safety filter is changing each robot's control now
        (0: not at all); drawn on the safety discs of an :class:`Overlay` that has them.
    edges : numpy.ndarray, optional
        (M, 2) the edges ``(i, j)`` to draw in this frame (a changing graph's current edges);
        None: the :class:`Overlay`'s own fixed edges.
    edge_new : numpy.ndarray, optional
        (M,) in [0, 1], per row of ``edges``: how new the link is (1: it has just formed, 0: drawn
        in the plain edge colour); None: all 0.
    """

    t: float
    robots: np.ndarray
    trail: np.ndarray
    trail_t: np.ndarray
    flash: np.ndarray
    glow: bool = False
    safety: np.ndarray | None = None
    edges: np.ndarray | None = None
    edge_new: np.ndarray | None = None


class OverlayGeoms(NamedTuple):
    """Every overlay geom of one frame, in :class:`Overlay`'s order (edges, trails, flashes).

    ``pos`` (K, 3) m, ``quat`` (K, 4) (w, x, y, z), ``size`` (K, 3) half-sizes m, ``rgba`` (K, 4);
    a geom with ``rgba[:, 3] == 0`` is hidden (``mjv_addGeoms`` skips it).
    """

    pos: np.ndarray
    quat: np.ndarray
    size: np.ndarray
    rgba: np.ndarray


# ---- the overlay model -----------------------------------------------------------------------
class Overlay:
    """The overlay geoms of one robot scene, in a small MuJoCo model of their own.

    Parameters
    ----------
    scene : SceneInfo
        The robot scene (:func:`robots_nash.physics.scene.build_scene`): N, colours, radius,
        lighting.
    edges : array_like, optional
        (E, 2) robot index pairs to connect (duplicates, both directions and self-loops are
        dropped); none by default. Drawn in every frame that names no edges of its own.
    edge_slots : int
        Edge geoms to allocate at least (a changing graph: the most edges any frame names;
        a frame naming more draws its first ``edge_slots`` only). Default: ``E``.
    trail_points : int
        M, earlier trail points per robot (the trail has M ribbons: M - 1 between them and one
        to the robot). 0: no trails.
    trail_sim_s : float
        Trail length in simulated seconds (a ribbon starting earlier than ``t - trail_sim_s`` is
        hidden; alpha fades to 0 over it).
    line_m : float
        Metres per line unit: ribbons are ``TRAIL_WIDTH`` / ``EDGE_WIDTH`` units wide.
    safety_radius_m : float, optional
        Radius of each robot's safety disc (m; half the safety filter's ``min_distance_m``, so
        two discs touch at the limit); 0 (default): no discs.

    Notes
    -----
    Capacity ``K = S_e + N M + N (+ N discs)`` geoms with ``S_e = max(E, edge_slots)``; the scene
    drawn into needs ``K`` free slots.
    """

    def __init__(self, scene, edges=None, *, trail_points: int, trail_sim_s: float, line_m: float,
                 safety_radius_m: float = 0.0, edge_slots: int = 0):
        import mujoco

        self.mj, self.scene = mujoco, scene
        N, r = scene.n_agents, float(scene.robot_radius_m)
        self.N, self.r, self.M = N, r, int(trail_points)
        self.trail_sim_s, self.line_m = float(trail_sim_s), float(line_m)
        self.edges = _unique_edges(edges, N)
        E, M = max(len(self.edges), int(edge_slots)), self.M
        self.edge_slots = E
        self.safety_r = float(safety_radius_m)
        S = N if self.safety_r > 0 else 0
        k = E + N * M + N
        self.slices = {"edge": slice(0, E), "trail": slice(E, E + N * M), "flash": slice(E + N * M, k),
                       "safety": slice(k, k + S)}
        self.capacity = k + S
        gain = top_light_gain(scene.model)
        colors = np.asarray(scene.colors, float)[:, :3]
        self._edge_rgba = np.array([*np.minimum(np.asarray(EDGE_RGBA[:3]) / gain, 1), EDGE_RGBA[3]])
        self._new_rgba = np.array([*np.minimum(np.asarray(LINK_NEW_RGB) / gain, 1), EDGE_RGBA[3]])
        self._trail_rgb = np.minimum(colors / gain, 1.0)
        self._flash_rgb = np.minimum(np.asarray(FLASH_RGB) / gain, 1.0)
        self._safety_rgba = np.array([*np.minimum(np.asarray(SAFETY_ACTIVE_RGBA[:3]) / gain, 1),
                                      SAFETY_ACTIVE_RGBA[3]])
        self.model = self._build(mujoco, E, N, M, S)
        self.data = mujoco.MjData(self.model)
        self.opt = mujoco.MjvOption()
        self.pert = mujoco.MjvPerturb()
        self.catmask = int(mujoco.mjtCatBit.mjCAT_ALL)
        self.mode = "mocap geoms + mjv_addGeoms (public API)"

    def _build(self, mujoco, E: int, N: int, M: int, S: int):
        spec = mujoco.MjSpec()
        spec.modelname = "robots_nash_overlay"
        box, disc = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER
        names = ([(f"edge_{e}", box) for e in range(E)]
                 + [(f"trail_{i}_{j}", box) for i in range(N) for j in range(M)]
                 + [(f"flash_{i}", disc) for i in range(N)]
                 + [(f"safety_{i}", disc) for i in range(S)])
        for name, kind in names:
            body = spec.worldbody.add_body(name=name, mocap=True)
            body.add_geom(name=name, type=kind, size=[self.r, self.r, self.r], rgba=[0, 0, 0, 0],
                          contype=0, conaffinity=0, group=0)
        model = spec.compile()
        assert model.nmocap == model.ngeom == len(names)  # geom k sits on mocap body k
        return model

    # -- the one function both the video and the viewer use
    def geoms(self, frame: OverlayFrame) -> OverlayGeoms:
        """Poses, sizes and colours of every overlay geom of ``frame`` (see :class:`OverlayGeoms`)."""
        K, N, r = self.capacity, self.N, self.r
        pos, quat = np.zeros((K, 3)), np.zeros((K, 4))
        quat[:, 0] = 1.0
        size, rgba = np.full((K, 3), 1e-6), np.zeros((K, 4))
        P = np.asarray(frame.robots, float)
        half_h = _THICKNESS * r
        edges = self.edges if frame.edges is None else np.asarray(frame.edges, dtype=np.intp).reshape(-1, 2)
        ne = min(len(edges), self.edge_slots)
        if ne:  # the first ne slots; the others stay hidden
            s = slice(0, ne)
            a, b = P[edges[:ne, 0]], P[edges[:ne, 1]]
            pos[s], quat[s], size[s], L = _ribbons(a, b, EDGE_WIDTH * self.line_m / 2, half_h)
            if frame.edge_new is None:
                rgba[s] = self._edge_rgba
            else:
                w = np.clip(np.asarray(frame.edge_new, float)[:ne], 0.0, 1.0)[:, None]
                rgba[s] = (1 - w) * self._edge_rgba + w * self._new_rgba
            rgba[s, 3] *= L > 0
        if self.M:
            s = self.slices["trail"]
            pts = np.concatenate([np.asarray(frame.trail, float), P[:, None]], axis=1)  # (N, M + 1, 3)
            tt = np.asarray(frame.trail_t, float)
            p, q, z, L = _ribbons(pts[:, :-1], pts[:, 1:], TRAIL_WIDTH * self.line_m / 2, half_h)
            pos[s], quat[s], size[s] = p.reshape(-1, 3), q.reshape(-1, 4), z.reshape(-1, 3)
            alpha = np.zeros(self.M)
            with np.errstate(invalid="ignore"):
                if self.M > 1:  # ribbons between earlier points: fade with the age of their middle
                    mid = (tt[:-1] + tt[1:]) / 2
                    fade = np.clip(1 - (frame.t - mid) / max(self.trail_sim_s, 1e-12), 0, 1) * TRAIL_ALPHA
                    live = np.isfinite(tt[:-1]) & np.isfinite(tt[1:]) & (tt[:-1] >= frame.t - self.trail_sim_s
                                                                        - 1e-9 * max(1.0, abs(frame.t)))
                    alpha[:-1] = np.where(live, fade, 0.0)
                alpha[-1] = TRAIL_ALPHA if np.isfinite(tt[-1]) else 0.0  # the ribbon to the robot
            c = rgba[s].reshape(N, self.M, 4)
            c[..., :3] = self._trail_rgb[:, None, :]
            c[..., 3] = alpha[None, :] * (L > 0)
        s = self.slices["flash"]
        pos[s] = P
        rgba[s, :3] = self._flash_rgb
        if frame.glow:
            size[s] = (1.6 * r, 0.3 * r, 0.0)
            rgba[s, 3] = GLOW_ALPHA
        else:
            a = np.clip(np.asarray(frame.flash, float), 0.0, 1.0)
            rad = (1.7 + 1.3 * (1 - a)) * r
            size[s] = np.column_stack([rad, np.full(N, 0.3 * r), np.zeros(N)])
            rgba[s, 3] = 0.9 * a
        s = self.slices["safety"]
        if s.stop > s.start:  # under the robots, above the floor: flat discs of radius D/2
            act = np.zeros(N) if frame.safety is None else np.clip(np.asarray(frame.safety, float), 0.0, 1.0)
            pos[s] = P
            pos[s, 2] = P[:, 2] - 0.5 * r
            size[s] = (self.safety_r, 0.05 * r, 0.0)
            idle = np.column_stack([self._trail_rgb, np.full(N, SAFETY_IDLE_ALPHA)])
            rgba[s] = (1 - act)[:, None] * idle + act[:, None] * self._safety_rgba
        return OverlayGeoms(pos, quat, size, rgba)

    def draw(self, scn, frame: OverlayFrame) -> int:
        """Append the visible overlay geoms of ``frame`` to the MjvScene ``scn``; returns how many.

        Works on any scene: after ``mjv_updateScene`` on a renderer's scene, or on the viewer's
        ``user_scn`` (set ``user_scn.ngeom = 0`` first). Geoms beyond ``scn.maxgeom`` are dropped
        by MuJoCo.
        """
        g = self.geoms(frame)
        m, d = self.model, self.data
        d.mocap_pos[:] = g.pos
        d.mocap_quat[:] = g.quat
        m.geom_size[:] = g.size
        m.geom_rgba[:] = g.rgba
        self.mj.mj_kinematics(m, d)
        k0 = scn.ngeom
        self.mj.mjv_addGeoms(m, d, self.opt, self.pert, self.catmask, scn)
        return scn.ngeom - k0


def _unique_edges(edges, N: int) -> np.ndarray:
    """Unordered index pairs (E, 2) with i < j < N, sorted, no duplicates."""
    if edges is None:
        return np.zeros((0, 2), dtype=np.intp)
    e = np.asarray(edges, dtype=np.intp).reshape(-1, 2)
    if not e.size:
        return np.zeros((0, 2), dtype=np.intp)
    e = np.unique(np.sort(e, axis=1), axis=0)
    return e[(e[:, 0] != e[:, 1]) & (e.max(axis=1) < N) & (e.min(axis=1) >= 0)]


def _ribbons(a: np.ndarray, b: np.ndarray, half_w: float, half_h: float):
    """Flat boxes from ``a`` to ``b`` (..., 3) in a horizontal plane: centre, quat, half-sizes, length.

    The box's x axis runs along the segment (rotation about z, so the segment's z extent is
    ignored: every overlay lies in the robots' plane), lengthened by half a width at each end
    so that consecutive ribbons join without gaps.
    """
    d = b - a
    L = np.hypot(d[..., 0], d[..., 1])
    half_angle = 0.5 * np.arctan2(d[..., 1], d[..., 0])
    quat = np.zeros(a.shape[:-1] + (4,))
    quat[..., 0], quat[..., 3] = np.cos(half_angle), np.sin(half_angle)
    size = np.empty(a.shape)
    size[..., 0] = L / 2 + half_w
    size[..., 1], size[..., 2] = half_w, half_h
    return (a + b) / 2, quat, size, L


# ---- from a finished record: the video's plan ---------------------------------------------------
class Plan:
    """Everything a video draws in each frame, precomputed from a record.

    Parameters
    ----------
    scene : SceneInfo
    record : RunRecord
        Errors and broadcast events are read from it (both optional).
    times, positions : numpy.ndarray
        (T,) s and (T, N, n) strategy units.
    graph : Graph, optional
        Its edges are drawn, unless the record has a changing graph (``record.topology``, a
        :class:`~robots_nash.sim.record.TopologyLog`): then each frame draws the edges current
        at its time (``graph`` is ignored).
    fps, speed : float
        Frames per second of video; simulated seconds per second of video.
    trail_s, flash_s : float
        Trail length and flash duration in seconds of *video* (0 disables).
    link_s : float
        A link of a changing graph that formed less than this many seconds of video ago is
        highlighted (:data:`LINK_NEW_RGB`, fading); 0 disables.

    Attributes
    ----------
    n_frames, t, qpos, world, errors, counts, flash, edges, every_step
        Frame count; frame times (F,) s; robot qpos (F, N n); world positions (F, N, 3);
        errors (F,); cumulative broadcasts (F,); flash intensities (F, N); edges (E, 2);
        whether the scheme broadcast at every step.
    edge_seg, edge_sets, edge_slots
        A changing graph: which edge set each frame shows (F,) int (frames between the same two
        changes of the log share one), those edge sets (M_q, 2) ``i < j`` sorted, and the most
        edges of any frame. None, None, ``E`` for a fixed graph.
    """

    def __init__(self, scene, record, times, positions, graph, *, fps, speed, trail_s, flash_s,
                 link_s: float = LINK_NEW_S):
        N = scene.n_agents
        self.N, self.scene = N, scene
        self.duration = float(times[-1])
        self.n_frames = int(math.floor(self.duration * fps / speed + 1e-9)) + 1
        self.t = np.arange(self.n_frames) * (speed / fps)
        X = _interp(times, positions, self.t)  # (F, N, n)
        self.qpos_adr = scene.qpos_adr.ravel()
        self.qpos = (scene.scale * X + scene.offset).reshape(self.n_frames, -1)
        self.world = self._world(X)  # (F, N, 3)

        errors = np.asarray(getattr(record, "errors", np.full(len(times), np.nan)), float)
        self.errors = (_interp(times, errors[:, None, None], self.t)[:, 0, 0]
                       if errors.shape == times.shape else np.full(self.n_frames, np.nan))
        events = getattr(record, "events", None)
        self.counts = _broadcast_counts(events, self.t, N)
        self.every_step = bool(getattr(events, "every_step", False))

        # flashes (video seconds -> simulated seconds), at least 1.5 frames long
        self.flash = np.zeros((self.n_frames, N))
        if flash_s > 0 and events is not None and not self.every_step:
            dur = max(flash_s, 1.5 / fps) * speed
            for i in range(N):
                ti = np.sort(np.asarray(events.agent_times(i), dtype=float))
                if ti.size == 0:
                    continue
                j = np.searchsorted(ti, self.t + 1e-12, side="right") - 1
                age = self.t - ti[np.maximum(j, 0)]
                self.flash[:, i] = np.where(j >= 0, np.clip(1 - age / dur, 0, 1), 0.0)

        topo = getattr(record, "topology", None)
        self.edges = _unique_edges(None if graph is None or topo is not None else graph.edges, N)
        self.edge_seg, self.edge_sets, self.edge_slots = None, None, len(self.edges)
        self.link_sim = max(float(link_s), 0.0) * speed
        self._born = (np.zeros(0, np.int64), np.zeros(0, np.int64))  # (steps, keys i N + j) of links formed
        if topo is not None:
            self._topology_frames(topo)

        # safety discs: the filter's D / 2 in metres; a disc lights up while its robot's control is changed
        log = getattr(record, "safety", None)
        self.safety_radius_m = 0.0 if log is None else float(log.min_distance) * float(scene.scale) / 2
        self.safety = None
        if log is not None:
            r = np.clip(np.searchsorted(np.asarray(times, float), self.t + 1e-12, side="right") - 1, 0, len(times) - 1)
            self.safety = (np.asarray(log.corrections, float)[r] > 0).astype(float)  # (F, N)

        # trails on a global time grid (coherent from frame to frame)
        self.trail_sim = trail_s * speed
        self.n_seg = trail_segments(N) if self.trail_sim > 0 and self.duration > 0 else 0
        if self.n_seg:
            self.delta = self.trail_sim / self.n_seg
            J = int(math.ceil(self.duration / self.delta - 1e-9))
            self.grid_t = np.arange(J + 1) * self.delta
            self.grid = self._world(_interp(times, positions, self.grid_t))  # (J+1, N, 3)

    def _topology_frames(self, topo) -> None:
        """Per frame the edge set of ``topo`` current at its time, and when each link formed (a change
        to a nonzero weight of a pair absent just before).

        One pass over the log's changes (``searchsorted`` of the frame steps in the change steps:
        the frames between two changes share one edge array), not an edge set per frame or per
        segment of the log."""
        N, dt = self.N, float(topo.dt_s)
        steps = np.asarray(topo.steps, dtype=np.int64)
        keys = np.asarray(topo.i, dtype=np.int64) * N + np.asarray(topo.j, dtype=np.int64)
        gone = np.asarray(topo.weights, dtype=float) == 0.0
        self._frame_step = np.floor(self.t / dt + 1e-9).astype(np.int64)
        upto = np.searchsorted(steps, self._frame_step, side="right")  # changes applied at each frame
        cuts, self.edge_seg = np.unique(upto, return_inverse=True)
        live = set((np.asarray(topo.pairs0[0], dtype=np.int64) * N + np.asarray(topo.pairs0[1], dtype=np.int64))
                   .tolist())
        born_s, born_k, sets, done = [], [], {}, 0
        for q, cut in enumerate(cuts.tolist()):
            for s, key, off in zip(steps[done:cut].tolist(), keys[done:cut].tolist(), gone[done:cut].tolist()):
                if off:
                    live.discard(key)
                elif key not in live:
                    live.add(key)
                    born_s.append(s)
                    born_k.append(key)
            done = cut
            k = np.sort(np.fromiter(live, dtype=np.int64, count=len(live)))
            sets[q] = np.column_stack([k // N, k % N]).astype(np.intp)
        self.edge_sets = sets
        self.edge_slots = max(len(e) for e in sets.values())
        self._born = (np.array(born_s, dtype=np.int64), np.array(born_k, dtype=np.int64))
        self._dt = dt

    def frame_edges(self, k: int) -> tuple[np.ndarray | None, np.ndarray | None]:
        """``(edges (M, 2), newness (M,) in [0, 1] or None)`` of frame ``k`` of a changing graph;
        ``(None, None)`` for a fixed graph (the overlay's own edges)."""
        if self.edge_seg is None:
            return None, None
        e = self.edge_sets[int(self.edge_seg[k])]
        born_s, born_k = self._born
        if self.link_sim <= 0 or not born_s.size or not len(e):
            return e, None
        t, step = float(self.t[k]), int(self._frame_step[k])
        lo = int(np.searchsorted(born_s, (t - self.link_sim) / self._dt - 1e-9, side="left"))
        hi = int(np.searchsorted(born_s, step, side="right"))
        if hi <= lo:
            return e, None
        keys = e[:, 0].astype(np.int64) * self.N + e[:, 1]  # sorted: the edge sets are in (i, j) order
        q = np.minimum(np.searchsorted(keys, born_k[lo:hi]), len(keys) - 1)
        hit = keys[q] == born_k[lo:hi]  # formed in the window and still current
        new = np.zeros(len(e))
        np.maximum.at(new, q[hit], 1.0 - (t - born_s[lo:hi][hit] * self._dt) / self.link_sim)
        return e, np.clip(new, 0.0, 1.0)

    @property
    def trail_points(self) -> int:
        """M, earlier trail points per robot in each frame (0 without trails)."""
        return self.n_seg + 1 if self.n_seg else 0

    def overlay(self, line_m: float) -> Overlay:
        """The :class:`Overlay` these frames are drawn with (``line_m`` metres per line unit)."""
        return Overlay(self.scene, self.edges, trail_points=self.trail_points, trail_sim_s=self.trail_sim,
                       line_m=line_m, safety_radius_m=self.safety_radius_m, edge_slots=self.edge_slots)

    def frame(self, k: int) -> OverlayFrame:
        """The overlay state of frame ``k``: the last ``M`` grid points at or before its time."""
        t = float(self.t[k])
        N, M = self.N, self.trail_points
        if M:
            jb = min(int(math.floor(t / self.delta + 1e-9)), len(self.grid_t) - 1)
            idx = np.arange(jb - M + 1, jb + 1)
            ok = idx >= 0
            trail = self.grid[np.maximum(idx, 0)].transpose(1, 0, 2)  # (N, M, 3)
            trail_t = np.where(ok, self.grid_t[np.maximum(idx, 0)], np.nan)
        else:
            trail, trail_t = np.zeros((N, 0, 3)), np.zeros(0)
        edges, new = self.frame_edges(k)
        return OverlayFrame(t, self.world[k], trail, trail_t, self.flash[k], self.every_step,
                            None if self.safety is None else self.safety[k], edges, new)

    def _world(self, X: np.ndarray) -> np.ndarray:
        s = self.scene
        q = s.scale * X + s.offset
        if s.dim == 1:
            y = np.broadcast_to(s.rail_y_m, q.shape[:-1])
            xy = np.stack([q[..., 0], y], axis=-1)
        else:
            xy = q
        z = np.full(q.shape[:-1] + (1,), s.z_m)
        return np.concatenate([xy, z], axis=-1)

    def text(self, k: int) -> tuple[str, str]:
        """(labels, values) of the text box of frame ``k``: two aligned columns."""
        err = self.errors[k]
        e = f"{err:.2e}" if np.isfinite(err) else "n/a"
        return TEXT_LABELS, f"{self.t[k]:.2f} s\n{e}\n{int(self.counts[k])}"


def _interp(times: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``values`` (T, ...) at ``t`` (F,), clamped at both ends."""
    T = len(times)
    if T == 1:
        return np.repeat(values[:1], len(t), axis=0)
    idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, T - 2)
    t0, t1 = times[idx], times[idx + 1]
    span = t1 - t0
    w = np.clip(np.divide(t - t0, span, out=np.zeros_like(t), where=span > 0), 0.0, 1.0)
    w = w.reshape((-1,) + (1,) * (values.ndim - 1))
    return values[idx] * (1 - w) + values[idx + 1] * w


def _broadcast_counts(events: EventLog | None, t: np.ndarray, N: int) -> np.ndarray:
    """Cumulative broadcasts after t = 0 at each frame time (as ``EventLog.until``)."""
    if events is None:
        return np.zeros(len(t), dtype=np.int64)
    if events.every_step:
        steps = np.minimum(events.n_steps, np.floor(t / events.dt_s + 1e-9)).astype(np.int64)
        return N * steps
    ts = np.sort(np.asarray(events.times_s, dtype=float))
    return np.searchsorted(ts, t + 1e-12, side="right").astype(np.int64)


# ---- from a live simulation: the viewer's state -----------------------------------------------
class LiveTrail:
    """The overlay state of a running simulation: recent positions and newest broadcasts.

    Positions are kept on the same global time grid as :class:`Plan`'s (a point each time the
    simulated time passes a multiple of ``trail_sim_s / trail_segments(N)``) in a ring buffer of
    the last ``M`` points; a robot's flash starts when its broadcast count rises.

    Parameters
    ----------
    n_agents : int
    trail_sim_s : float
        Trail length in simulated seconds (0: no trail).
    flash_sim_s : float
        Flash duration in simulated seconds (may be changed later, e.g. with the speed).
    """

    def __init__(self, n_agents: int, *, trail_sim_s: float, flash_sim_s: float):
        self.N = int(n_agents)
        self.trail_sim_s, self.flash_sim_s = float(trail_sim_s), float(flash_sim_s)
        n_seg = trail_segments(self.N) if self.trail_sim_s > 0 else 0
        self.M = n_seg + 1 if n_seg else 0
        self.delta = self.trail_sim_s / n_seg if n_seg else math.inf
        self.points = np.zeros((self.N, self.M, 3))
        self.times = np.full(self.M, np.nan)
        self.flash_t = np.full(self.N, -np.inf)
        self._counts = np.zeros(self.N, dtype=np.int64)
        self._next_j = 0

    def reset(self, t: float, robots: np.ndarray, broadcasts: np.ndarray | None = None) -> None:
        """Forget everything: the trail starts at ``robots`` (N, 3) at time ``t``; no flash."""
        self.times[:] = np.nan
        self.flash_t[:] = -np.inf
        self._counts = (np.zeros(self.N, dtype=np.int64) if broadcasts is None
                        else np.asarray(broadcasts, dtype=np.int64).copy())
        self._next_j = int(math.floor(t / self.delta + 1e-9)) if self.M else 0
        self.observe(t, robots, None)

    def observe(self, t: float, robots: np.ndarray, broadcasts: np.ndarray | None) -> None:
        """Record the state at simulated time ``t``: robots (N, 3) world positions and the
        cumulative broadcasts per agent (N,) (None: no change)."""
        if self.M and t >= self._next_j * self.delta - 1e-9 * self.delta:
            self.points[:, :-1] = self.points[:, 1:]
            self.times[:-1] = self.times[1:]
            self.points[:, -1] = robots
            self.times[-1] = t
            self._next_j = int(math.floor(t / self.delta + 1e-9)) + 1
        if broadcasts is not None:
            b = np.asarray(broadcasts, dtype=np.int64)
            self.flash_t[b > self._counts] = t
            self._counts = b.copy()

    def frame(self, t: float, robots: np.ndarray, glow: bool = False) -> OverlayFrame:
        """The :class:`OverlayFrame` at time ``t`` with the robots at ``robots`` (N, 3)."""
        dur = max(self.flash_sim_s, 1e-12)
        flash = np.clip(1 - (t - self.flash_t) / dur, 0.0, 1.0) if not glow else np.zeros(self.N)
        return OverlayFrame(float(t), np.asarray(robots, float), self.points.copy(), self.times.copy(), flash,
                            bool(glow))


class LinkAges:
    """When each link of a live simulation's changing graph formed, for the viewer's highlight.

    Each displayed frame passes the edges current now (``sim.current_edges``, read once); a link
    not present at the previous call is dated now. Links that form and break between two calls
    are not seen (the viewer shows what is current at its frames).

    Parameters
    ----------
    n_agents : int
    new_sim_s : float
        A link is highlighted for this many simulated seconds after it formed (0: never; may be
        changed later, e.g. with the speed).
    """

    def __init__(self, n_agents: int, *, new_sim_s: float):
        self.N, self.new_sim_s = int(n_agents), float(new_sim_s)
        self._keys = np.zeros(0, dtype=np.int64)
        self._born = np.zeros(0)

    def reset(self, edges: np.ndarray | None = None) -> None:
        """Forget every date; ``edges`` (M, 2), the links present at the start, count as old."""
        self._keys, self._born = np.zeros(0, dtype=np.int64), np.zeros(0)
        if edges is not None:
            self.observe(-np.inf, edges)

    def observe(self, t: float, edges: np.ndarray) -> np.ndarray:
        """The newness (M,) in [0, 1] of each row of ``edges`` (M, 2) at simulated time ``t``:
        1 for a link that formed now, falling to 0 over ``new_sim_s``."""
        e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        keys = np.minimum(e[:, 0], e[:, 1]) * self.N + np.maximum(e[:, 0], e[:, 1])
        q = np.minimum(np.searchsorted(self._keys, keys), max(len(self._keys) - 1, 0))
        known = (self._keys[q] == keys) if len(self._keys) else np.zeros(len(keys), dtype=bool)
        born = np.where(known, self._born[q] if len(self._keys) else 0.0, t)
        order = np.argsort(keys, kind="stable")
        self._keys, self._born = keys[order], born[order]
        if self.new_sim_s <= 0 or not np.isfinite(t):
            return np.zeros(len(keys))
        with np.errstate(invalid="ignore"):
            return np.nan_to_num(np.clip(1.0 - (t - born) / self.new_sim_s, 0.0, 1.0))

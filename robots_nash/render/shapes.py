"""The overlay geoms that both the video and the live viewer draw, through MuJoCo's public API.

What is drawn over the robot scene, per frame: a fading trail behind each robot, the graph's
communication edges (a link that has just formed in ``LINK_NEW_RGB``), a flash on each robot when
it broadcasts (or a steady glow for an every-step scheme), and the safety discs. See
:mod:`robots_nash.render.overlay` for the whole picture.

How it is drawn (public API only, no address arithmetic on MuJoCo structs): :class:`Overlay`
builds a small MuJoCo model of its own with :class:`mujoco.MjSpec`, one mocap body with one
named geom per overlay element (``edge_e``, ``trail_i_j``, ``flash_i``, ``safety_i``), never
stepped. The ``edge_e`` geoms are *slots*: each frame may name its own edges
(:attr:`OverlayFrame.edges`), drawn in the first slots, the other slots hidden. Each frame,
:meth:`Overlay.geoms` turns an :class:`OverlayFrame` into poses, sizes and colours for all of
them at once (numpy); :meth:`Overlay.draw` stores those in the overlay model, runs
``mj_kinematics`` on it and appends its visible geoms (alpha > 0) to *any*
:class:`mujoco.MjvScene` with one ``mujoco.mjv_addGeoms`` call.

Geoms are lit like the robots (the scene's headlight and sun); their colours are divided by
the light an upward face receives (:func:`top_light_gain`), so a ribbon seen from above shows
its robot's colour. Nothing here creates a GL context; ``mujoco`` is imported only when an
:class:`Overlay` is built.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["EDGE_RGBA", "EDGE_WIDTH", "FLASH_RGB", "GLOW_ALPHA", "LINK_NEW_RGB", "LINK_NEW_S", "MAX_TRAIL_GEOMS",
           "Overlay", "OverlayFrame", "OverlayGeoms", "SAFETY_ACTIVE_RGBA", "SAFETY_IDLE_ALPHA", "TEXT_LABELS",
           "TRAIL_ALPHA", "TRAIL_SEGMENTS", "TRAIL_WIDTH", "line_m", "ribbons", "top_light_gain", "trail_segments",
           "unique_edges"]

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
        self.edges = unique_edges(edges, N)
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
            pos[s], quat[s], size[s], L = ribbons(a, b, EDGE_WIDTH * self.line_m / 2, half_h)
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
            p, q, z, L = ribbons(pts[:, :-1], pts[:, 1:], TRAIL_WIDTH * self.line_m / 2, half_h)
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


def unique_edges(edges, N: int) -> np.ndarray:
    """Unordered index pairs (E, 2) with i < j < N, sorted, no duplicates."""
    if edges is None:
        return np.zeros((0, 2), dtype=np.intp)
    e = np.asarray(edges, dtype=np.intp).reshape(-1, 2)
    if not e.size:
        return np.zeros((0, 2), dtype=np.intp)
    e = np.unique(np.sort(e, axis=1), axis=0)
    return e[(e[:, 0] != e[:, 1]) & (e.max(axis=1) < N) & (e.min(axis=1) >= 0)]


def ribbons(a: np.ndarray, b: np.ndarray, half_w: float, half_h: float):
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



def line_m(scene, width: int, height: int) -> float:
    """Metres per overlay line unit: one pixel of camera ``top`` at this height, times
    ``width / 640`` (at least 1), so ribbons keep their look in bigger frames."""
    return 2.0 * scene.arena_half_size_m / height * max(1.0, width / 640.0)

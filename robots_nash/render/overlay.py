"""Per-frame plan and overlay geoms of the video (trails, graph edges, broadcast flashes, text).

Everything drawn in a frame is precomputed by :class:`Plan` (vectorised, before rendering);
:class:`GeomWriter` writes the overlay geoms into MuJoCo's ``MjvScene`` in bulk. Used by
:mod:`robots_nash.render.video`; nothing here creates a GL context.
"""
from __future__ import annotations

import ctypes
import math

import numpy as np

from ..sim.record import EventLog

__all__ = ["EDGE_RGBA", "EMISSION", "FLASH_RGB", "GLOW_ALPHA", "GeomWriter", "MAX_TRAIL_GEOMS", "Plan",
           "TEXT_LABELS", "TRAIL_ALPHA", "TRAIL_SEGMENTS", "draw_overlays", "make_scratch"]

EDGE_RGBA = (0.45, 0.47, 0.50, 1.0)  # opaque: cheaper to render than blended lines
FLASH_RGB = (1.0, 0.85, 0.15)
GLOW_ALPHA = 0.18  # every_step schemes: steady glow instead of flashes
TRAIL_ALPHA = 0.85
TRAIL_SEGMENTS = 16  # segments per robot per trail (fewer for large N, see _trail_segments)
MAX_TRAIL_GEOMS = 600  # many robots: shorter-resolution trails (each LINE is a GL draw call)
TEXT_LABELS = "time\nerror max|x_i - x_i*|\nbroadcasts"
EMISSION = {"line": 1.0, "sphere": 0.6, "ellipsoid": 0.8}  # overlay geoms glow a little

# ---- per-frame plan (all vectorised, before rendering) --------------------------------------
class Plan:
    """Everything drawn in each frame, precomputed."""

    def __init__(self, scene, record, times, positions, graph, *, fps, speed, trail_s,
                 flash_s):
        N = scene.n_agents
        self.N, self.scene = N, scene
        self.duration = float(times[-1])
        self.n_frames = int(math.floor(self.duration * fps / speed + 1e-9)) + 1
        self.t = np.arange(self.n_frames) * (speed / fps)
        X = _interp(times, positions, self.t)  # (F, N, n)
        self.qpos_adr = scene.qpos_adr.ravel()
        self.qpos = (scene.scale * X + scene.offset).reshape(self.n_frames, -1)
        self.world = self._world(X)  # (F, N, 3)
        self.r = scene.robot_radius_m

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

        # edges: unique unordered pairs of the graph
        self.edges = np.zeros((0, 2), dtype=np.intp)
        if graph is not None:
            e = np.asarray(graph.edges, dtype=np.intp).reshape(-1, 2)
            e = np.unique(np.sort(e, axis=1), axis=0)
            e = e[(e[:, 0] != e[:, 1]) & (e.max(axis=1, initial=-1) < N)] if e.size else e
            self.edges = e

        # trails on a global time grid (coherent from frame to frame)
        self.trail_sim = trail_s * speed
        self.n_seg = _trail_segments(N) if self.trail_sim > 0 and self.duration > 0 else 0
        if self.n_seg:
            self.delta = self.trail_sim / self.n_seg
            J = int(math.ceil(self.duration / self.delta - 1e-9))
            self.grid_t = np.arange(J + 1) * self.delta
            G = self._world(_interp(times, positions, self.grid_t))  # (J+1, N, 3)
            self.grid = G
            self.seg_pos, self.seg_mat, self.seg_len = _segments(G[:-1], G[1:])  # (J, N, ..)
        self.max_overlay = len(self.edges) + N * (self.n_seg + 2) + N

    def _world(self, X: np.ndarray) -> np.ndarray:
        s = self.scene
        q = s.scale * X + s.offset
        if s.dim == 1:
            y = np.broadcast_to(s.rail_y_m, q.shape[:-1])
            xy = np.stack([q[..., 0], y], axis=-1)
        else:
            xy = q
        z = np.full(q.shape[:-1] + (1,), s.z_m)
        return np.concatenate([xy, z], axis=-1).astype(np.float32)  # what mjvGeom stores

    def text(self, k: int) -> tuple[str, str]:
        """(labels, values) of the text box of frame ``k``: two aligned columns."""
        err = self.errors[k]
        e = f"{err:.2e}" if np.isfinite(err) else "n/a"
        return TEXT_LABELS, f"{self.t[k]:.2f} s\n{e}\n{int(self.counts[k])}"


def _trail_segments(N: int) -> int:
    return int(max(4, min(TRAIL_SEGMENTS, MAX_TRAIL_GEOMS // N)))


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


def _segments(a: np.ndarray, b: np.ndarray):
    """LINE geoms from ``a`` to ``b`` (..., 3): pos, row-major mat (..., 9), length (...).

    The matrix turns z onto the segment direction (as ``mjv_connector``, Rodrigues' formula);
    zero-length segments get the identity and length 0 (nothing drawn).
    """
    d = b - a
    L = np.linalg.norm(d, axis=-1)
    u = np.divide(d, L[..., None], out=np.zeros_like(d), where=L[..., None] > 0)
    u[L == 0] = (0.0, 0.0, 1.0)
    ux, uy, uz = u[..., 0], u[..., 1], u[..., 2]
    flip = uz < -1 + 1e-9
    k = 1.0 / np.where(flip, 1.0, 1.0 + uz)
    mat = np.stack([1 - k * ux * ux, -k * ux * uy, ux,
                    -k * ux * uy, 1 - k * uy * uy, uy,
                    -ux, -uy, uz], axis=-1)
    if np.any(flip):
        mat[flip] = (1, 0, 0, 0, -1, 0, 0, 0, -1)
    return a, mat, L


# ---- overlay geoms ---------------------------------------------------------------------------
_SCALAR_FIELDS = ("type", "dataid", "objtype", "objid", "category", "matid", "texid",
                  "texuniform", "texcoord", "segid", "emission", "specular", "shininess",
                  "reflectance", "castshadow", "label", "camdist", "modelrbound", "transparent")
_ARRAY_FIELDS = ("size", "pos", "mat", "rgba", "texrepeat")


class GeomWriter:
    """Appends overlay geoms to ``MjvScene.geoms`` after ``update_scene``.

    Fast path: a numpy view of the C array of ``mjvGeom`` (its stride and field offsets read
    from the bindings' own array views; the struct start found by probing the int fields),
    one template per kind written by ``mjv_initGeom`` and copied bytewise, then pos / size /
    mat / rgba stored for all geoms of a kind at once. The fast path is checked field by
    field against geoms made by ``mjv_initGeom`` / ``mjv_connector``; on any mismatch the
    slow path (one ``mjv_initGeom`` call per geom) is used.
    """

    def __init__(self, mujoco, scene):
        self.mj, self.scene = mujoco, scene
        self.geoms = scene.geoms  # tuple of wrappers, built once
        self.maxgeom = scene.maxgeom
        self.kinds = {}
        mj = mujoco
        self.kind_types = {"line": int(mj.mjtGeom.mjGEOM_LINE),
                           "sphere": int(mj.mjtGeom.mjGEOM_SPHERE),
                           "ellipsoid": int(mj.mjtGeom.mjGEOM_ELLIPSOID)}
        self.fast = False
        try:
            self._setup_fast()
            self.fast = self._verify()
        except Exception:  # any surprise in the binding layout: slow but safe
            self.fast = False
        self.mode = "vectorised" if self.fast else "per-geom"

    # -- templates
    def _init(self, g, kind: str, size=(0.0, 0.0, 0.0), pos=(0.0, 0.0, 0.0),
              mat=(1, 0, 0, 0, 1, 0, 0, 0, 1), rgba=(1.0, 1.0, 1.0, 0.5)) -> None:
        """``mjv_initGeom`` plus the fields it leaves unset (as MuJoCo's own decor geoms)."""
        mj = self.mj
        mj.mjv_initGeom(g, self.kind_types[kind], np.asarray(size, float),
                        np.asarray(pos, float), np.asarray(mat, float).ravel(),
                        np.asarray(rgba, np.float32))
        g.objtype = int(mj.mjtObj.mjOBJ_UNKNOWN)
        g.objid, g.segid, g.category = -1, -1, int(mj.mjtCatBit.mjCAT_DECOR)
        g.camdist, g.modelrbound = 0.0, 0.0
        g.emission = EMISSION[kind]
        g.specular, g.castshadow, g.transparent = 0.0, 0, 1

    def _setup_fast(self) -> None:
        g0, g1 = self.geoms[0], self.geoms[1]
        addr = lambda a: a.__array_interface__["data"][0]  # noqa: E731
        stride = addr(g1.size) - addr(g0.size)
        # probe the int fields with magic values to find where the struct starts
        probe = self.geoms[self.maxgeom - 3]  # a full struct follows it
        saved = {}
        magic = {"dataid": 0x1A2B3C01, "objid": 0x1A2B3C02, "segid": 0x1A2B3C03,
                 "matid": 0x1A2B3C04, "texid": 0x1A2B3C05}
        for f, v in magic.items():
            saved[f] = getattr(probe, f)
            setattr(probe, f, v)
        base = addr(probe.size)
        window = np.frombuffer((ctypes.c_uint8 * (2 * stride)).from_address(base - stride),
                               dtype=np.uint8).copy()
        ints = window[:(len(window) // 4) * 4].view(np.int32)
        found = []
        for v in magic.values():
            hits = np.nonzero(ints == v)[0]
            if hits.size != 1:
                raise RuntimeError("layout probe failed")
            found.append(int(hits[0]) * 4 - stride)  # offset relative to size
        for f, v in saved.items():
            setattr(probe, f, v)
        rel_start = min(found) - 4  # 'type' precedes 'dataid' (mjvisualize.h)
        start0 = addr(g0.size) + rel_start
        mem = (ctypes.c_uint8 * (stride * self.maxgeom)).from_address(start0)
        self.raw = np.frombuffer(mem, dtype=np.uint8).reshape(self.maxgeom, stride)

        def view(field: str, count: int) -> np.ndarray:
            off = addr(getattr(g0, field)) - start0
            return self.raw[:, off:off + 4 * count].view(np.float32)

        self.v_size, self.v_pos = view("size", 3), view("pos", 3)
        self.v_mat, self.v_rgba = view("mat", 9), view("rgba", 4)
        # templates made by mjv_initGeom in scratch slots at the end of the buffer
        for j, kind in enumerate(self.kind_types):
            slot = self.maxgeom - 1 - j
            self._init(self.geoms[slot], kind)
            self.kinds[kind] = self.raw[slot].copy()
        self.maxgeom -= len(self.kind_types)  # keep the scratch slots out of use

    def _verify(self) -> bool:
        """Fast path vs mjv_connector / mjv_initGeom, every exposed field."""
        mj = self.mj
        rng = np.random.default_rng(0)
        a, b = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
        pos, mat, L = _segments(a, b)
        size = np.column_stack([np.full(3, 2.0), np.full(3, 2.0), L])
        rgba = rng.uniform(size=(3, 4))
        k0 = self.maxgeom - 8
        self._write_fast("line", k0, pos, mat, size, rgba)
        ok = True
        for j in range(3):
            ref = self.geoms[k0 + 4]
            self._init(ref, "line")
            mj.mjv_connector(ref, self.kind_types["line"], 2.0, a[j], b[j])
            ref.rgba[:] = rgba[j]
            ok &= _same_geom(self.geoms[k0 + j], ref)
        eye = np.tile(np.eye(3).ravel(), (3, 1))
        sizes = rng.uniform(0.1, 1.0, size=(3, 3))
        for kind in self.kind_types:
            if kind == "line":
                continue
            sz = np.repeat(sizes[:, :1], 3, axis=1) if kind == "sphere" else sizes
            self._write_fast(kind, k0, a, eye, sz, rgba)
            for j in range(3):
                ref = self.geoms[k0 + 4]
                self._init(ref, kind, sz[j], a[j], eye[j], rgba[j])
                ok &= _same_geom(self.geoms[k0 + j], ref)
        return bool(ok)

    # -- writing
    def _write_fast(self, kind, k0, pos, mat, size, rgba) -> None:
        k1 = k0 + len(pos)
        self.raw[k0:k1] = self.kinds[kind]
        self.v_pos[k0:k1] = pos
        self.v_mat[k0:k1] = mat
        self.v_size[k0:k1] = size
        self.v_rgba[k0:k1] = rgba

    def _write_slow(self, kind, k0, pos, mat, size, rgba) -> None:
        for j in range(len(pos)):
            self._init(self.geoms[k0 + j], kind, size[j], pos[j], mat[j], rgba[j])

    def add(self, kind: str, pos, mat, size, rgba) -> None:
        """Append ``len(pos)`` geoms of ``kind`` ("line", "sphere", "ellipsoid") to the scene.

        ``pos`` (k, 3), ``mat`` (k, 9) row-major, ``size`` (k, 3), ``rgba`` (k, 4); geoms beyond
        the scene's ``maxgeom`` are dropped.
        """
        n = len(pos)
        if n == 0:
            return
        k0 = self.scene.ngeom
        n = min(n, self.maxgeom - k0)
        if n <= 0:
            return
        (self._write_fast if self.fast else self._write_slow)(kind, k0, pos[:n], mat[:n],
                                                               size[:n], rgba[:n])
        self.scene.ngeom = k0 + n


def _same_geom(g, ref) -> bool:
    for f in _SCALAR_FIELDS:
        a, b = getattr(g, f), getattr(ref, f)
        if isinstance(a, float) or isinstance(b, float):
            if not math.isclose(float(a), float(b), rel_tol=1e-5, abs_tol=1e-6):
                return False
        elif a != b:
            return False
    for f in _ARRAY_FIELDS:
        if not np.allclose(getattr(g, f), getattr(ref, f), rtol=1e-5, atol=1e-5):
            return False
    return True


def draw_overlays(writer: GeomWriter, plan: Plan, k: int, scratch: dict) -> None:
    """Trails, edges and flashes of frame ``k``."""
    P = plan.world[k]  # (N, 3)
    N, r = plan.N, plan.r
    if len(plan.edges):
        e = plan.edges
        pos, mat, L = _segments(P[e[:, 0]], P[e[:, 1]])
        size = scratch["edge_size"]
        size[:, 2] = L
        writer.add("line", pos, mat, size, scratch["edge_rgba"])
    if plan.n_seg:
        t = plan.t[k]
        jb = min(int(math.floor(t / plan.delta + 1e-9)), len(plan.grid_t) - 1)
        ja = max(0, int(math.ceil((t - plan.trail_sim) / plan.delta - 1e-9)))
        if jb > ja:
            sl = slice(ja, jb)
            pos = plan.seg_pos[sl].reshape(-1, 3)
            mat = plan.seg_mat[sl].reshape(-1, 9)
            L = plan.seg_len[sl].reshape(-1)
            mid = plan.grid_t[sl] + plan.delta / 2
            fade = np.clip(1 - (t - mid) / plan.trail_sim, 0, 1) * TRAIL_ALPHA  # (W,)
            rgba = np.empty((jb - ja, N, 4))
            rgba[..., :3] = plan.scene.colors[:, :3]
            rgba[..., 3] = fade[:, None]
            size = np.empty((len(L), 3))
            size[:, :2] = scratch["trail_width"]
            size[:, 2] = L
            writer.add("line", pos, mat, size, rgba.reshape(-1, 4))
        head, hmat, hL = _segments(plan.grid[jb], P)
        size = np.empty((N, 3))
        size[:, :2] = scratch["trail_width"]
        size[:, 2] = hL
        rgba = scratch["head_rgba"]
        writer.add("line", head, hmat, size, rgba)
    if plan.every_step:
        writer.add("ellipsoid", P, scratch["eye"], scratch["glow_size"], scratch["glow_rgba"])
    else:
        a = plan.flash[k]
        on = np.nonzero(a > 0)[0]
        if on.size:
            # a flat glowing disc around the robot (the sphere pokes out of it), growing and
            # fading over the flash
            size = np.empty((on.size, 3))
            size[:, :2] = ((1.7 + 1.3 * (1 - a[on])) * r)[:, None]
            size[:, 2] = 0.3 * r
            rgba = np.empty((on.size, 4))
            rgba[:, :3] = FLASH_RGB
            rgba[:, 3] = 0.9 * a[on]
            writer.add("ellipsoid", P[on], scratch["eye"][:on.size], size, rgba)


def make_scratch(plan: Plan, width: int) -> dict:
    N, r = plan.N, plan.r
    lw = max(1.0, width / 640.0)
    head = np.empty((N, 4))
    head[:, :3] = plan.scene.colors[:, :3]
    head[:, 3] = TRAIL_ALPHA
    glow = np.empty((N, 4))
    glow[:, :3] = FLASH_RGB
    glow[:, 3] = GLOW_ALPHA
    edge_size = np.empty((len(plan.edges), 3))
    edge_size[:, :2] = 1.5 * lw
    return {"edge_size": edge_size, "edge_rgba": np.tile(EDGE_RGBA, (len(plan.edges), 1)),
            "trail_width": 2.0 * lw, "head_rgba": head, "eye": np.tile(np.eye(3).ravel(), (N, 1)),
            "glow_size": np.tile((1.6 * r, 1.6 * r, 0.3 * r), (N, 1)), "glow_rgba": glow}



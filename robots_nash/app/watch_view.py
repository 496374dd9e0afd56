"""What ``robots-nash watch`` draws in 2-D over MuJoCo's passive viewer: the live plots with
readable ticks, the robots' numbers, and where the key help goes.

* **Ticks.** :func:`mujoco.mjr_figure` labels ``gridsize`` evenly spaced ticks of the figure's
  range with one printf format per axis (``xformat`` / ``yformat``; MuJoCo's defaults
  ``%.0f`` / ``%.2g`` give ``2.5e+02``), then drops trailing zeros after a decimal point. It
  also widens every y range to multiples of ``10 ** floor(log10(span))`` (its "decimal
  bounds"). :func:`axis_ticks` chooses a range that this widening leaves as it is (integer y
  data: the error's exponent, broadcast counts), a tick count that puts every tick on a round
  number, and a format that prints exactly those numbers (``250``, ``0.001``, ``100000``) or,
  for the log axis, powers of ten (``10^-3``). :func:`tick_text` is MuJoCo's label text,
  computed here the same way, for the tests and the docs.
* **Robot numbers.** :func:`add_robot_labels` appends one ``mjGEOM_LABEL`` geom per robot to a
  scene, beside the robot (up and right by 1.3 radii): ``mjr_render`` draws a geom's
  ``label`` in white with a dark shadow at its position.
* **Help placement.** :func:`help_spot` picks, among the bottom corners, the left edge and the
  bottom centre, the place whose text box covers the fewest robots now, then the fewest targets
  and NE ghosts (in the pixels of the fixed ``top`` camera), so the box is not drawn over them.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["HELP_SPOTS", "LABEL_OFFSET", "add_robot_labels", "axis_ticks", "box_size_px", "help_spot",
           "mj_figures", "mujoco_y_range", "tick_text", "top_pixels"]

#: Where the key help may go (``mjtGridPos`` names), in order of preference: never top left
#: (the HUD) or top right (the plots).
HELP_SPOTS = ("mjGRID_BOTTOMRIGHT", "mjGRID_BOTTOMLEFT", "mjGRID_LEFT", "mjGRID_BOTTOM")
#: A robot's number sits this many robot radii up and right of its centre.
LABEL_OFFSET = 1.3
_MAX_INTERVALS = 5
#: Pixel size of MuJoCo's normal font at font scale 100 (the viewer's at about 96 dpi): line
#: pitch of an ``mjr_overlay`` box and mean character width, measured on its screenshots.
_LINE_PX, _CHAR_PX = 23.0, 7.5


# ---- ticks ----------------------------------------------------------------------------------------
def mujoco_y_range(lo: float, hi: float) -> tuple[float, float]:
    """The y range ``mjr_figure`` draws for data range ``[lo, hi]``: both ends moved out to
    multiples of ``10 ** floor(log10(hi - lo))`` (a span below 1e-5 is first widened to 1e-5)."""
    if hi - lo < 1e-5:
        pad = 0.5 * (1e-5 - (hi - lo))
        lo, hi = lo - pad, hi + pad
    power = 10.0 ** math.floor(math.log10(hi - lo))
    return math.floor(lo / power) * power, math.ceil(hi / power) * power


def _round_step(span: float) -> float:
    """The smallest of 1, 2, 2.5, 5 x 10^k that cuts ``span`` into at most ``_MAX_INTERVALS``."""
    raw = span / _MAX_INTERVALS
    p = 10.0 ** math.floor(math.log10(raw))
    return next(f * p for f in (1.0, 2.0, 2.5, 5.0, 10.0) if f * p >= raw * (1 - 1e-9))


def _decimals(step: float) -> int:
    """Digits after the point that print every multiple of ``step`` exactly."""
    return next((d for d in range(12) if abs(step * 10**d - round(step * 10**d)) < 1e-6), 12)


def _is_round(step: float, integer: bool) -> bool:
    """Whether ``step`` is 1, 2, 2.5 or 5 x 10^k (and, if ``integer``, a whole number)."""
    if step <= 0 or (integer and (step < 1 or step != round(step))):
        return False
    mant = step / 10.0 ** math.floor(math.log10(step) + 1e-12)
    return any(abs(mant - f) < 1e-9 for f in (1.0, 2.0, 2.5, 5.0, 10.0))


def _integer_axis(lo: float, hi: float, integer_ticks: bool) -> tuple[float, float, int]:
    """A y range of integers that ``mjr_figure`` keeps as given, and a tick count (3 to 6) that
    puts every tick on a round number (if ``integer_ticks``, on an integer)."""
    lo, hi = float(math.floor(lo)), float(math.ceil(hi))
    hi = max(hi, lo + 1)
    for _ in range(40):  # each round widens by one decimal unit; it settles in a few
        lo, hi = mujoco_y_range(lo, hi)
        k = next((k for k in (5, 4, 3, 2) if _is_round((hi - lo) / k, integer_ticks)), None)
        if k is None and integer_ticks:  # exponents: any whole step reads well (10^-8, 10^-5, 10^-2)
            k = next((k for k in (5, 4, 3, 2) if (hi - lo) % k == 0), None)
        if k is not None:
            return lo, hi, k + 1
        hi += 10.0 ** math.floor(math.log10(hi - lo))  # e.g. 0..700 -> 0..800: four steps of 200
    return lo, hi, 2


def axis_ticks(lo: float, hi: float, *, mujoco_y: bool = False, power: bool = False
               ) -> tuple[float, float, int, str]:
    """A figure axis for data in ``[lo, hi]``: ``(range lo, range hi, tick count, printf format)``.

    Parameters
    ----------
    lo, hi : float
        The data range (any order of magnitude; ``hi <= lo`` is widened).
    mujoco_y : bool
        The axis is a y axis, which ``mjr_figure`` widens to its decimal bounds
        (:func:`mujoco_y_range`): the range is of integers and already so widened, so what is
        drawn is what was asked for (the y data must be integers: counts, exponents).
    power : bool
        The values are base-10 exponents: labels read ``10^k`` (``mujoco_y`` ranges of integers
        put every tick on an integer).

    Returns
    -------
    tuple
        ``(lo, hi, n, fmt)``: ticks at ``lo + (hi - lo) * i / (n - 1)``, labelled ``fmt % tick``.
    """
    lo, hi = float(lo), float(hi)
    if mujoco_y:
        lo, hi, n = _integer_axis(lo, hi, power)
        step = (hi - lo) / (n - 1)
    else:
        if not hi > lo:
            hi = lo + 1.0
        step = _round_step(hi - lo)
        lo, hi = math.floor(lo / step + 1e-9) * step, math.ceil(hi / step - 1e-9) * step
        n = int(round((hi - lo) / step)) + 1
    fmt = "10^%.0f" if power else f"%.{_decimals(step)}f"
    return lo, hi, n, fmt


def tick_text(fmt: str, value: float) -> str:
    """The tick label ``mjr_figure`` prints for ``value`` with format ``fmt``: ``fmt % value`` (of
    the single-precision value), trailing zeros after a decimal point dropped, and the point too
    when nothing follows it."""
    txt = fmt % float(np.float32(value))
    i = len(txt)
    while i > 0 and txt[i - 1] == "0":
        i -= 1
    if i <= 1 or i == len(txt):
        return txt
    if txt[i - 1] == ".":
        return txt[:i - 1]
    j = i - 1
    while j >= 0 and txt[j].isdigit():
        j -= 1
    return txt[:i] if j >= 0 and txt[j] == "." else txt


def mj_figures(mujoco, figures, viewport) -> list:
    """(rect, MjvFigure) pairs of the live plots ``figures`` ((title, points (P, 2), y is an
    exponent) triples), stacked on the right edge of ``viewport`` (an ``MjrRect``), each with
    the axes of :func:`axis_ticks` (x: simulated time, s; y: integers)."""
    out = []
    w, h = max(int(viewport.width * 0.28), 120), max(int(viewport.height * 0.22), 90)
    for k, (title, pts, power) in enumerate(figures):
        fig = mujoco.MjvFigure()
        mujoco.mjv_defaultFigure(fig)
        fig.title = title
        fig.flg_extend = 0
        fig.figurergba[:] = (0.1, 0.1, 0.12, 0.65)
        fig.linergb[0] = (1.0, 0.85, 0.15) if k else (0.45, 0.8, 1.0)
        pts = np.asarray(pts, float).reshape(-1, 2)
        n = len(pts)
        fig.linepnt[0] = n
        if n:
            fig.linedata[0, 0:2 * n:2] = pts[:, 0]
            fig.linedata[0, 1:2 * n:2] = pts[:, 1]
        x0, x1 = (pts[:, 0].min(), pts[:, 0].max()) if n else (0.0, 1.0)
        y0, y1 = (pts[:, 1].min(), pts[:, 1].max()) if n else (0.0, 1.0)
        xl, xh, xn, xf = axis_ticks(x0, x1)
        yl, yh, yn, yf = axis_ticks(y0, y1, mujoco_y=True, power=power)
        fig.range[0] = (xl, xh)
        fig.range[1] = (yl, yh)
        fig.gridsize = [xn, yn]
        fig.xformat, fig.yformat = xf, yf
        rect = mujoco.MjrRect(viewport.left + viewport.width - w, viewport.bottom + viewport.height - (k + 1) * h,
                              w, h)
        out.append((rect, fig))
    return out


# ---- robot numbers -------------------------------------------------------------------------------
def add_robot_labels(mujoco, scn, world: np.ndarray, radius_m: float) -> int:
    """Append to ``scn`` one ``mjGEOM_LABEL`` geom per robot, labelled with its index, at
    ``world`` (N, 3) m shifted up and right by ``LABEL_OFFSET`` radii; returns the labels added
    (fewer if the scene is full)."""
    world = np.asarray(world, float).reshape(-1, 3)
    shift = np.array([LABEL_OFFSET * radius_m, LABEL_OFFSET * radius_m, radius_m])
    eye, zero = np.eye(3).ravel(), np.zeros(3)
    rgba = np.ones(4, dtype=np.float32)
    added = 0
    for i, p in enumerate(world):
        if scn.ngeom >= scn.maxgeom:
            break
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LABEL, zero, p + shift, eye, rgba)
        g.label = str(i)
        scn.ngeom += 1
        added += 1
    return added


# ---- help placement ------------------------------------------------------------------------------
def top_pixels(world: np.ndarray, center_m, half_m: float, width: int, height: int) -> np.ndarray:
    """Pixel (column, row from the top) of world points (P, 3) m in the fixed orthographic ``top``
    camera, whose view is ``2 * half_m`` m high, centred on ``center_m``, in a ``width`` x
    ``height`` viewport."""
    px = height / (2.0 * half_m)
    w = np.asarray(world, float).reshape(-1, 3)
    return np.column_stack([width / 2 + (w[:, 0] - center_m[0]) * px, height / 2 - (w[:, 1] - center_m[1]) * px])


def box_size_px(left: str, right: str) -> tuple[float, float]:
    """Estimated (width, height) in pixels of an ``mjr_overlay`` box of these two columns."""
    rows = max(left.count("\n"), right.count("\n")) + 1
    chars = max(map(len, left.split("\n"))) + max(map(len, right.split("\n"))) + 4
    return chars * _CHAR_PX, rows * _LINE_PX + 8


def _spot_rect(spot: str, box: tuple[float, float], width: int, height: int) -> tuple[float, float, float, float]:
    """(left, top, right, bottom) pixels of a box of size ``box`` at grid position ``spot``."""
    bw, bh = box
    x0 = 0.0 if spot in ("mjGRID_BOTTOMLEFT", "mjGRID_LEFT") else (width - bw) / 2 if spot == "mjGRID_BOTTOM" \
        else width - bw
    y0 = (height - bh) / 2 if spot == "mjGRID_LEFT" else height - bh
    return x0, y0, x0 + bw, y0 + bh


def help_spot(pixels: np.ndarray, box: tuple[float, float], width: int, height: int, margin: float = 0.0,
              markers: np.ndarray | None = None) -> str:
    """The :data:`HELP_SPOTS` entry whose box (``box`` pixels, see :func:`box_size_px`) covers the
    fewest of the robots at ``pixels`` (P, 2) (column, row), each grown by ``margin`` pixels, then
    the fewest ``markers`` (Q, 2) (targets, NE ghosts); the first of :data:`HELP_SPOTS` on a tie."""
    robots = np.asarray(pixels, float).reshape(-1, 2)
    others = np.zeros((0, 2)) if markers is None else np.asarray(markers, float).reshape(-1, 2)

    def covered(spot, p):
        x0, y0, x1, y1 = _spot_rect(spot, box, width, height)
        return int(np.sum((p[:, 0] > x0 - margin) & (p[:, 0] < x1 + margin)
                          & (p[:, 1] > y0 - margin) & (p[:, 1] < y1 + margin)))

    return min(HELP_SPOTS, key=lambda s: (covered(s, robots), covered(s, others), HELP_SPOTS.index(s)))

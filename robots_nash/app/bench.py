"""Benchmarks: the simulation loop against the physics limit, and video export.

Every number in one table comes from one run on one machine. On a shared machine the load
changes while the benchmark runs, so a single timing per rate can move a ratio by half its
value (full/raw at N = 5 has read 96 % and then 155 % for the same code). Hence:

* every loop rate is measured ``repeats`` times (5 by default), *interleaved*: in each repeat
  raw ``mj_step``, baseline, full loop, ideal loop, substeps and faults of one cell are
  measured back to back, then the next repeat starts, so a load change hits all of them alike;
* each ratio (full/raw, full cost/baseline, substeps/raw, faults/perfect) is computed within
  each repeat; the table reports the median over repeats and its min–max spread, and flags a
  ratio whose spread crosses its target (:data:`TARGETS`);
* one measurement is the difference between a run of ``s`` and one of ``3 s`` steps, which
  cancels setup costs (scene compilation, graph norms, record allocation); ``s`` is calibrated
  per function and cell so that the difference takes about :data:`MEASURE_S` seconds;
* the load average (``os.getloadavg``) is recorded at the start and at the end.
"""
from __future__ import annotations

import math
import os
import platform
import time
from dataclasses import dataclass, field

import numpy as np

from ..model import graphs
from ..model.communication import DynamicEvent
from ..model.games import CoverageGame
from ..model.network import Faults
from ..model.topology import Proximity
from ..sim.plant import IdealPlant
from ..sim.simulation import simulate

__all__ = ["DT", "FAULTS_MAX_AGENTS", "LoopRow", "MEASURE_ORDER", "MEASURE_S", "PROXIMITY_RADIUS_M", "RATES",
           "RATIOS", "REPEATS", "TARGETS", "coverage_game", "fit_exponent", "loop_row", "make_graph", "proximity_row",
           "ratio_flag", "run_bench", "to_markdown"]

DT = 0.01
REPEATS = 5
#: Above this many robots the faulty loop (per-link values, O(E N n) per broadcast) is not measured.
FAULTS_MAX_AGENTS = 500
#: seconds of work in the differenced part of one measurement (the 3 s-step run minus the s-step run)
MEASURE_S = 0.2
#: the rates of one cell
RATES = ("raw_mj_step", "baseline", "full_loop", "ideal_loop", "full_loop_substeps", "faulty_loop")
#: the order they are measured in within a repeat: the two rates of a ratio next to each other
#: (baseline, which has to share full_loop with raw and faults, one apart)
MEASURE_ORDER = ("ideal_loop", "full_loop_substeps", "raw_mj_step", "full_loop", "faulty_loop", "baseline")
#: ratio name -> (numerator, denominator); each is computed within a repeat
RATIOS = {"full_vs_raw": ("full_loop", "raw_mj_step"), "full_cost_vs_baseline": ("baseline", "full_loop"),
          "substeps_vs_raw": ("full_loop_substeps", "raw_mj_step"), "faulty_vs_full": ("faulty_loop", "full_loop")}
#: ratio name -> list of (smallest N, largest N, ">=" or "<=", bound): the README's targets
TARGETS = {"full_vs_raw": [(5, 5, ">=", 0.30), (500, math.inf, ">=", 0.60)],
           "full_cost_vs_baseline": [(100, math.inf, "<=", 1.5)]}


def _median(xs) -> float:
    return float(np.median(np.asarray(xs, dtype=float)))


@dataclass
class LoopRow:
    """Rates (steps/s) for one (N, graph) cell: medians over ``repeats`` interleaved repeats.

    ``samples`` holds every repeat's rate of each of :data:`RATES`; the ratios are medians of
    the per-repeat ratios (not ratios of medians), ``range_of`` gives their min and max.
    """

    n_agents: int
    graph: str
    raw_mj_step: float
    baseline: float
    full_loop: float
    ideal_loop: float
    substeps: int = 5
    full_loop_substeps: float = float("nan")
    faulty_loop: float = float("nan")
    samples: dict[str, list[float]] = field(default_factory=dict)
    steps: dict[str, int] = field(default_factory=dict)

    @classmethod
    def from_samples(cls, n: int, graph: str, samples: dict[str, list[float]], substeps: int = 5,
                     steps: dict[str, int] | None = None) -> LoopRow:
        return cls(n, graph, *(_median(samples[k]) for k in RATES[:4]), substeps,
                   _median(samples["full_loop_substeps"]), _median(samples["faulty_loop"]),
                   {k: [float(v) for v in samples[k]] for k in RATES}, dict(steps or {}))

    @property
    def repeats(self) -> int:
        return len(self.samples.get("full_loop", ()))

    def ratio_samples(self, name: str) -> list[float]:
        """The ratio ``name`` (a key of :data:`RATIOS`) in each repeat."""
        num, den = RATIOS[name]
        if not self.samples:  # built from single rates
            return [getattr(self, num) / getattr(self, den)]
        return [a / b for a, b in zip(self.samples[num], self.samples[den])]

    def range_of(self, name: str) -> list[float]:
        """[min, max] over repeats of a rate (:data:`RATES`) or a ratio (:data:`RATIOS`)."""
        xs = self.ratio_samples(name) if name in RATIOS else self.samples.get(name) or [getattr(self, name)]
        return [float(min(xs)), float(max(xs))]

    @property
    def faulty_vs_full(self) -> float:
        """Full loop with 10 % loss and 5 steps of delay over the perfect network's."""
        return _median(self.ratio_samples("faulty_vs_full"))

    @property
    def full_vs_raw(self) -> float:
        return _median(self.ratio_samples("full_vs_raw"))

    @property
    def substeps_vs_raw(self) -> float:
        """Physics steps/s of the loop with the controller every ``substeps`` physics steps."""
        return _median(self.ratio_samples("substeps_vs_raw"))

    @property
    def full_cost_vs_baseline(self) -> float:
        """Per-step cost of the full loop over the (mj_step + one consensus pass) baseline."""
        return _median(self.ratio_samples("full_cost_vs_baseline"))

    def to_json(self) -> dict:
        """Plain JSON: medians under the rate and ratio names, spreads as ``<name>_range``."""
        out = {"n_agents": self.n_agents, "graph": self.graph, "substeps": self.substeps,
               "repeats": self.repeats}
        for k in RATES:
            out[k] = getattr(self, k)
            out[k + "_range"] = self.range_of(k)
        for k in RATIOS:
            out[k] = getattr(self, k)
            out[k + "_range"] = self.range_of(k)
        out["flags"] = {k: f for k in RATIOS if (f := ratio_flag(k, self.n_agents, self.range_of(k)))}
        out["samples"] = self.samples
        out["steps"] = self.steps
        return out


def ratio_flag(name: str, n: int, spread) -> str:
    """"" when the ratio's whole spread meets its target at this N (or it has none there);
    "spread crosses target" when the target lies inside [min, max]; "misses target" when the
    whole spread is on the wrong side."""
    lo, hi = spread
    for n_lo, n_hi, op, bound in TARGETS.get(name, ()):
        if not n_lo <= n <= n_hi:
            continue
        ok_lo, ok_hi = (lo >= bound, hi >= bound) if op == ">=" else (lo <= bound, hi <= bound)
        if ok_lo and ok_hi:
            return ""
        return "spread crosses target" if ok_lo or ok_hi else "misses target"
    return ""


def coverage_game(n: int, seed: int = 0) -> CoverageGame:
    """A random coverage game of ``n`` robots in a box of side ~ sqrt(n) metres."""
    rng = np.random.default_rng(seed)
    side = max(2.0, np.sqrt(n))
    return CoverageGame(targets=rng.uniform(-side, side, (n, 2)), beta=rng.uniform(0.2, 1.0, n),
                        gamma=1.0, kappa=1.0, x0=rng.uniform(-side, side, (n, 2)))


def make_graph(kind: str, n: int, seed: int = 0) -> graphs.Graph:
    """``ring(n)``, or Erdos-Renyi with mean degree 4 (up to 500 agents, as in earlier tables) and
    ``2 ln n`` above (mean degree 4 is almost never connected there: P ~ exp(-n e^-4))."""
    if kind == "ring":
        return graphs.ring(n)
    return graphs.random_connected(n, min(1.0, (4.0 if n <= 500 else 2.0 * math.log(n)) / n), seed=seed)


def _pair(fn, s: int) -> tuple[float, float]:
    """Seconds of ``fn(s)`` and of ``fn(3 s)``, back to back."""
    t0 = time.perf_counter()
    fn(s)
    t1 = time.perf_counter()
    fn(3 * s)
    return t1 - t0, time.perf_counter() - t1


def _rate(fn, s: int) -> float:
    """Steps/s of ``fn`` from one measurement: 2 s / (time of 3 s steps - time of s steps).

    The difference cancels per-call setup. When noise exceeds the difference (only for the
    tiny quick-mode runs), the plain rate of the longer run, setup included, is returned.
    """
    t1, t3 = _pair(fn, s)
    dt = t3 - t1
    if dt <= 0:
        return 3 * s / t3
    return 2 * s / dt


def _calibrate(fn, start: int, target_s: float, max_steps: int = 10**6) -> int:
    """Steps ``s`` such that the differenced part of one measurement (2 s steps) takes about
    ``target_s`` seconds; also warms ``fn`` (compilation, caches, first-touch pages)."""
    fn(start)
    s = start
    while True:
        t1, t3 = _pair(fn, s)
        d = t3 - t1
        if d >= target_s / 4 or s >= max_steps:
            break
        s = min(max_steps, 4 * s if d <= 0 else max(2 * s, math.ceil(s * target_s / (4 * d))))
    per_step = d / (2 * s) if d > 0 else t3 / (3 * s)
    return int(min(max_steps, max(start, math.ceil(target_s / (2 * per_step)))))


def loop_row(n: int, graph_kind: str, steps: int | None = None, repeats: int = REPEATS,
             measure_s: float = MEASURE_S) -> LoopRow:
    """One cell, ``repeats`` interleaved repeats of every rate in :data:`RATES`.

    ``steps`` fixes the loop's step count ``s`` of a measurement (raw mj_step: 10 s) and skips
    the calibration (quick mode); ``None`` calibrates each function to ``measure_s``. Within a
    repeat the rates are measured back to back (:data:`MEASURE_ORDER`: the two rates of each
    ratio adjacent or one apart), in reverse order every other repeat, so a load change (or a
    drift) touches all of them alike.
    """
    import mujoco

    from ..physics.mujoco_plant import MuJoCoPlant

    game, G = coverage_game(n), make_graph(graph_kind, n)
    G.summary()  # warm the cached norms
    plant = MuJoCoPlant.build(n, 2, timestep_s=DT, targets=game.targets)
    m, d = plant.model, plant.data

    def raw(k):
        mujoco.mj_step(m, d, k)

    L = G.laplacian_sparse
    Xhat = np.random.default_rng(1).normal(size=(n, n * 2))

    def baseline(k):
        for _ in range(k):
            mujoco.mj_step(m, d)
            L @ Xhat

    # recording as in a long run: positions every step, estimate snapshots every 100 steps
    def full(k, faults=None):
        rec = simulate(game, G, k=3, alpha=3, scheme=DynamicEvent(), duration_s=k * DT, dt_s=DT, plant=plant,
                       raise_on_divergence=False, estimate_frames=max(2, k // 100), faults=faults)
        if rec.meta["python_hooks"]:
            raise RuntimeError(f"the benchmark expected no Python hooks, got {rec.meta['python_hooks']}")

    def full_faulty(k):
        full(k, Faults(loss=0.1, delay_steps=5, seed=1))

    def ideal(k):
        simulate(game, G, k=3, alpha=3, scheme=DynamicEvent(), duration_s=k * DT, dt_s=DT,
                 plant=IdealPlant(n, 2), raise_on_divergence=False, estimate_frames=max(2, k // 100))

    sub = 5
    plant_sub = MuJoCoPlant.build(n, 2, timestep_s=DT / sub, targets=game.targets)

    def full_sub(k):
        simulate(game, G, k=3, alpha=3, scheme=DynamicEvent(), duration_s=k * DT, dt_s=DT, plant=plant_sub,
                 raise_on_divergence=False, estimate_frames=max(2, k // 100))

    fns = {"raw_mj_step": raw, "baseline": baseline, "full_loop": full, "ideal_loop": ideal,
           "full_loop_substeps": full_sub, "faulty_loop": full_faulty}
    if n > FAULTS_MAX_AGENTS:  # O(E N n) per broadcast: minutes per measurement at this size
        del fns["faulty_loop"]
    scale = {"full_loop_substeps": sub}  # physics steps per controller step
    if steps is None:
        s = {k: _calibrate(f, 200 if k == "raw_mj_step" else 20, measure_s) for k, f in fns.items()}
    else:
        s = {k: 10 * steps if k == "raw_mj_step" else steps for k in fns}
        for k, f in fns.items():
            f(max(1, s[k] // 10))  # warm caches, compile
    samples: dict[str, list[float]] = {k: [] for k in RATES}
    for i in range(repeats):
        for k in (MEASURE_ORDER if i % 2 == 0 else MEASURE_ORDER[::-1]):
            samples[k].append(scale.get(k, 1) * _rate(fns[k], s[k]) if k in fns else float("nan"))
    return LoopRow.from_samples(n, graph_kind, samples, sub, s)


#: The bench's radio range (m): mean degree about 4-5 at t = 0 in :func:`coverage_game`'s box (density 1/4 per m^2).
PROXIMITY_RADIUS_M = 2.5


def proximity_row(n: int, steps: int | None = None, repeats: int = REPEATS, measure_s: float = MEASURE_S,
                  start: str = "near") -> dict:
    """The full loop on a proximity graph (radius :data:`PROXIMITY_RADIUS_M`, break at 1.1 x) against
    the same loop on that graph's t = 0 edge set held fixed, interleaved as :func:`loop_row`.

    ``start = "ne"``: the robots start at rest on the NE with true estimates, so the edge set is
    re-evaluated every step but never changes: the ratio is the cost of the update itself.
    ``start = "near"``: they start near their targets (0.5 m normal noise) with true estimates and
    move; the graph follows them, and the ratio also holds what the change does to the algorithm
    (the cost of a broadcast grows with the edges; more event-triggered broadcasts; handshakes).
    Also reported: the edges at t = 0, at most and at the end, changes per simulated second,
    broadcasts of both runs and the handshakes (of one run of the calibrated length).
    """
    from ..model.nash import solve_nash
    from ..physics.mujoco_plant import MuJoCoPlant

    game = coverage_game(n)
    if start == "ne":
        x0 = solve_nash(game).x
    else:
        x0 = game.targets + np.random.default_rng(9).normal(0.0, 0.5, game.targets.shape)
    topo = Proximity(n, PROXIMITY_RADIUS_M, 1.1 * PROXIMITY_RADIUS_M)
    plant = MuJoCoPlant.build(n, 2, timestep_s=DT, targets=game.targets)
    plant.reset(x0, np.zeros((n, 2)))
    G0 = topo.initial_graph(np.asarray(plant.compiled_form(DT).P))
    G0.summary()
    last = {}

    def loop(graph, key):
        def f(k):
            last[key] = simulate(game, graph, k=3, alpha=3, scheme=DynamicEvent(), duration_s=k * DT, dt_s=DT,
                                 plant=plant, raise_on_divergence=False, estimate_frames=max(2, k // 100), x0=x0,
                                 estimates0="true")
        return f

    fns = {"fixed_loop": loop(G0, "fixed"), "proximity_loop": loop(topo, "proximity")}
    if steps is None:
        s = {k: _calibrate(f, 20, measure_s) for k, f in fns.items()}
    else:
        s = {k: steps for k in fns}
        for f in fns.values():
            f(max(1, steps // 10))
    samples: dict[str, list[float]] = {k: [] for k in fns}
    order = list(fns)
    for i in range(repeats):
        for k in (order if i % 2 == 0 else order[::-1]):
            samples[k].append(_rate(fns[k], s[k]))
    k_end = s["proximity_loop"]
    fns["proximity_loop"](k_end)
    fns["fixed_loop"](k_end)
    log = last["proximity"].topology
    sizes = [seg[2].size for seg in log.segments()]
    ratio = [b / a for a, b in zip(samples["fixed_loop"], samples["proximity_loop"])]
    return {"n_agents": n, "start": start, "radius_m": PROXIMITY_RADIUS_M, "edges_t0": sizes[0],
            "edges_max": max(sizes),
            "edges_end": sizes[-1], "changes_per_s": log.graph_changes / (k_end * DT),
            "broadcasts_fixed": int(last["fixed"].events.agents.size),
            "broadcasts_proximity": int(last["proximity"].events.agents.size), "handshakes": log.handshakes,
            "steps": s, "repeats": repeats, **{k: _median(v) for k, v in samples.items()},
            **{k + "_range": [min(v), max(v)] for k, v in samples.items()},
            "cost_vs_fixed": 1.0 / _median(ratio), "cost_vs_fixed_range": [1.0 / max(ratio), 1.0 / min(ratio)],
            "samples": samples}


def fit_exponent(rows: list[LoopRow], graph_kind: str) -> float:
    """Slope of log(seconds per full-loop step) against log(N^2 n)."""
    r = [x for x in rows if x.graph == graph_kind]
    if len(r) < 2:
        return float("nan")
    size = np.log([x.n_agents**2 * 2 for x in r])
    cost = np.log([1.0 / x.full_loop for x in r])
    return float(np.polyfit(size, cost, 1)[0])


def _load() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):  # not on this platform
        return []


def run_bench(sizes=(5, 20, 100, 500), graph_kinds=("ring", "random"), quick: bool = False,
              render: bool = True, repeats: int | None = None, measure_s: float = MEASURE_S,
              proximity: tuple = ()) -> dict:
    """Measure everything; ``quick`` uses tiny fixed step counts and 3 repeats (for the test suite).
    ``proximity``: robot counts of :func:`proximity_row` rows (a changing graph against a fixed one)."""
    t_start = time.perf_counter()
    load_start = _load()
    reps = repeats or (3 if quick else REPEATS)
    rows = [loop_row(n, kind, 20 if quick else None, reps, measure_s) for n in sizes for kind in graph_kinds]
    from .outputs import versions
    out = {"machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                       "python": platform.python_version(), "cpus": os.cpu_count(), "versions": versions()},
           "repeats": reps, "measure_s": None if quick else measure_s,
           "load_average": {"start": load_start},
           "loop": [r.to_json() for r in rows],
           "exponent": {k: fit_exponent(rows, k) for k in graph_kinds}}
    if proximity:
        out["proximity"] = [proximity_row(n, 20 if quick else None, reps, measure_s, start)
                            for n in proximity for start in ("ne", "near")]
    if render:
        try:
            from ..render.video import benchmark_render
            out["render"] = [benchmark_render(n_agents=5, width=w, height=h, frames=20 if quick else 150,
                                              repeats=1 if quick else 3, layout=layout)  # best of 3 alternating
                             for w, h, layout in ((640, 480, "view"), (1280, 720, "view"), (1280, 720, "panel"))]
        except Exception as exc:  # no GL backend: say so, keep the loop numbers
            out["render"] = {"skipped": f"{type(exc).__name__}: {exc}"}
    out["load_average"]["end"] = _load()
    out["wall_s"] = round(time.perf_counter() - t_start, 1)
    return out


def _short(x: float) -> str:
    if x >= 1e4:
        return f"{x / 1e3:.0f}k"
    if x >= 1e3:
        return f"{x / 1e3:.1f}k"
    return f"{x:.0f}"


def _rate_cell(r: dict, key: str) -> str:
    lo, hi = r.get(key + "_range", (None, None))
    spread = f" ({_short(lo)}–{_short(hi)})" if lo is not None and r.get("repeats", 1) > 1 else ""
    return f"{r[key]:,.0f}{spread}"


def _ratio_cell(r: dict, key: str, pct: bool) -> str:
    def fmt(x, unit=True):
        return (f"{x:.0%}" if unit else f"{100 * x:.0f}") if pct else (f"{x:.2f}x" if unit else f"{x:.2f}")
    lo, hi = r.get(key + "_range", (None, None))
    cell = fmt(r[key])
    if lo is not None and r.get("repeats", 1) > 1:
        cell += f" ({fmt(lo, False)}–{fmt(hi)})"
    flag = r.get("flags", {}).get(key) or (ratio_flag(key, r["n_agents"], (lo, hi)) if lo is not None else "")
    return cell + (f" **({flag})**" if flag else "")


def _load_text(la) -> str:
    return ", ".join(f"{x:.2f}" for x in la) if la else "n/a"


def to_markdown(res: dict) -> str:
    """The benchmark table as markdown: medians over repeats, (min–max) spreads, flagged targets."""
    m = res["machine"]
    pkgs = ", ".join(f"{k} {v}" for k, v in m.get("versions", {}).items() if k != "python" and v)
    reps = res.get("repeats", 1)
    la = res.get("load_average", {})
    lines = [f"Machine: {m['platform']}, {m['processor']}, {m.get('cpus', '?')} CPUs, Python {m['python']}"
             f"{', ' + pkgs if pkgs else ''} (one run, one thread).", "",
             f"Load average (1, 5, 15 min): {_load_text(la.get('start'))} at the start, "
             f"{_load_text(la.get('end'))} at the end"
             + (f"; wall time {res['wall_s']:.0f} s." if "wall_s" in res else "."), "",
             "| N | graph | raw mj_step /s | mj_step + consensus /s | full loop /s | ideal loop /s | full / raw "
             "| full cost / baseline | full, 5 substeps (physics steps/s) | that / raw | full loop, faults /s "
             "| faults / perfect |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["loop"]:
        lines.append(f"| {r['n_agents']} | {r['graph']} | {_rate_cell(r, 'raw_mj_step')} | "
                     f"{_rate_cell(r, 'baseline')} | {_rate_cell(r, 'full_loop')} | {_rate_cell(r, 'ideal_loop')} | "
                     f"{_ratio_cell(r, 'full_vs_raw', True)} | {_ratio_cell(r, 'full_cost_vs_baseline', False)} | "
                     f"{_rate_cell(r, 'full_loop_substeps')} | {_ratio_cell(r, 'substeps_vs_raw', True)} | "
                     f"{_rate_cell(r, 'faulty_loop')} | {_ratio_cell(r, 'faulty_vs_full', False)} |")
    measure = res.get("measure_s")
    lines += ["", f"Each number is the median of {reps} interleaved repeats (in each repeat every rate of a "
              "row is measured back to back, so a load change hits all of them alike), with the min–max "
              "over repeats in parentheses; each ratio is computed within each repeat, then its median and "
              "min–max are taken. One measurement is the time of 3 s steps minus that of s steps (setup "
              "cancels), " + (f"s chosen so the difference takes ~{measure:g} s. " if measure else
                              "tiny fixed s (quick mode). ") +
              "Targets: full / raw ≥ 30 % at N = 5 and ≥ 60 % at N ≥ 500, full cost / baseline ≤ 1.5x at "
              "N ≥ 100; *spread crosses target*: the target lies within the min–max, so this run cannot "
              "tell whether it is met; *misses target*: the whole spread is on the wrong side.",
              "", "Rates are steps per second, RK4, dt = 0.01 s, coverage game, dynamic event trigger. "
              "*full loop*: MuJoCo + rule + communication + recording (positions every step, estimate "
              "snapshots every 100 steps), controller at every physics step; *faults*: the same with 10 % "
              "loss and 5 steps of delay per message and link; *ideal loop*: the same with the exact ideal "
              "plant; *baseline*: raw mj_step "
              "plus one sparse consensus product L @ xh per step; *5 substeps*: physics at 5x the "
              "controller rate (timestep 2 ms, control every 10 ms), in physics steps/s.",
              "", "Per-step cost of the full loop ~ (N^2 n)^p (medians): " +
              ", ".join(f"p = {v:.2f} ({k})" for k, v in res["exponent"].items())]
    if res.get("proximity"):
        lines += ["", "| N | robots | proximity edges: t = 0 / max / end | changes / s | broadcasts: fixed / proximity "
                  "(handshakes) | full loop, fixed t = 0 graph /s | full loop, proximity /s | proximity cost / fixed |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in res["proximity"]:
            lo, hi = r["cost_vs_fixed_range"]
            where = {"ne": "at rest on the NE", "near": "moving"}.get(r.get("start"), r.get("start", ""))
            lines.append(f"| {r['n_agents']} | {where} | {r['edges_t0']} / {r['edges_max']} / {r['edges_end']} | "
                         f"{r['changes_per_s']:.1f} | {r['broadcasts_fixed']} / {r['broadcasts_proximity']} "
                         f"({r['handshakes']}) | {_rate_cell(r, 'fixed_loop')} | {_rate_cell(r, 'proximity_loop')} | "
                         f"{r['cost_vs_fixed']:.2f}x ({lo:.2f}–{hi:.2f}x) |")
        lines += ["", f"Proximity: radius {PROXIMITY_RADIUS_M:g} m (links break beyond 1.1 x), the bench's coverage "
                  "game on MuJoCo with true estimates, the graph updated every step (Verlet list); the reference is "
                  "the same run on the t = 0 edge set held fixed. *At rest on the NE*: the graph is evaluated every "
                  "step and never changes, so the ratio is the update's own cost (target <= 1.3x at N = 100). "
                  "*Moving* (starting 0.5 m from the targets): the ratio also holds what the changes do to the "
                  "algorithm: more edges (a broadcast costs O(deg N n)), more event-triggered broadcasts, and the "
                  "handshakes."]
    rend = res.get("render")
    if isinstance(rend, list):
        lines += ["", "| frame | layout | bare renderer fps | export fps (all overlays + h264) | export / bare |",
                  "|---|---|---|---|---|"]
        for r in rend:
            lines.append(f"| {r['width']}x{r['height']} | {r.get('layout', 'view')} | {r['bare_fps']:.1f} | "
                         f"{r['export_fps']:.1f} | {r['ratio']:.0%} |")
        lines += ["", "N = 5 robots, event trigger; bare: update_scene + render + readback, fast visual "
                  "settings; export: write_video with trails, edges, flashes and text to H.264; each the "
                  "best of 3 alternating runs; bare renders the whole frame, the panel layout's MuJoCo view is "
                  "the left square of it."]
    elif isinstance(rend, dict):
        lines += ["", f"Rendering skipped: {rend['skipped']}"]
    return "\n".join(lines)

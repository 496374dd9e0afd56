"""Benchmarks: the simulation loop against the physics limit, and video export.

Every number in one table comes from one run on one machine, so ratios are meaningful even
when absolute rates are noisy. Loop rates are measured as the difference between two run
lengths (``steps`` and ``2 * steps``), which cancels setup costs (scene compilation, graph
norms, record allocation).
"""
from __future__ import annotations

import os
import platform
import time
from dataclasses import asdict, dataclass

import numpy as np

from ..model import graphs
from ..model.communication import DynamicEvent
from ..model.games import CoverageGame
from ..model.network import Faults
from ..sim.plant import IdealPlant
from ..sim.simulation import simulate

__all__ = ["DT", "LoopRow", "coverage_game", "fit_exponent", "loop_row", "make_graph", "run_bench", "to_markdown"]

DT = 0.01


@dataclass
class LoopRow:
    """Rates (steps/s) for one (N, graph) cell."""

    n_agents: int
    graph: str
    raw_mj_step: float
    baseline: float
    full_loop: float
    ideal_loop: float
    substeps: int = 5
    full_loop_substeps: float = float("nan")
    faulty_loop: float = float("nan")

    @property
    def faulty_vs_full(self) -> float:
        """Full loop with 10 % loss and 5 steps of delay over the perfect network's."""
        return self.faulty_loop / self.full_loop

    @property
    def full_vs_raw(self) -> float:
        return self.full_loop / self.raw_mj_step

    @property
    def substeps_vs_raw(self) -> float:
        """Physics steps/s of the loop with the controller every ``substeps`` physics steps."""
        return self.full_loop_substeps / self.raw_mj_step

    @property
    def full_cost_vs_baseline(self) -> float:
        """Per-step cost of the full loop over the (mj_step + one consensus pass) baseline."""
        return self.baseline / self.full_loop


def coverage_game(n: int, seed: int = 0) -> CoverageGame:
    """A random coverage game of ``n`` robots in a box of side ~ sqrt(n) metres."""
    rng = np.random.default_rng(seed)
    side = max(2.0, np.sqrt(n))
    return CoverageGame(targets=rng.uniform(-side, side, (n, 2)), beta=rng.uniform(0.2, 1.0, n),
                        gamma=1.0, kappa=1.0, x0=rng.uniform(-side, side, (n, 2)))


def make_graph(kind: str, n: int, seed: int = 0) -> graphs.Graph:
    if kind == "ring":
        return graphs.ring(n)
    return graphs.random_connected(n, min(1.0, 4.0 / n), seed=seed)


def _best(fn, k: int, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(k)
        best = min(best, time.perf_counter() - t0)
    return best


def _rate(fn, steps: int, repeat: int = 3) -> float:
    """Steps/s of ``fn``: (best time of 3 s-step runs) - (best of s-step runs), over s.

    The difference cancels per-call setup; best-of-``repeat`` removes first-touch page
    faults and scheduler noise. When noise exceeds the difference (only for tiny step counts),
    the plain rate of the longer runs is returned instead.
    """
    fn(max(1, steps // 10))  # warm caches
    t1 = _best(fn, steps, repeat)
    t3 = _best(fn, 3 * steps, repeat)
    dt = t3 - t1
    if dt <= 0:  # noise larger than the work (tiny quick-mode runs): the plain rate, setup included
        return 3 * steps / t3
    return 2 * steps / dt


def loop_row(n: int, graph_kind: str, steps: int) -> LoopRow:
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

    return LoopRow(n, graph_kind, _rate(raw, steps * 10), _rate(baseline, steps), _rate(full, steps),
                   _rate(ideal, steps), sub, sub * _rate(full_sub, steps),
                   _rate(full_faulty, steps))


def fit_exponent(rows: list[LoopRow], graph_kind: str) -> float:
    """Slope of log(seconds per full-loop step) against log(N^2 n)."""
    r = [x for x in rows if x.graph == graph_kind]
    if len(r) < 2:
        return float("nan")
    size = np.log([x.n_agents**2 * 2 for x in r])
    cost = np.log([1.0 / x.full_loop for x in r])
    return float(np.polyfit(size, cost, 1)[0])


def run_bench(sizes=(5, 20, 100, 500), graph_kinds=("ring", "random"), quick: bool = False,
              render: bool = True) -> dict:
    """Measure everything; ``quick`` uses tiny step counts (for the test suite)."""
    budget = {5: 3000, 20: 2000, 100: 400, 500: 100}
    rows = []
    for n in sizes:
        steps = 20 if quick else budget.get(n, max(20, int(4e5 / n**2)))
        for kind in graph_kinds:
            rows.append(loop_row(n, kind, steps))
    from .outputs import versions
    out = {"machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                       "python": platform.python_version(), "cpus": os.cpu_count(), "versions": versions()},
           "loop": [asdict(r) | {"full_vs_raw": r.full_vs_raw, "full_cost_vs_baseline": r.full_cost_vs_baseline,
                                 "substeps_vs_raw": r.substeps_vs_raw, "faulty_vs_full": r.faulty_vs_full}
                    for r in rows],
           "exponent": {k: fit_exponent(rows, k) for k in graph_kinds}}
    if render:
        try:
            from ..render.video import benchmark_render
            out["render"] = [benchmark_render(n_agents=5, width=w, height=h, frames=20 if quick else 150,
                                              repeats=1 if quick else 3)  # best of 3, as the loop rates
                             for w, h in ((640, 480), (1280, 720))]
        except Exception as exc:  # no GL backend: say so, keep the loop numbers
            out["render"] = {"skipped": f"{type(exc).__name__}: {exc}"}
    return out


def to_markdown(res: dict) -> str:
    """The benchmark table as markdown."""
    m = res["machine"]
    pkgs = ", ".join(f"{k} {v}" for k, v in m.get("versions", {}).items() if k != "python" and v)
    lines = [f"Machine: {m['platform']}, {m['processor']}, {m.get('cpus', '?')} CPUs, Python {m['python']}"
             f"{', ' + pkgs if pkgs else ''} (one run, one thread).", "",
             "| N | graph | raw mj_step /s | mj_step + consensus /s | full loop /s | ideal loop /s | full / raw "
             "| full cost / baseline | full, 5 substeps (physics steps/s) | that / raw | full loop, faults /s "
             "| faults / perfect |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["loop"]:
        lines.append(f"| {r['n_agents']} | {r['graph']} | {r['raw_mj_step']:,.0f} | {r['baseline']:,.0f} | "
                     f"{r['full_loop']:,.0f} | {r['ideal_loop']:,.0f} | {r['full_vs_raw']:.0%} | "
                     f"{r['full_cost_vs_baseline']:.2f}x | {r['full_loop_substeps']:,.0f} | "
                     f"{r['substeps_vs_raw']:.0%} | "
                     f"{r['faulty_loop']:,.0f} | {r['faulty_vs_full']:.2f}x |")
    lines += ["", "Rates are steps per second, RK4, dt = 0.01 s, coverage game, dynamic event trigger. "
              "*full loop*: MuJoCo + rule + communication + recording (positions every step, estimate "
              "snapshots every 100 steps), controller at every physics step; *faults*: the same with 10 % "
              "loss and 5 steps of delay per message and link; *ideal loop*: the same with the exact ideal "
              "plant; *baseline*: raw mj_step "
              "plus one sparse consensus product L @ xh per step; *5 substeps*: physics at 5x the "
              "controller rate (timestep 2 ms, control every 10 ms), in physics steps/s.",
              "", "Per-step cost of the full loop ~ (N^2 n)^p: " +
              ", ".join(f"p = {v:.2f} ({k})" for k, v in res["exponent"].items())]
    rend = res.get("render")
    if isinstance(rend, list):
        lines += ["", "| frame | bare renderer fps | export fps (all overlays + h264) | export / bare |",
                  "|---|---|---|---|"]
        for r in rend:
            lines.append(f"| {r['width']}x{r['height']} | {r['bare_fps']:.1f} | {r['export_fps']:.1f} | "
                         f"{r['ratio']:.0%} |")
        lines += ["", "N = 5 robots, event trigger; bare: update_scene + render + readback, fast visual "
                  "settings; export: write_video with trails, edges, flashes and text to H.264; each the "
                  "best of 3 alternating runs."]
    elif isinstance(rend, dict):
        lines += ["", f"Rendering skipped: {rend['skipped']}"]
    return "\n".join(lines)

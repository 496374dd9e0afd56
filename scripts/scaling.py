"""Scaling study: how the loop's cost, the communication and the convergence time grow with N.

Costs are CPU seconds of the process (``time.process_time``; the loop is single-threaded), so
other jobs on a shared machine do not stretch them; elapsed times are kept in the JSON.
Each size runs in its own subprocess (so its peak resident memory, ``VmHWM`` of
``/proc/self/status``, is its own) on the ideal plant: a 1-D coverage game (aggregative,
``n = 1``; robots on a line with targets drawn uniformly) on a symmetrised k-nearest-neighbour
graph of seeded uniform points (k = 5: bounded degree), targets uniform on [0, N] m and every
robot starting within 1 m of its target, kappa = 1 / N (every NE is the robot's target), k = 3,
alpha = 1, ``estimates0 = "true"``,
``estimate_frames = None``. Per size it measures, over ``--duration`` simulated seconds:

* ``event``: the dynamic event trigger (Theorem 4): wall time per simulated second, broadcasts
  per agent per second, time to error 1e-3 (``max_i |x_i - x_i*|``);
* ``periodic``: broadcasts every ``Delta = 0.05`` s (:data:`PERIOD_S`), the same numbers;
* (each size simulates ``min(--duration, --budget / N)`` seconds, so the largest sizes run short
  windows and may not reach 1e-3);
* ``idle``: the cost of a step in which nobody broadcasts (periodic with a period longer than
  the window; the fastest of 3 windows of 200 steps): the algorithm's O(N n) part;
  ``per broadcast``: (periodic - idle) / broadcasts, the O(deg N n) part.

Then it fits log-log exponents (cost against N) and writes a markdown table
(``--table``, default ``docs/scaling.md``), a JSON file and a log-log plot (``docs/scaling.png``).

    python scripts/scaling.py                       # the README's study (~10 min here)
    python scripts/scaling.py --sizes 50,100 --duration 2 --out /tmp/s   # a tiny one
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["DEFAULT_SIZES", "PERIOD_S", "fit", "main", "measure", "peak_rss_bytes", "to_markdown"]

DEFAULT_SIZES = (100, 300, 1000, 3000, 10000)
#: The periodic scheme's Delta (s): below 2 / (alpha lambda_max) = 0.08 s for alpha = 1 on knn(k = 5)
#: (lambda_max <= 2 max degree ~ 24); at 0.1 s with alpha = 2 the held broadcasts diverge.
PERIOD_S = 0.05
ROOT = Path(__file__).resolve().parent.parent


def peak_rss_bytes() -> int:
    """Peak resident set size of this process (``VmHWM`` of /proc/self/status), 0 where unknown."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def _problem(N: int, seed: int = 0):
    from robots_nash.model import graphs
    from robots_nash.model.games import CoverageGame
    from robots_nash.model.nash import solve_nash

    rng = np.random.default_rng(seed)
    side = float(N)  # 1 m per robot on the line
    targets = rng.uniform(0, side, (N, 1))
    # kappa = 1 / N: kappa |q_i - xbar| <= 1/2 < beta_i, so every robot's NE is its target (it parks there)
    game = CoverageGame(targets=targets, beta=rng.uniform(1.0, 2.0, N), gamma=1.0, kappa=1.0 / N,
                        x0=targets + rng.uniform(-1.0, 1.0, (N, 1)))  # each robot starts within 1 m of its target
    graph = graphs.knn(N, 5, seed=seed)
    ne = solve_nash(game, tol=1e-10)
    return game, graph, ne.x


def _run(game, graph, ne, scheme, duration_s: float, dt_s: float, chunk: int = 10) -> dict:
    """One run by chunks of ``chunk`` steps: wall time, broadcasts, first time the error is < 1e-3."""
    from robots_nash.sim.simulation import Simulation

    t0 = time.perf_counter()
    sim = Simulation(game, graph, k=3.0, alpha=1.0, scheme=scheme, duration_s=duration_s, dt_s=dt_s,
                     nash_equilibrium=ne, estimates0="true", estimate_frames=None, record_every=10**8)
    setup = time.perf_counter() - t0
    hit = None
    t0, c0 = time.perf_counter(), time.process_time()
    while not sim.finished:
        sim.step(chunk)
        if hit is None and sim.error < 1e-3:
            hit = sim.time_s
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    return {"wall_s": cpu, "elapsed_s": wall, "setup_s": setup, "steps": sim.n_steps,
            "broadcasts": int(sim.broadcasts.sum()), "time_to_1e-3_s": hit, "final_error": sim.error,
            "diverged": bool(sim.diverged)}


def measure(N: int, duration_s: float, dt_s: float = 0.01, seed: int = 0) -> dict:
    """Every number of one size (run in a subprocess by :func:`main`)."""
    from robots_nash.model.communication import DynamicEvent, Periodic

    t0 = time.perf_counter()
    game, graph, ne = _problem(N, seed)
    build = time.perf_counter() - t0
    idle_s = 2.0
    out = {"N": N, "n": 1, "graph": graph.name, "max_degree": float(graph.degrees.max()),
           "edges": int(graph.edges.shape[0] // 2), "build_s": build, "duration_s": duration_s, "dt_s": dt_s}
    out["event"] = _run(game, graph, ne, DynamicEvent(b=0.05), duration_s, dt_s)
    out["periodic"] = _run(game, graph, ne, Periodic(period_s=PERIOD_S), duration_s, dt_s)
    idle = [_run(game, graph, ne, Periodic(period_s=round(10 * idle_s, 2)), idle_s, dt_s, chunk=1000)
            for _ in range(3)]
    out["idle"] = min(idle, key=lambda r: r["wall_s"])  # the least disturbed of 3 (a shared machine)
    for key in ("event", "periodic", "idle"):
        r = out[key]
        r["wall_per_sim_s"] = r["wall_s"] / (r["steps"] * dt_s)
        r["per_step_s"] = r["wall_s"] / r["steps"]
        r["broadcasts_per_agent_per_s"] = r["broadcasts"] / (N * r["steps"] * dt_s)
    p, i = out["periodic"], out["idle"]
    out["per_broadcast_s"] = max(0.0, p["wall_s"] - i["per_step_s"] * p["steps"]) / max(1, p["broadcasts"])
    out["peak_rss_bytes"] = peak_rss_bytes()
    return out


def fit(xs, ys, lo: float = 0, hi: float = float("inf")) -> float:
    """Slope of log(y) against log(x) over the points with lo <= x <= hi (nan if fewer than 2)."""
    pts = [(x, y) for x, y in zip(xs, ys) if lo <= x <= hi and y and y > 0]
    if len(pts) < 2:
        return float("nan")
    a = np.log(np.array(pts, dtype=float))
    return float(np.polyfit(a[:, 0], a[:, 1], 1)[0])


def _fits(rows: list[dict]) -> dict:
    N = [r["N"] for r in rows]
    get = lambda f: [f(r) for r in rows]  # noqa: E731
    out = {}
    for name, f in (("event CPU / sim s", lambda r: r["event"]["wall_per_sim_s"]),
                    ("periodic CPU / sim s", lambda r: r["periodic"]["wall_per_sim_s"]),
                    ("idle step", lambda r: r["idle"]["per_step_s"]),
                    ("per broadcast", lambda r: r["per_broadcast_s"]),
                    ("peak memory", lambda r: r["peak_rss_bytes"])):
        ys = get(f)
        out[name] = {"all": fit(N, ys), "1000-10000": fit(N, ys, 1000, 10000)}
    return out


def _t(v) -> str:
    return "not reached" if v is None else f"{v:.2f}"


def to_markdown(res: dict) -> str:
    """The README table: one row per N, then the fitted exponents."""
    lines = ["| N | graph (max degree) | simulated s | CPU s / sim s, event | CPU s / sim s, periodic "
             "| idle step (µs) | per broadcast (µs) | broadcasts / agent / s, event | periodic "
             "| time to 1e-3 (s), event | periodic | peak memory (MiB) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["rows"]:
        e, p = r["event"], r["periodic"]
        lines.append(f"| {r['N']:,} | knn(k=5) ({r['max_degree']:.0f}) | {r['duration_s']:g} | "
                     f"{e['wall_per_sim_s']:.3g} | "
                     f"{p['wall_per_sim_s']:.3g} | {1e6 * r['idle']['per_step_s']:.1f} | "
                     f"{1e6 * r['per_broadcast_s']:.1f} | {e['broadcasts_per_agent_per_s']:.2f} | "
                     f"{p['broadcasts_per_agent_per_s']:.2f} | {_t(e['time_to_1e-3_s'])} | "
                     f"{_t(p['time_to_1e-3_s'])} | {r['peak_rss_bytes'] / 2**20:,.0f} |")
    lines += ["", "| fitted exponent p (cost ~ N^p) | all sizes | N = 1,000 .. 10,000 |", "|---|---|---|"]
    for name, v in res["fits"].items():
        lines.append(f"| {name} | {v['all']:.2f} | {v['1000-10000']:.2f} |")
    return "\n".join(lines)


def _plot(res: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = res["rows"]
    N = np.array([r["N"] for r in rows], dtype=float)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    ax = axes[0]
    for key, label in (("event", "event trigger"), ("periodic", f"periodic {PERIOD_S:g} s")):
        ax.loglog(N, [r[key]["wall_per_sim_s"] for r in rows], "o-", label=f"CPU s / sim s, {label}")
    ax.loglog(N, [r["idle"]["per_step_s"] * 100 for r in rows], "s--", label="idle steps (no broadcast) x 100")
    ref = [r["idle"]["per_step_s"] * 100 for r in rows][-1]
    ax.loglog(N, ref * (N / N[-1]), ":", color="gray", label="~ N")
    ax.loglog(N, ref * (N / N[-1]) ** 2, "-.", color="gray", label="~ N^2")
    ax.set_xlabel("N (robots)"), ax.set_ylabel("CPU seconds"), ax.legend(fontsize=7), ax.set_title("cost")
    ax = axes[1]
    ax.semilogx(N, [r["event"]["broadcasts_per_agent_per_s"] for r in rows], "o-", label="event trigger")
    ax.semilogx(N, [r["periodic"]["broadcasts_per_agent_per_s"] for r in rows], "s-",
                label=f"periodic {PERIOD_S:g} s")
    ax.set_xlabel("N"), ax.set_ylabel("broadcasts / agent / s"), ax.legend(fontsize=8)
    ax.set_title("communication")
    ax = axes[2]
    ax.loglog(N, [r["peak_rss_bytes"] / 2**20 for r in rows], "o-", label="peak RSS")
    ax.loglog(N, 4 * 8 * N**2 / 2**20, ":", color="gray", label="4 x 8 N^2 n bytes (n = 1)")
    ax.axhline(4096, color="red", lw=0.8, label="4 GiB")
    ax.set_xlabel("N"), ax.set_ylabel("MiB"), ax.legend(fontsize=8), ax.set_title("peak memory")
    fig.suptitle(f"robots_nash scaling: ideal plant, 1-D coverage, knn(k=5), min({res['duration_s']:g} s, "
                 f"{res['budget']:g} / N) simulated")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default=",".join(map(str, DEFAULT_SIZES)), help="robot counts, comma-separated")
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run (at most)")
    ap.add_argument("--budget", type=float, default=10000.0,
                    help="robot-seconds per run: N robots simulate min(duration, budget / N) s")
    ap.add_argument("--out", default=str(ROOT / "docs"), help="directory for scaling.md / .json / .png")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)  # internal: measure one size, print JSON
    args = ap.parse_args(argv)
    if args.one is not None:
        print(json.dumps(measure(args.one, args.duration)))
        return 0
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    if not sizes or min(sizes) < 10:
        ap.error("--sizes: expected robot counts >= 10")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    load0, t0, rows = os.getloadavg(), time.perf_counter(), []
    for N in sizes:
        dur = round(min(args.duration, args.budget / N), 2)
        proc = subprocess.run([sys.executable, __file__, "--one", str(N), "--duration", str(dur)],
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            return 1
        rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        r = rows[-1]
        print(f"N = {N}: event {r['event']['wall_per_sim_s']:.3g} s/sim s, periodic "
              f"{r['periodic']['wall_per_sim_s']:.3g}, idle step {1e6 * r['idle']['per_step_s']:.1f} us, "
              f"peak {r['peak_rss_bytes'] / 2**20:.0f} MiB", flush=True)
    res = {"sizes": sizes, "duration_s": args.duration, "budget": args.budget, "rows": rows, "fits": _fits(rows),
           "load_average": {"start": list(load0), "end": list(os.getloadavg())},
           "wall_s": time.perf_counter() - t0}
    (out / "scaling.json").write_text(json.dumps(res, indent=1))
    md = to_markdown(res)
    (out / "scaling.md").write_text(md + "\n")
    _plot(res, out / "scaling.png")
    print(md)
    print(f"load average {res['load_average']['start']} -> {res['load_average']['end']}; "
          f"wall {res['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

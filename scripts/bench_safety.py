"""The safety filter's cost: the full loop (MuJoCo plant, coverage game, event trigger) with and without it.

    python scripts/bench_safety.py [--sizes 8,100] [--repeats 5] [--only-off]

For each N, repeats interleave the unfiltered and the filtered loop (so a load change hits both
alike); one measurement is the time of 3 s steps minus that of s steps (setup cancels). The ratio
filtered / unfiltered time per step is computed within each repeat; the median and min-max are
printed. The game is ``robots_nash.app.bench.coverage_game(N)`` (robots in a box of side ~sqrt(N) m);
the filter keeps 0.5 m with the default sensing radius (2.5 m) and walls 1 m outside the box.
``--only-off`` measures the unfiltered loop alone, with no safety import (to compare against a
checkout without the filter: ``PYTHONPATH=<other tree> python scripts/bench_safety.py --only-off``).
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

from robots_nash.app.bench import coverage_game, make_graph
from robots_nash.model.communication import DynamicEvent
from robots_nash.physics.mujoco_plant import MuJoCoPlant
from robots_nash.sim.simulation import Simulation

DT = 0.01


def make_run(n: int, safety):
    game, graph = coverage_game(n), make_graph("ring", n)
    kwargs = {} if safety is None else {"safety": safety}

    def run(steps: int) -> Simulation:
        plant = MuJoCoPlant.build(n, 2, timestep_s=DT)
        sim = Simulation(game, graph, k=3.0, alpha=3.0, scheme=DynamicEvent(), duration_s=steps * DT, dt_s=DT,
                         plant=plant, estimate_frames=max(2, steps // 100), **kwargs)
        sim.run()
        return sim
    return run


def rate(run, s: int) -> tuple[float, Simulation]:
    t0 = time.perf_counter()
    run(s)
    t1 = time.perf_counter()
    sim = run(3 * s)
    return 2 * s / max(time.perf_counter() - t1 - (t1 - t0), 1e-9), sim


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="8,100")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--only-off", action="store_true")
    ap.add_argument("--min-distances", default="0.5,0.2", help="D (m) of each filtered variant; sensing radius 5 D")
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()}")
    for n in map(int, args.sizes.split(",")):
        steps = 3000 if n <= 20 else 600
        variants = {"off": make_run(n, None)}
        if not args.only_off:
            from robots_nash.model.safety import SafetyFilter
            side = max(2.0, np.sqrt(n)) + 1.0
            for D in map(float, args.min_distances.split(",")):
                variants[f"D = {D:g} m"] = make_run(n, SafetyFilter(min_distance=D, arena_lo=(-side, -side),
                                                                    arena_hi=(side, side)))
        for run in variants.values():
            run(50)  # compile / warm up
        rates: dict[str, list[float]] = {k: [] for k in variants}
        acted: dict[str, str] = {}
        for _ in range(args.repeats):
            for key, run in variants.items():
                r, sim = rate(run, steps)
                rates[key].append(r)
                st = getattr(sim, "safety_stats", None)  # absent in a tree without the filter
                if st is not None:
                    acted[key] = (f"filter acted on {st['interventions'] / (st['steps'] * n):.1%} of robot-steps, "
                                  f"infeasible on {st['infeasible_robot_steps'] / (st['steps'] * n):.1%}")
        off = rates["off"]
        print(f"N = {n}: off {np.median(off):,.0f} steps/s ({min(off):,.0f}-{max(off):,.0f})", flush=True)
        for key in acted:
            ratio = np.array(off) / np.array(rates[key])
            print(f"  {key}: {np.median(rates[key]):,.0f} steps/s; time per step filtered / unfiltered: median "
                  f"{np.median(ratio):.2f}x ({ratio.min():.2f}-{ratio.max():.2f}x); {acted[key]}", flush=True)
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()

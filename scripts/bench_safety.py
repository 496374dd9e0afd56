"""The safety filter's cost: the full loop (MuJoCo plant, coverage game, event trigger) with and without it.

    python scripts/bench_safety.py [--sizes 8,100] [--repeats 5] [--only-off] [--against OTHER_TREE]
    python scripts/bench_safety.py --filter-only [--against OTHER_TREE]

For each N, repeats interleave the unfiltered and the filtered loop (so a load change hits both
alike); one measurement is the time of 3 s steps minus that of s steps (setup cancels). The ratio
filtered / unfiltered time per step is computed within each repeat; the median and min-max are
printed. The game is ``robots_nash.app.bench.coverage_game(N)`` (robots in a box of side ~sqrt(N) m);
the filter keeps 0.5 m with the default sensing radius (2.5 m) and walls 1 m outside the box.
``--only-off`` measures the unfiltered loop alone, with no safety import (to compare against a
checkout without the filter: ``PYTHONPATH=<other tree> python scripts/bench_safety.py --only-off``).
``--against OTHER_TREE`` compares two versions of the filter in one run: each repeat runs this
script once with ``PYTHONPATH`` = this tree and once with the other tree (alternating, in fresh
processes, after a warm-up of each), and the medians and min-max of both are printed side by side.

``--filter-only`` times the filter alone, which a loaded machine disturbs far less than the
whole loop: one filtered run records each step's sensed state and nominal control (600 steps),
then ``filter_controls`` filters all of them again, ``repeats`` passes, the fastest kept, called
from a compiled loop as the one loop calls it ("D = ... m"; "from Python": one Python call per
step, which adds the call's own overhead); the unfiltered loop's time per step (median of
``repeats``) gives the estimate ``1 + filter / unfiltered`` of the ratio.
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
    ap.add_argument("--against", help="another tree's root: compare its filter with this tree's, alternating")
    ap.add_argument("--json", action="store_true", help="print one JSON line of the ratios (for --against)")
    ap.add_argument("--filter-only", action="store_true", help="time filter_controls alone on recorded states")
    args = ap.parse_args()
    if args.against:
        return compare(args)
    if args.filter_only:
        return filter_only(args)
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
        if args.json:
            print(json.dumps({"n": n, "off": off, **{k: list(np.array(off) / np.array(rates[k])) for k in acted},
                              "acted": acted}), flush=True)
            continue
        print(f"N = {n}: off {np.median(off):,.0f} steps/s ({min(off):,.0f}-{max(off):,.0f})", flush=True)
        for key in acted:
            ratio = np.array(off) / np.array(rates[key])
            print(f"  {key}: {np.median(rates[key]):,.0f} steps/s; time per step filtered / unfiltered: median "
                  f"{np.median(ratio):.2f}x ({ratio.min():.2f}-{ratio.max():.2f}x); {acted[key]}", flush=True)
    print(f"load average at end: {os.getloadavg()}")


def _compiled_replay(filter_controls):
    """A compiled loop calling ``filter_controls`` on each recorded step, as the one loop does (no Python
    call per step: that costs ~15 us at N = 100, mostly typing the form's ~45 fields). Not cached: it
    must link the filter of the tree on ``PYTHONPATH``."""
    import numba

    @numba.njit(cache=False)
    def loop(X, V, U, form):
        for k in range(X.shape[0]):
            u = U[k].copy()
            filter_controls(X[k], V[k], u, form, 0)
    return loop


def filter_only(args) -> None:
    """Time ``filter_controls`` on 600 recorded steps of each variant against the unfiltered step."""
    from robots_nash.model.safety import SafetyFilter, filter_controls
    out = {}
    for n in map(int, args.sizes.split(",")):
        run = make_run(n, None)
        run(50)  # warm up (as main does: a first run's setup would swamp the difference of two)
        off_us = 1e6 / float(np.median([rate(run, 3000 if n <= 20 else 600)[0] for _ in range(args.repeats)]))
        side = max(2.0, np.sqrt(n)) + 1.0
        res = {"n": n, "off_us": off_us}
        for D in map(float, args.min_distances.split(",")):
            f = SafetyFilter(min_distance=D, arena_lo=(-side, -side), arena_hi=(side, side))
            plant = MuJoCoPlant.build(n, 2, timestep_s=DT)
            sim = Simulation(coverage_game(n), make_graph("ring", n), k=3.0, alpha=3.0, scheme=DynamicEvent(),
                             duration_s=600 * DT, dt_s=DT, plant=plant, estimate_frames=6, safety=f)
            states = []
            for _ in range(600):
                x, v = sim.positions.copy(), sim.velocities.copy()
                sim.step(1)
                states.append((x, v, sim.nominal_control.copy()))
            best = np.inf
            for _ in range(args.repeats):
                form = f.compiled_form(n, 2, 1)
                t0 = time.perf_counter()
                for x, v, u in states:
                    filter_controls(x, v, u.copy(), form, 0)
                best = min(best, time.perf_counter() - t0)
            res[f"D = {D:g} m, from Python"] = best / len(states) * 1e6
            X, V, U = (np.array([st[k] for st in states]) for k in range(3))
            loop = _compiled_replay(filter_controls)
            loop(X[:2], V[:2], U[:2], f.compiled_form(n, 2, 1))  # compile
            best = np.inf
            for _ in range(args.repeats):
                form = f.compiled_form(n, 2, 1)
                t0 = time.perf_counter()
                loop(X, V, U, form)
                best = min(best, time.perf_counter() - t0)
            res[f"D = {D:g} m"] = best / len(states) * 1e6
        out[n] = res
        if args.json:
            print(json.dumps(res), flush=True)
        else:
            print(f"N = {n}: unfiltered step {off_us:.1f} us", flush=True)
            for key in (k for k in res if k.startswith("D =")):
                print(f"  {key}: filter {res[key]:.1f} us/step, estimated ratio {1 + res[key] / off_us:.2f}x",
                      flush=True)


def compare(args) -> None:
    """Alternate this tree and ``args.against`` (fresh processes, one repeat each), print both."""
    here = Path(__file__).resolve().parents[1]
    trees = {"this tree": here, "other tree": Path(args.against).resolve()}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--sizes", args.sizes, "--repeats",
           str(args.repeats) if args.filter_only else "1", "--min-distances", args.min_distances, "--json"]
    cmd += ["--filter-only"] if args.filter_only else []
    runs: dict[str, list[dict]] = {k: [] for k in trees}
    print(f"load average at start: {os.getloadavg()}")
    for rep in range(2 if args.filter_only else args.repeats + 1):  # round 0 warms (compiles) both, uncounted
        for key, root in trees.items():
            env = {**os.environ, "PYTHONPATH": str(root)}
            out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
            if rep:
                runs[key].extend(json.loads(line) for line in out.splitlines() if line.startswith("{"))
    if args.filter_only:
        for n in map(int, args.sizes.split(",")):
            print(f"N = {n}: filter alone, us/step (fastest of {args.repeats} passes over 600 recorded steps); "
                  f"estimated ratio 1 + filter / unfiltered")
            for key in trees:
                r = next(r for r in runs[key] if r["n"] == n)
                print(f"  {key:10s} unfiltered step {r['off_us']:.1f} us; " + "; ".join(
                    f"{k}: {r[k]:.1f} us, {1 + r[k] / r['off_us']:.2f}x" for k in r if k.startswith("D =")))
        print(f"load average at end: {os.getloadavg()}")
        return
    for n in map(int, args.sizes.split(",")):
        print(f"N = {n}: time per step filtered / unfiltered (median, min-max over {args.repeats} repeats)")
        for key in trees:
            rows = [r for r in runs[key] if r["n"] == n]
            for var in (k for k in rows[0] if k.startswith("D =")):
                ratio = np.array([r[var][0] for r in rows])
                print(f"  {key:10s} {var}: {np.median(ratio):.2f}x ({ratio.min():.2f}-{ratio.max():.2f}x); "
                      f"{rows[-1]['acted'][var]}")
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()

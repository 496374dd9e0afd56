"""The one loop's speed in this tree against another tree (an older commit in a `git worktree`), in one run.

    git worktree add /tmp/old <commit>
    python scripts/bench_against.py --against /tmp/old --sizes 5,100,500 --repeats 5

Each repeat runs every (tree, plant, N) in a fresh process (``PYTHONPATH`` = the tree), alternating the
trees and reversing their order every other repeat, so a change of load touches both alike. A process
warms (compiles) the loop, then times ``simulate`` of the coverage game on a ring with the event scheme
(the workload of ``robots-nash bench``): ``Simulation.step`` in chunks of about 1/20 of ``--seconds``, for
``--seconds``, keeping the fastest chunk (set-up and the NE solve are not timed). Prints steps per second,
median (min-max) over the repeats, and the ratio this tree / the other (> 1: this tree is faster).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

SNIPPET = r"""
import json, sys, time
from robots_nash.app.bench import coverage_game, make_graph
from robots_nash.model.communication import DynamicEvent
from robots_nash.sim.plant import IdealPlant
from robots_nash.sim.simulation import Simulation
plant_kind, n, seconds = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
game, G = coverage_game(n), make_graph("ring", n)
DT = 0.01
if plant_kind == "mujoco":
    from robots_nash.physics.mujoco_plant import MuJoCoPlant
    plant = MuJoCoPlant.build(n, 2, timestep_s=DT, targets=game.targets)
else:
    plant = IdealPlant(n, 2)
sim = Simulation(game, G, k=3, alpha=3, scheme=DynamicEvent(), duration_s=2 * 10**6 * DT, dt_s=DT, plant=plant,
                 estimate_frames=2, nash_equilibrium=game.targets, record_every=1000)
sim.step(20)  # compile or load the cache
k = 10
while True:
    t0 = time.perf_counter(); sim.step(k); dt = time.perf_counter() - t0
    if dt > 0.05 * seconds:
        break
    k *= 2
rates, t_end = [], time.perf_counter() + seconds
while time.perf_counter() < t_end:
    t0 = time.perf_counter(); sim.step(k); rates.append(k / (time.perf_counter() - t0))
print(json.dumps({"steps_per_s": max(rates)}))
"""


def measure(tree: Path, plant: str, n: int, seconds: float) -> float:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", SNIPPET, plant, str(n), str(seconds)], env=env, cwd=tree,
                         capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])["steps_per_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", required=True, type=Path, help="the other tree (e.g. a git worktree)")
    ap.add_argument("--sizes", default="5,100,500")
    ap.add_argument("--plants", default="ideal,mujoco")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=2.0, help="timed seconds per measurement")
    a = ap.parse_args()
    trees = {"this": HERE, "other": a.against.resolve()}
    sizes = [int(v) for v in a.sizes.split(",")]
    plants = a.plants.split(",")
    rates = {(t, p, n): [] for t in trees for p in plants for n in sizes}
    for r in range(a.repeats):
        order = list(trees) if r % 2 == 0 else list(trees)[::-1]
        for p in plants:
            for n in sizes:
                for t in order:
                    rates[(t, p, n)].append(measure(trees[t], p, n, a.seconds))
    load = os.getloadavg()[0]
    print(f"this tree {HERE}, other {trees['other']}; {a.repeats} repeats; load {load:.2f}")
    print("| plant | N | this (steps/s) | other (steps/s) | this / other |")
    print("|---|---|---|---|---|")
    for p in plants:
        for n in sizes:
            mine, theirs = rates[("this", p, n)], rates[("other", p, n)]
            ratios = [x / y for x, y in zip(mine, theirs)]
            print(f"| {p} | {n} | {statistics.median(mine):,.0f} ({min(mine):,.0f}-{max(mine):,.0f}) | "
                  f"{statistics.median(theirs):,.0f} ({min(theirs):,.0f}-{max(theirs):,.0f}) | "
                  f"{statistics.median(ratios):.3f} ({min(ratios):.3f}-{max(ratios):.3f}) |")


if __name__ == "__main__":
    main()

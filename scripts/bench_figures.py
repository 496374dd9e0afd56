"""What each figure of ``run`` costs to draw and encode as PNG, here and in another tree, in one run.

    python scripts/bench_figures.py [--against TREE] [--scenario S] [--repeats K] [-- --set KEY=VALUE ...]

Runs the scenario once (ideal plant, 0.5 s by default: the figures, not the run, are measured), then
builds each figure of :data:`robots_nash.app.plots.RUN_FIGURES` and encodes it as PNG ``repeats`` times,
in a subprocess per tree (this checkout's package, and ``TREE``'s with ``--against``), the trees
alternating. Prints the median seconds per figure and tree, and their ratio.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
from robots_nash.app import outputs, plots
from robots_nash.app.config import load_setup
scenario, repeats, overrides = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
record = load_setup(scenario, overrides=overrides).run()
out = {}
for name, draw in plots.RUN_FIGURES.items():
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        outputs.figure_bytes(draw(record), "png")
        times.append(time.perf_counter() - t0)
    out[name] = times
print(json.dumps({"n_agents": record.n_agents, "times": out}))
"""


def measure(tree: Path, scenario: str, repeats: int, overrides: list[str]) -> dict:
    """The child's numbers for ``tree``'s package."""
    env = dict(os.environ, PYTHONPATH=str(tree), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    res = subprocess.run([sys.executable, "-c", CHILD, str(ROOT / scenario), str(repeats), *overrides],
                         capture_output=True, text=True, env=env, cwd=tree)
    if res.returncode != 0:
        raise SystemExit(f"bench_figures: {tree}: {res.stderr[-2000:]}")
    return json.loads(res.stdout.splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", type=Path, help="another checkout to measure beside this one")
    ap.add_argument("--scenario", default="scenarios/swarm_coverage.toml", help="relative to this checkout")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("extra", nargs="*", help="after --: more --set overrides, as KEY=VALUE")
    args = ap.parse_args(argv)
    overrides = ["simulation.plant=ideal", "simulation.duration_s=0.5", *args.extra]
    trees = [ROOT] + ([args.against.resolve()] if args.against else [])
    samples: dict[Path, dict[str, list[float]]] = {t: {} for t in trees}
    n_agents = None
    for _ in range(2):  # two rounds, the trees alternating
        for tree in trees:
            got = measure(tree, args.scenario, args.repeats, overrides)
            n_agents = got["n_agents"]
            for name, times in got["times"].items():
                samples[tree].setdefault(name, []).extend(times)
    print(f"{args.scenario}, N = {n_agents}: median seconds to draw and encode each figure as PNG")
    head = "| figure | this tree |" + (f" {args.against} | this / other |" if args.against else "")
    print(head)
    print("|---" * (head.count("|") - 1) + "|")
    for name in samples[ROOT]:
        here = statistics.median(samples[ROOT][name])
        row = f"| {name} | {here:.3f} |"
        if args.against:
            other = statistics.median(samples[trees[1]][name])
            row += f" {other:.3f} | {here / other:.2f}x |"
        print(row)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

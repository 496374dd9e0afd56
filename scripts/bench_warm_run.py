"""The warm run's wall and CPU time, tree against tree, on quiet or shared cores.

Usage::

    python scripts/bench_warm_run.py --trees /work/wt/old . --repeats 5
    python scripts/bench_warm_run.py --trees /work/wt/old . --busy 2   # two CPU-bound processes alongside

Each repeat runs the brief's warm run (``robots-nash run scenarios/coverage.toml --no-video --set
simulation.duration_s=2``, the loop already compiled in each tree's cache) once per tree, the trees
alternating so that a change in the machine's load hits both. ``--busy K`` starts K processes that
spin on the CPU for the whole measurement: the cores are then shared, as under a sweep's workers
or parallel tests. Prints medians with min-max of wall and CPU (user + system) seconds per tree,
the ratio of the medians, and the load average. No timing is asserted anywhere. The runs write Python's
bytecode cache as Python does by default (``PYTHONDONTWRITEBYTECODE`` is dropped from their environment).
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["imported_from", "main", "measure"]

RUN = ["scenarios/coverage.toml", "--no-video", "--set", "simulation.duration_s=2"]
_SPIN = "while True: pass"


def measure(tree: Path, out: Path) -> tuple[float, float]:
    """(wall, CPU) seconds of one warm run of ``tree``'s package, outputs in the fresh ``out``."""
    env = dict(os.environ, PYTHONPATH=str(tree), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    # Python's default, as on a user's machine: without the bytecode cache every run compiles ~100 modules
    # from source again (about 0.4 s here), which some sandboxes impose with PYTHONDONTWRITEBYTECODE=1.
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    args = [sys.executable, "-m", "robots_nash", "run", str(tree / RUN[0]), *RUN[1:], "--out", str(out)]
    before = os.times()
    t0 = time.perf_counter()
    # cwd = the tree: ``python -m`` puts the working directory first on sys.path, ahead of PYTHONPATH
    subprocess.run(args, env=env, cwd=tree, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = os.times()
    return wall, (after.children_user - before.children_user) + (after.children_system - before.children_system)


def imported_from(tree: Path) -> Path:
    """The directory of the ``robots_nash`` that :func:`measure` runs for ``tree`` (it must be the tree's own)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, "-c", "import robots_nash; print(robots_nash.__file__)"], env=env, cwd=tree,
                         check=True, capture_output=True, text=True).stdout
    return Path(out.strip()).resolve().parent.parent


def _row(values: list[float]) -> str:
    return f"{statistics.median(values):7.2f} s  ({min(values):.2f}-{max(values):.2f})"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--trees", nargs="+", type=Path, default=[Path(".")], help="checkouts to compare")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--busy", type=int, default=0, help="CPU-bound processes running alongside")
    a = p.parse_args(argv)
    trees = [t.resolve() for t in a.trees]
    for t in trees:
        if imported_from(t) != t:
            p.error(f"{t} runs the package of {imported_from(t)}, not its own")
    spinners = [subprocess.Popen([sys.executable, "-c", _SPIN]) for _ in range(a.busy)]
    results: dict[Path, tuple[list[float], list[float]]] = {t: ([], []) for t in trees}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for t in trees:  # the first run may load caches from disk cold: not counted
                measure(t, Path(tmp) / f"warm-{len(results[t][0])}-{trees.index(t)}")
            for r in range(a.repeats):
                for i, t in enumerate(trees):
                    wall, cpu = measure(t, Path(tmp) / f"run-{r}-{i}")
                    results[t][0].append(wall)
                    results[t][1].append(cpu)
    finally:
        for s in spinners:
            s.kill()
    print(f"warm run, {a.repeats} repeats, {a.busy} busy processes, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f}")
    for t, (wall, cpu) in results.items():
        print(f"  {t}: wall {_row(wall)}   CPU {_row(cpu)}")
    if len(trees) == 2:
        (w0, c0), (w1, c1) = (results[t] for t in trees)
        print(f"  ratio {trees[1].name} / {trees[0].name}: wall {statistics.median(w1) / statistics.median(w0):.2f}, "
              f"CPU {statistics.median(c1) / statistics.median(c0):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

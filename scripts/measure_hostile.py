"""Numbers behind README "Guarantees": peak memory of a run against its records, and how fast
hopeless games are refused. Prints one line per measurement; takes a few minutes.

    python scripts/measure_hostile.py [--steps 400000] [--agents 20]

Memory: a planar coverage game on a ring (ideal plant, event trigger, dt = 0.01 s, every step
recorded) run by ``robots-nash run --no-video`` in a fresh process, after a 1 s warm-up run
of the same scenario (imports, compilation, matplotlib); reported is the growth of the
process's peak RSS (``VmHWM``) over its RSS before the run, against the bytes of the records
(positions, velocities, times, estimate snapshots). Refusals: wall time of
``robots-nash run`` (a fresh process, imports included) until it exits 2.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import tomli_w

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "cournot_paper.toml"

PEAK_RSS = """
import sys
from robots_nash.app import cli
def status(key):
    return next(int(line.split()[1]) * 1024 for line in open("/proc/self/status") if line.startswith(key))
scen, out, steps = sys.argv[1], sys.argv[2], int(sys.argv[3])
assert cli.main(["run", scen, "--no-video", "--out", out + "-warm", "--set", "simulation.duration_s=1"]) == 0
base = status("VmRSS:")
assert cli.main(["run", scen, "--no-video", "--out", out, "--set", f"simulation.duration_s={steps / 100}"]) == 0
print(base, status("VmHWM:"))
"""

HOPELESS = {
    "Cournot p = a = 1e6": ["game.p=1e6", "game.a=1e6"],
    "Cournot, 200 agents, complete graph": [
        "graph={kind='complete', n=200}",
        "game={kind='cournot', c=[" + ", ".join(str(float(i % 50)) for i in range(200))
        + "], beta=12.0, gamma=0.4, p=10.0, a=0.001}"],
}


def memory(steps: int, N: int, tmp: Path) -> None:
    frames = 200
    rng = np.random.default_rng(0)
    doc = {"name": "memory", "simulation": {"duration_s": 1.0, "dt_s": 0.01, "plant": "ideal",
                                            "estimate_frames": frames},
           "rule": {"k": 3.0, "alpha": 3.0}, "communication": {"scheme": "event"}, "graph": {"kind": "ring", "n": N},
           "game": {"kind": "coverage", "targets": rng.uniform(-3, 3, (N, 2)).round(3).tolist(), "beta": 0.5,
                    "gamma": 1.0, "kappa": 1.0}}
    scen = tmp / "memory.toml"
    scen.write_text(tomli_w.dumps(doc))
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", PEAK_RSS, str(scen), str(tmp / "out"), str(steps)],
                         capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    base, peak = map(int, res.stdout.split()[-2:])
    records = 8 * (steps + 1) * (1 + 4 * N) + 8 * (frames + 2) * (1 + 2 * N * N)
    print(f"memory: N = {N}, {steps} steps: records {records / 2**20:.1f} MiB, peak RSS grew by "
          f"{(peak - base) / 2**20:.1f} MiB = {(peak - base) / records:.2f} x the records "
          f"(baseline RSS {base / 2**20:.0f} MiB; {wall:.0f} s)", flush=True)


def refusals(tmp: Path) -> None:
    for label, sets in HOPELESS.items():
        args = [a for s in ["simulation.plant=ideal", *sets] for a in ("--set", s)]
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, "-m", "robots_nash", "run", str(PAPER), "--no-video", "--out",
                              str(tmp / "refused"), *args], capture_output=True, text=True)
        wall = time.perf_counter() - t0
        why = "stalled" if "stalled" in res.stderr else "did not converge" if "did not converge" in res.stderr else "?"
        print(f"refusal: {label}: exit {res.returncode} after {wall:.1f} s (solver {why})", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400_000)
    ap.add_argument("--agents", type=int, default=20)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="robots_nash_hostile_") as tmp:
        refusals(Path(tmp))
        memory(a.steps, a.agents, Path(tmp))


if __name__ == "__main__":
    main()

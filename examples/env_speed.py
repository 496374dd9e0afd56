"""Environment steps per second against ``Simulation.step(1)`` in a loop, in one run.

    python examples/env_speed.py [--steps 3000] [--repeats 5] [--profile]

Both drive the coverage demo (N = 8, MuJoCo plant, RK4, event trigger) from its start; the
environment with the zero policy (the cost of the environment alone) and with the baseline
``NashSeekingPolicy``. Medians of interleaved repeats; ``--profile`` prints where an
environment step spends its time.
"""
from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import time
from pathlib import Path

import numpy as np

from robots_nash.app.config.setup import load_setup
from robots_nash.env import NashSeekingPolicy, parallel_env

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "coverage.toml"


def sim_rate(steps: int) -> float:
    sim = load_setup(SCENARIO).simulation()
    sim.step(1)  # compiled already; first call
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(1)
    return steps / (time.perf_counter() - t0)


def env_rate(steps: int, policy: str) -> float:
    env = parallel_env(SCENARIO)
    obs, _ = env.reset(seed=0)
    nash = NashSeekingPolicy(env)
    zero = {a: np.zeros(env.dim) for a in env.possible_agents}
    obs, *_ = env.step(nash(obs) if policy == "nash" else zero)
    t0 = time.perf_counter()
    for _ in range(steps):
        obs, *_ = env.step(nash(obs) if policy == "nash" else zero)
    return steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args()
    env_rate(10, "nash"), sim_rate(10)  # compile / warm up
    rates: dict[str, list[float]] = {"Simulation.step(1)": [], "env.step (zero policy)": [],
                                     "env.step + NashSeekingPolicy": []}
    for _ in range(args.repeats):
        rates["Simulation.step(1)"].append(sim_rate(args.steps))
        rates["env.step (zero policy)"].append(env_rate(args.steps, "zero"))
        rates["env.step + NashSeekingPolicy"].append(env_rate(args.steps, "nash"))
    base = statistics.median(rates["Simulation.step(1)"])
    print(f"coverage demo, N = 8, MuJoCo (RK4), {args.steps} steps, median of {args.repeats} interleaved repeats")
    print("| loop | steps/s (median) | min..max | vs Simulation.step(1) |")
    print("|---|---|---|---|")
    for name, r in rates.items():
        m = statistics.median(r)
        print(f"| {name} | {m:,.0f} | {min(r):,.0f}..{max(r):,.0f} | {m / base:.0%} |")
    if args.profile:
        prof = cProfile.Profile()
        prof.runcall(env_rate, args.steps, "zero")
        pstats.Stats(prof).sort_stats("tottime").print_stats(14)


if __name__ == "__main__":
    main()

"""Agent-steps per second: ``vector_env`` against ``parallel_env`` (and VMAS, when installed), in one run.

    python scripts/bench_vector_env.py [--num-envs 64] [--agents 8] [--steps 400] [--repeats 5]
                                       [--no-mujoco] [--no-vmas] [--breakdown]

The coverage game with N robots (the demo's for N = 8) on a ring with the event trigger, uniform
random normalised actions, on the ideal plant and on MuJoCo (RK4); ``parallel_env`` steps one team
(N agent-steps a step), ``vector_env`` B teams in one call (B N agent-steps a step, autoresets
included: episodes of 2 s). VMAS ``simple_spread`` (CPU, one torch thread, continuous actions)
at the same N and B, when ``vmas`` imports (``pip install -e ".[vmas]"``). For MuJoCo also
``mujoco.rollout`` stepping B states of one ``MjModel`` by one step per call (physics only,
open loop: what a rollout-based batch would pay before any control). Medians of interleaved
repeats, with min..max, and the load average; the last column divides by this process's CPU
time instead of the wall time (what a machine to itself would give, roughly: others' jobs share
the cores here). VMAS runs one torch thread, our loop one thread too.

``--breakdown`` adds where a step of the ideal batch goes: the compiled call
(``batch.step_teams``: the loop and the observations), the rest of ``step`` in Python (action
check, rewards, infos, copies) and the autoresets (``B`` team starts every episode, per step).
"""
from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import numpy as np

from robots_nash.env import parallel_env, vector_env

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "coverage.toml"
ROLLOUT = "mujoco.rollout, B = {B} states, one step per call (physics only)"


class Clock:
    """Wall time and this process's CPU time since it was made."""

    def __init__(self):
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def rates(self, count: int) -> tuple[float, float]:
        """``count`` per wall second and per CPU second of this process."""
        return count / (time.perf_counter() - self.wall), count / max(time.process_time() - self.cpu, 1e-9)


def overrides(plant: str, N: int) -> dict:
    """The coverage demo on ``plant`` with N robots (targets and starts on circles when N != 8)."""
    out = {"simulation.plant": plant, "simulation.duration_s": 2.0}
    if N != 8:
        ang = np.linspace(0, 2 * np.pi, N, endpoint=False)
        out |= {"graph.n": N, "game.targets": np.round(np.column_stack([1.5 * np.cos(ang), 1.5 * np.sin(ang)]),
                                                       6).tolist(),
                "game.beta": [0.5] * N, "game.x0": np.round(np.column_stack([np.linspace(-2, 2, N), np.full(N, -2.2)]),
                                                           6).tolist()}
    return out


def parallel_rate(env, steps: int, rng) -> tuple[float, float]:
    env.reset(seed=0)
    agents = env.possible_agents
    clock = Clock()
    for _ in range(steps):
        a = rng.uniform(-1, 1, (len(agents), env.dim))
        env.step({ag: a[i] for i, ag in enumerate(agents)})
        if not env.agents:
            env.reset()
    return clock.rates(steps * len(agents))


def vector_rate(env, steps: int, rng) -> tuple[float, float]:
    env.reset(seed=0)
    clock = Clock()
    for _ in range(steps):
        env.step(rng.uniform(-1, 1, env.action_space.shape))
    return clock.rates(steps * env.num_envs * env.n_agents)


def vmas_env(B: int, N: int):
    """VMAS simple_spread on CPU with one torch thread, or None (and why) when it does not import."""
    try:
        import torch
        import vmas
    except Exception as exc:  # an optional extra
        return None, f"{type(exc).__name__}: {exc}"
    torch.set_num_threads(1)
    env = vmas.make_env("simple_spread", num_envs=B, device="cpu", continuous_actions=True, n_agents=N, seed=0)
    return env, f"vmas {vmas.__version__}, torch {torch.__version__}"


def vmas_rate(env, steps: int, B: int, N: int) -> tuple[float, float]:
    import torch

    env.reset()
    clock = Clock()
    for _ in range(steps):
        env.step([torch.rand(B, 2) * 2 - 1 for _ in range(N)])
    return clock.rates(steps * B * N)


def rollout_rate(env, steps: int) -> tuple[float, float] | None:
    """Agent-steps/s of ``mujoco.rollout`` stepping the teams' states one step per call (physics only)."""
    try:
        import mujoco
        from mujoco import rollout
    except Exception:
        return None
    model = env.simulation(0).plant.model
    data = mujoco.MjData(model)  # one thread: one MjData steps every initial state in turn
    size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state = np.zeros((env.num_envs, size))
    for b in range(env.num_envs):
        mujoco.mj_getState(model, data, state[b], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    ctrl = np.zeros((env.num_envs, 1, model.nu))
    substeps = max(1, int(round(env.simulation(0).dt_s / model.opt.timestep)))
    with rollout.Rollout(nthread=0) as r:
        clock = Clock()
        for _ in range(steps):
            st, _ = r.rollout(model, data, state, np.repeat(ctrl, substeps, axis=1), nstep=substeps)
            state = st[:, -1]
    return clock.rates(steps * env.num_envs * env.n_agents)


def breakdown(env, steps: int, repeats: int) -> None:
    """Print where a step of ``env`` (a vector env on the ideal plant) goes, in µs per step (minimum of
    ``repeats``; windows shorter than an episode, so no autoreset falls inside the step timings)."""
    from robots_nash.env import batch

    window = min(steps, env.simulation(0).n_steps - 1)
    a = env._check_actions(np.zeros(env.action_space.shape))

    def per_step(fn) -> float:
        best = np.inf
        for _ in range(repeats):
            env.reset(seed=0)
            t = time.perf_counter()
            for _ in range(window):
                fn()
            best = min(best, (time.perf_counter() - t) / window)
        return best * 1e6

    kernel = per_step(lambda: batch.step_teams(env._teams, env._views, a, *env._bounds, env._obs, env._pos,
                                               env._counts, env._status))
    whole = per_step(lambda: env.step(a))
    starts = []
    for _ in range(repeats):
        t = time.perf_counter()
        for b in range(env.num_envs):
            env._start(b)
        starts.append(time.perf_counter() - t)
    reset = min(starts) * 1e6 / env.simulation(0).n_steps
    B, N = env.num_envs, env.n_agents
    total = whole + reset
    print(f"\nwhere a step goes (ideal plant, B = {B}, N = {N}; µs per step, minimum of {repeats}):")
    print("| part | µs per step | µs per team |\n|---|---|---|")
    for name, us in [("compiled call (loop + observation)", kernel), ("rest of step() in Python", whole - kernel),
                     (f"autoresets ({B} starts per {env.simulation(0).n_steps}-step episode)", reset),
                     ("total", total)]:
        print(f"| {name} | {us:,.1f} | {us / B:.2f} |")
    print(f"=> {B * N / total * 1e6:,.0f} agent-steps/s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--agents", type=int, default=8)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-mujoco", action="store_true")
    ap.add_argument("--no-vmas", action="store_true")
    ap.add_argument("--breakdown", action="store_true", help="where a step of the ideal batch goes")
    args = ap.parse_args()
    B, N, steps = args.num_envs, args.agents, args.steps
    rng = np.random.default_rng(0)
    runs = {}
    for plant in ["ideal"] + ([] if args.no_mujoco else ["mujoco"]):
        ov = overrides(plant, N)
        runs[f"parallel_env, {plant}"] = (parallel_rate, parallel_env(SCENARIO, **ov), max(steps, 200))
        runs[f"vector_env B = {B}, {plant}"] = (vector_rate, vector_env(SCENARIO, B, **ov), steps)
    note = "skipped (--no-vmas)"
    if not args.no_vmas:
        venv, note = vmas_env(B, N)
        if venv is not None:
            runs[f"VMAS simple_spread B = {B}, CPU"] = (lambda e, s, _r: vmas_rate(e, s, B, N), venv, steps)
    for fn, env, _s in runs.values():  # compile and warm up
        fn(env, 5, rng)
    rates: dict[str, list[tuple[float, float]]] = {k: [] for k in runs}
    if not args.no_mujoco:
        rates[ROLLOUT.format(B=B)] = []
    for _ in range(args.repeats):
        for name, (fn, env, s) in runs.items():
            rates[name].append(fn(env, s, rng))
        if not args.no_mujoco:
            r = rollout_rate(runs[f"vector_env B = {B}, mujoco"][1], steps)
            if r is not None:
                rates[ROLLOUT.format(B=B)].append(r)
    load = os.getloadavg()
    print(f"coverage game, N = {N}, ring, event trigger, random normalised actions; B = {B}; "
          f"median of {args.repeats} interleaved repeats; load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} "
          f"on {os.cpu_count()} cores; VMAS: {note}")
    print("| loop | agent-steps/s (median) | min..max | vs parallel_env (same plant) | per CPU-second (median) |")
    print("|---|---|---|---|---|")
    for name, r in rates.items():
        if not r:
            continue
        plant = "mujoco" if "mujoco" in name else "ideal"
        base = statistics.median(w for w, _ in rates[f"parallel_env, {plant}"])
        wall = [w for w, _ in r]
        m = statistics.median(wall)
        print(f"| {name} | {m:,.0f} | {min(wall):,.0f}..{max(wall):,.0f} | {m / base:.1f}x | "
              f"{statistics.median(c for _, c in r):,.0f} |")
    if args.breakdown:
        breakdown(runs[f"vector_env B = {B}, ideal"][1], steps, args.repeats)


if __name__ == "__main__":
    main()

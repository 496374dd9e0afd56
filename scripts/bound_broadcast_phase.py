"""A lower bound on the broadcast phase, and so an upper bound on full / raw ``mj_step``, at the bench's cells.

    python scripts/bound_broadcast_phase.py [--sizes 500,1000] [--graphs ring,random]

Issue 17 asks the full loop to reach 60 % of raw ``mj_step`` at N = 500 and 1,000. Whatever the
code, every broadcast of agent w changes the consensus term ``C_r`` of w and of each neighbour r,
and the lazy store must then re-anchor row r: read ``B_r, D_r, C_r, xh^r`` and write ``B_r, D_r``
(N n entries each) and form its moments. This script measures

* per step, at the bench's cells (MuJoCo plant, coverage game, event trigger, 300 steps in, then
  200 steps): the broadcasts and the rows re-anchored (the union of the broadcasters' closed
  neighbourhoods);
* the cost per entry of that re-anchoring alone, in the fastest form found: one flat pass with
  floating-point reassociation allowed (``fastmath``, which would give up the bit-identity with
  the reference loop), against the strict IEEE pass the loop uses;
* raw ``mj_step`` of the same model.

The bound counts the re-anchoring only (no consensus update, edge terms, errors, gradient or
control), so ``raw / (raw + rows * N n * t_entry)`` is an upper bound on full / raw for any
implementation of the paper's algorithm with this estimate store on this machine.
"""
from __future__ import annotations

import argparse
import os
import time

import mujoco
import numba
import numpy as np

from robots_nash.app import bench
from robots_nash.model.communication import DynamicEvent
from robots_nash.physics.mujoco_plant import MuJoCoPlant
from robots_nash.sim.simulation import Simulation


def _kernel(fast: bool):
    @numba.njit(fastmath=fast, error_model="numpy")
    def rebase(B, D, C, X, m, g):
        bb = bd = dd = p = q = 0.0
        for c in range(B.size):
            b = B[c] + m * D[c]
            d = g * C[c]
            e = X[c] - b
            B[c] = b
            D[c] = d
            bb += b * b
            bd += b * d
            dd += d * d
            p += e * e
            q += e * d
        return bb + bd + dd + p + q
    return rebase


def entry_cost(width: int, rows: int = 64, reps: int = 30) -> dict:
    """Seconds per entry of re-anchoring ``rows`` rows of ``width`` entries (cold-ish: rows cycle)."""
    rng = np.random.default_rng(0)
    arrs = [rng.random((rows, width)) for _ in range(4)]
    out = {}
    for name, fast in (("strict", False), ("fastmath", True)):
        f = _kernel(fast)
        f(arrs[0][0], arrs[1][0], arrs[2][0], arrs[3][0], 0.0, 0.1)
        best = np.inf
        for _ in range(reps):
            t0 = time.perf_counter()
            for r in range(rows):
                f(arrs[0][r], arrs[1][r], arrs[2][r], arrs[3][r], 0.0, 0.1)
            best = min(best, (time.perf_counter() - t0) / (rows * width))
        out[name] = best
    return out


def cell_counts(N: int, kind: str) -> tuple[float, float, float]:
    """(broadcasts per step, rows re-anchored per step, raw mj_step s) at the bench's cell."""
    game, G = bench.coverage_game(N), bench.make_graph(kind, N)
    plant = MuJoCoPlant.build(N, 2, timestep_s=0.01, targets=game.targets)
    sim = Simulation(game, G, k=3, alpha=3, scheme=DynamicEvent(), duration_s=5.0, dt_s=0.01, plant=plant,
                     estimate_frames=2)
    sim.step(300)
    A = G.adjacency_sparse.tocsr()
    nbrs = [set(A.indices[A.indptr[i]:A.indptr[i + 1]].tolist()) | {i} for i in range(N)]
    n_b = rows = 0
    for _ in range(200):
        before = np.array(sim.broadcasts)
        sim.step(1)
        who = np.nonzero(np.array(sim.broadcasts) - before)[0]
        n_b += who.size
        rows += len(set().union(*(nbrs[w] for w in who))) if who.size else 0
    m, d = plant.model, plant.data
    mujoco.mj_step(m, d)
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(20):
            mujoco.mj_step(m, d)
        best = min(best, (time.perf_counter() - t0) / 20)
    return n_b / 200, rows / 200, best


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="500,1000")
    ap.add_argument("--graphs", default="ring,random")
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()}")
    for N in map(int, args.sizes.split(",")):
        t = entry_cost(2 * N)
        print(f"N = {N}: re-anchoring one entry: strict {t['strict'] * 1e9:.2f} ns, "
              f"fastmath {t['fastmath'] * 1e9:.2f} ns")
        for kind in args.graphs.split(","):
            nb, rows, raw = cell_counts(N, kind)
            bound = rows * 2 * N * t["fastmath"]
            print(f"  {kind:6s}: {nb:6.1f} broadcasts / step, {rows:6.1f} rows re-anchored / step; raw mj_step "
                  f"{raw * 1e6:7.1f} us; re-anchoring alone >= {bound * 1e6:7.1f} us (fastmath), "
                  f"{rows * 2 * N * t['strict'] * 1e6:7.1f} us (strict); full / raw <= {raw / (raw + bound):.0%}")
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()

"""Long runs keep memory bounded: recording is decimated, estimate snapshots are capped."""
import tracemalloc

import numpy as np
import pytest

from robots_nash import graphs
from robots_nash.model.communication import DynamicEvent
from robots_nash.model.games import CoverageGame
from robots_nash.sim.simulation import Simulation, simulate

BOUND_BYTES = 40 * 2**20  # stated bound for N = 100: 40 MiB of Python-tracked allocations


def peak_bytes(duration_s):
    rng = np.random.default_rng(0)
    N = 100
    g = CoverageGame(targets=rng.uniform(-3, 3, (N, 2)), beta=0.5, gamma=1.0, kappa=1.0,
                     x0=rng.uniform(-3, 3, (N, 2)))
    G = graphs.ring(N)
    tracemalloc.start()
    rec = simulate(g, G, k=3, alpha=3, scheme=DynamicEvent(), duration_s=duration_s, dt_s=0.01,
                   record_every=100, estimate_frames=50)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak, rec


def test_memory_does_not_grow_with_horizon():
    short, r1 = peak_bytes(5.0)
    long, r2 = peak_bytes(40.0)     # 8x the horizon (4000 steps of N = 100)
    assert len(r2.times_s) == 4000 // 100 + 1 and len(r2.estimates) <= 52
    assert long < BOUND_BYTES, long
    # growth: the event log and the decimated records only, not O(steps * N^2 n)
    assert long - short < 4 * 2**20, (short, long)


@pytest.mark.parametrize("store, arrays", [("eager", 3), ("lazy", 4)])
def test_footprint_counts_the_arrays_the_simulation_holds(store, arrays):
    """run_footprint's items against the arrays a Simulation allocates: the (N, N n) estimate arrays
    of the store and the network (3 eager, 4 lazy), and the record buffers (twice: a copied record)."""
    rng = np.random.default_rng(1)
    N = 40
    g = CoverageGame(targets=rng.uniform(-3, 3, (N, 2)), beta=0.5, gamma=1.0, kappa=1.0,
                     x0=rng.uniform(-3, 3, (N, 2)))
    sim = Simulation(g, graphs.ring(N), k=3, alpha=3, scheme=DynamicEvent(), duration_s=1.0, dt_s=0.01,
                     record_every=10, estimate_frames=20, estimates=store)
    big = [a for a in (*sim._store, sim._net.Xh, sim._net.C) if a.size == N * N * 2]
    assert len(big) == arrays
    fp, rec = sim.footprint, sim._rec
    assert fp["estimates"] == sum(a.nbytes for a in big)
    assert fp["records"] == 2 * (rec.times.nbytes + rec.pos.nbytes + rec.vel.nbytes)
    assert fp["snapshots"] == 2 * (rec.est_t.nbytes + rec.est_buf.nbytes)
    assert fp["event_log"] == rec.ev_s.nbytes + rec.ev_a.nbytes
    assert fp["total"] == sum(v for k, v in fp.items() if k != "total")

"""Reproduce Section V of the paper with the ideal plant and print markdown tables.

Usage: python scripts/reproduce_paper.py [--horizon 15] [--long 120]

Prints: the Table 2 analogue over the paper's horizon, next to the paper's numbers; the
time and broadcasts each scheme needs to reach 1e-2 and 1e-3 of the NE; the periodic
stability limit for dt = 0.01 and 0.001 s, decided from growth rates: the spectral radius
of the linearised one-period map (robots_nash.model.theory) next to a bisection on multiples of dt
by the growth rate fitted to simulated runs, and tau of Theorem 2.
"""
from __future__ import annotations

import argparse
import functools
import math

import numpy as np

from robots_nash import graphs
from robots_nash.model import theory
from robots_nash.model.communication import Continuous, DynamicEvent, Periodic, StaticEvent
from robots_nash.model.games import CournotGame
from robots_nash.model.nash import solve_nash
from robots_nash.sim.simulation import simulate

PAPER_TABLE2 = {"events": [78, 81, 88, 92, 84], "min": [0.05, 0.05, 0.04, 0.05, 0.05],
                "mean": [0.1906, 0.1848, 0.1686, 0.1628, 0.1783], "max": [0.62, 0.49, 0.52, 0.34, 0.53]}


def run(scheme, duration, dt=0.01, **kw):
    g, G = CournotGame.paper(), graphs.ring(5)
    ne = solve_nash(g).x
    return simulate(g, G, k=4, alpha=5, scheme=scheme, duration_s=duration, dt_s=dt,
                    nash_equilibrium=ne, **kw)


def table2(horizon: float, dt: float) -> str:
    rec = run(DynamicEvent(b=0.01, rho=3, eta0=1.0), horizon, dt)
    c, iv = rec.events.counts(), rec.events.intervals()
    rows = ["| Agent | " + " | ".join(str(i + 1) for i in range(5)) + " |", "|---" * 6 + "|"]
    rows.append("| Event times (ours) | " + " | ".join(str(int(x)) for x in c) + " |")
    rows.append("| Event times (paper) | " + " | ".join(str(x) for x in PAPER_TABLE2["events"]) + " |")
    for key in ("min", "mean", "max"):
        rows.append(f"| {key.capitalize()} interval (ours) | " + " | ".join(f"{x:.4g}" for x in iv[key]) + " |")
        rows.append(f"| {key.capitalize()} interval (paper) | "
                    + " | ".join(f"{x:g}" for x in PAPER_TABLE2[key]) + " |")
    return "\n".join(rows)


def convergence(long: float) -> str:
    rows = ["| scheme | time to 1e-2 (s) | broadcasts to 1e-2 | time to 1e-3 (s) | broadcasts to 1e-3 | "
            "broadcasts in 15 s | final error |",
            "|---|---|---|---|---|---|---|"]
    for sch in (Continuous(), Periodic(0.1), DynamicEvent(b=0.01, rho=3, eta0=1.0), StaticEvent()):
        rec = run(sch, long)
        t2, t3 = rec.time_to(1e-2), rec.time_to(1e-3)
        rows.append(f"| {sch.name} | {t2:.2f} | {rec.events.until(t2).sum()} | {t3:.2f} | "
                    f"{rec.events.until(t3).sum()} | {rec.events.until(15.0).sum()} | {rec.final_error:.2e} |")
    return "\n".join(rows)


@functools.cache
def growth_rate(period: float, dt: float, horizon: float = 60.0, eps: float = 1e-3, seed: int = 0) -> float:
    """Growth rate (1/s) of the deviation from the NE, fitted to the late half of a run.

    The run starts near the NE with every mode excited: x(0) = x* + eps N(0, 1) and
    estimates x(0) + eps N(0, 1) (seeded). The paper's x^i_j(0) = 0 would not do: it has
    no component along the estimate mode that loses stability first (see
    robots_nash.model.theory.grounded_consensus_period_limit), which then grows from round-off
    only. The deviation ||(x - x*, v, x^i_j - x*_j)|| is taken just after each broadcast;
    a least-squares line through its log over the second half of the horizon (or, when it
    grows, of the time until it reaches 1000 eps, still linear) gives the rate.
    """
    g, G = CournotGame.paper(), graphs.ring(5)
    ne = solve_nash(g).x
    N, n = ne.shape
    steps = int(round(period / dt))
    K = math.ceil(horizon / period)
    rng = np.random.default_rng(seed)
    x0 = ne + eps * rng.standard_normal(ne.shape)
    X0 = np.broadcast_to(x0, (N, N, n)) + eps * rng.standard_normal((N, N, n))
    rec = simulate(g, G, k=4, alpha=5, scheme=Periodic(period), duration_s=K * period, dt_s=dt, x0=x0,
                   estimates0=X0, nash_equilibrium=ne, record_every=steps, estimate_frames=K,
                   raise_on_divergence=False)
    m = min(len(rec.times_s), len(rec.estimate_times_s))  # one entry per broadcast
    dev = np.sqrt(((rec.positions[:m] - ne) ** 2).sum(axis=(1, 2)) + (rec.velocities[:m] ** 2).sum(axis=(1, 2))
                  + ((rec.estimates[:m] - ne) ** 2).sum(axis=(1, 2, 3)))
    big = np.flatnonzero(dev > 1e3 * eps)
    m = int(big[0]) if big.size else m
    late = slice(m // 2, m)
    return float(np.polyfit(rec.times_s[late], np.log(dev[late]), 1)[0])


def simulated_limit(dt: float) -> tuple[float, float]:
    """Bisection on multiples of dt by the sign of :func:`growth_rate`: (stable, unstable) Delta."""
    lo, hi = 1, int(round(0.3 / dt))  # in steps: lo decays, hi grows
    assert growth_rate(lo * dt, dt) < 0 < growth_rate(hi * dt, dt)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if growth_rate(mid * dt, dt) < 0:
            lo = mid
        else:
            hi = mid
    return lo * dt, hi * dt


def paper_start(period: float, dt: float, duration: float = 900.0) -> str:
    """What the paper's initial conditions show at ``period``: divergence time or final error."""
    rec = run(Periodic(period), duration, dt, record_every=100, estimate_frames=10, raise_on_divergence=False)
    if rec.diverged:
        return f"diverges at t = {rec.times_s[-1]:.1f} s"
    return f"error {rec.final_error:.1e} at {duration:g} s"


def stability_limit() -> str:
    """Theoretical vs simulated periodic stability limit for dt = 0.01 and 0.001 s."""
    g, G = CournotGame.paper(), graphs.ring(5)
    rows = ["| dt (s) | rho(0.1 s) | theory: largest stable / first unstable Delta (s), rho there | "
            "theory: rho = 1 at Delta (s) | 2/(alpha lambda_max) (s) | simulated: largest decaying / first "
            "growing Delta (s), rate there (1/s) | paper's start at the first unstable Delta |",
            "|---|---|---|---|---|---|---|"]
    for dt in (0.01, 0.001):
        lin = theory.linearise_sampled_loop(g, G, 4, 5, dt)
        lim = theory.periodic_stability_limit(g, G, 4, 5, dt, linearisation=lin)
        ok, bad = simulated_limit(dt)
        r_ok, r_bad = growth_rate(ok, dt), growth_rate(bad, dt)
        rows.append(f"| {dt:g} | {lin.spectral_radius(0.1):.5f} | {lim.largest_stable_s:.3f} / "
                    f"{lim.first_unstable_s:.3f}, {lim.rho_largest_stable:.5f} / {lim.rho_first_unstable:.5f} | "
                    f"{lim.crossing_s:.6f} | {lim.consensus_limit_s:.6f} | {ok:.3f} / {bad:.3f}, "
                    f"{r_ok:+.4f} / {r_bad:+.4f} (theory {math.log(lim.rho_largest_stable) / ok:+.4f} / "
                    f"{math.log(lim.rho_first_unstable) / bad:+.4f}) | {paper_start(bad, dt)} |")
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--horizon", type=float, default=15.0)
    ap.add_argument("--long", type=float, default=120.0)
    ap.add_argument("--dt", type=float, default=0.01)
    a = ap.parse_args()
    print(f"## Table 2 analogue (event-triggered, b = 0.01, rho = 3, eta0 = 1, dt = {a.dt} s, "
          f"horizon {a.horizon} s, x^i_j(0) = 0, v(0) = 0)\n")
    print(table2(a.horizon, a.dt))
    print(f"\n## Convergence (horizon {a.long} s, dt = 0.01 s)\n")
    print(convergence(a.long))
    g, G = CournotGame.paper(), graphs.ring(5)
    ne = solve_nash(g).x
    print("\n## Periodic stability limit (growth rates: linearised one-period map vs simulation)\n")
    print(stability_limit())
    print()
    paper = theory.Constants(0.601, 1.001, 1.001, 1.001, [], [], 0, "paper")
    for name, c in (("paper's w = 0.601, theta = 1.001", paper),
                    ("ours", theory.estimate_constants(g, nash_equilibrium=ne))):
        t = theory.tau_bound(4, 5, c.theta, G)
        tau = "undefined" if t["tau_s"] is None else f"{t['tau_s']:.4g} s"
        print(f"- tau of Theorem 2 with {name}: xi^2 = {t['xi_squared']:.4g} -> {tau}")


if __name__ == "__main__":
    main()

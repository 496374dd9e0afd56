"""Reproduce Section V of the paper with the ideal plant and print markdown tables.

Usage: python scripts/reproduce_paper.py [--horizon 15] [--long 120]

Prints: the Table 2 analogue over the paper's horizon, next to the paper's numbers; the
time and broadcasts each scheme needs to reach 1e-2 and 1e-3 of the NE; the largest
periodic Delta that still converges (bisection on multiples of dt) next to tau of Theorem 2.
"""
from __future__ import annotations

import argparse

from robots_nash import graphs, theory
from robots_nash.communication import Continuous, DynamicEvent, Periodic, StaticEvent
from robots_nash.errors import DivergenceError
from robots_nash.games import CournotGame
from robots_nash.nash import solve_nash
from robots_nash.simulate import simulate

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
        rows.append(f"| {key.capitalize()} interval (paper) | " + " | ".join(f"{x:g}" for x in PAPER_TABLE2[key]) + " |")
    return "\n".join(rows)


def convergence(long: float) -> str:
    rows = ["| scheme | time to 1e-2 (s) | broadcasts to 1e-2 | time to 1e-3 (s) | broadcasts to 1e-3 | broadcasts in 15 s | final error |",
            "|---|---|---|---|---|---|---|"]
    for sch in (Continuous(), Periodic(0.1), DynamicEvent(b=0.01, rho=3, eta0=1.0), StaticEvent()):
        rec = run(sch, long)
        t2, t3 = rec.time_to(1e-2), rec.time_to(1e-3)
        rows.append(f"| {sch.name} | {t2:.2f} | {rec.events.until(t2).sum()} | {t3:.2f} | "
                    f"{rec.events.until(t3).sum()} | {rec.events.until(15.0).sum()} | {rec.final_error:.2e} |")
    return "\n".join(rows)


def converges(period: float, dt: float, horizon: float) -> bool:
    try:
        rec = run(Periodic(period), horizon, dt)
    except DivergenceError:
        return False
    return bool(rec.final_error < 1e-3)


def largest_period(dt: float, horizon: float) -> tuple[float, float]:
    lo, hi = 1, int(round(0.3 / dt))  # in steps: lo converges, hi does not
    assert converges(lo * dt, dt, horizon) and not converges(hi * dt, dt, horizon)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if converges(mid * dt, dt, horizon):
            lo = mid
        else:
            hi = mid
    return lo * dt, hi * dt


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
    print("\n## Largest periodic Delta that converges (to 1e-3 within 200 s)\n")
    for dt in (0.01, 0.001):
        ok, bad = largest_period(dt, 200.0)
        print(f"- dt = {dt} s: Delta = {ok:.3f} s converges, {bad:.3f} s does not")
    for name, c in (("paper's w = 0.601, theta = 1.001", theory.Constants(0.601, 1.001, 1.001, 1.001, [], [], 0, "paper")),
                    ("ours", theory.estimate_constants(g, nash_equilibrium=ne))):
        t = theory.tau_bound(4, 5, c.theta, G)
        tau = "undefined" if t["tau_s"] is None else f"{t['tau_s']:.4g} s"
        print(f"- tau of Theorem 2 with {name}: xi^2 = {t['xi_squared']:.4g} -> {tau}")

if __name__ == "__main__":
    main()

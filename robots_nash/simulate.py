"""``robots_nash.simulate``: the public entry points of the one loop, kept at their old address.

Everything lives in :mod:`robots_nash.sim` (:class:`~robots_nash.sim.Simulation`,
:func:`~robots_nash.sim.simulate`); this module only re-exports it.
"""
from .sim.simulation import LAZY_MIN_AGENTS, RunOptions, Simulation, initial_estimates, simulate

__all__ = ["LAZY_MIN_AGENTS", "RunOptions", "Simulation", "initial_estimates", "simulate"]

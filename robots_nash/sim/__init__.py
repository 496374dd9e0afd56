"""The one simulation loop: typed state (:mod:`.forms`, built by :mod:`.build` within the memory
budget of :mod:`.budget`), compiled phases (:mod:`.phases`), the compiled driver (:mod:`.loop`) and
the steppable :class:`Simulation` (:mod:`.simulation`, with :mod:`.influence` and :mod:`.recording`)."""
from .simulation import RunOptions, Simulation, initial_estimates, simulate

__all__ = ["RunOptions", "Simulation", "initial_estimates", "simulate"]

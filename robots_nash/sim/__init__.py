"""The one simulation loop: typed state (:mod:`.forms`), compiled phases (:mod:`.phases`), the
compiled driver (:mod:`.loop`) and the steppable :class:`Simulation` (:mod:`.simulation`)."""
from .simulation import RunOptions, Simulation, initial_estimates, simulate

__all__ = ["RunOptions", "Simulation", "initial_estimates", "simulate"]

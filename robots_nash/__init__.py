"""robots_nash: distributed Nash-equilibrium seeking robots with discrete-time communication.

The layers, each importing only those below it::

    app      the command line, scenario files, outputs, plots, tables, sweeps, benchmark
    render   overlays, video, headless GL
    physics  MuJoCo: the scene and the MuJoCo plant
    sim      the one loop: typed state, compiled phases, driver, Simulation, plants, RunRecord
    model    the paper's mathematics: games, graphs, rule, schemes, network, NE, theory

The names most scripts need are re-exported here; everything else is imported from its layer
(``robots_nash.model.games``, ``robots_nash.sim.simulation``, ...).

Importing the package never imports MuJoCo or creates a GL context. On a machine without a
display it sets ``MUJOCO_GL`` to a working headless backend (EGL, else OSMesa) *unless the
user set it*, because MuJoCo reads that variable once, at its first import
(:func:`robots_nash.render.glbackend.choose_backend`).
"""
import os as _os

from .render.glbackend import choose_backend as _choose_backend

if not (_os.environ.get("DISPLAY") or _os.environ.get("WAYLAND_DISPLAY")):
    _choose_backend()

from .errors import DivergenceError, ParameterError, RobotsNashError  # noqa: E402
from .model import graphs  # noqa: E402
from .model.communication import Continuous, DynamicEvent, Periodic, Scheme, StaticEvent, make_scheme  # noqa: E402
from .model.games import CournotGame, CoverageGame, Game, QuadraticGame  # noqa: E402
from .model.nash import solve_nash  # noqa: E402
from .model.network import Faults  # noqa: E402
from .model.theory import theory_report  # noqa: E402
from .sim.plant import IdealPlant, Plant  # noqa: E402
from .sim.record import EventLog, RunRecord  # noqa: E402
from .sim.simulation import RunOptions, Simulation, simulate  # noqa: E402


def _notebook_viewer():
    """How a RunRecord draws itself in Jupyter (the app layer's, handed down from the top level)."""
    from .app import notebook

    return notebook


from .sim import record as _record  # noqa: E402

_record.set_viewer(_notebook_viewer)

__version__ = "0.1.0"
__all__ = ["Continuous", "CournotGame", "CoverageGame", "DivergenceError", "DynamicEvent", "EventLog", "Faults",
           "Game", "IdealPlant", "ParameterError", "Periodic", "Plant", "QuadraticGame", "RobotsNashError",
           "RunOptions", "RunRecord", "Scheme", "Simulation", "StaticEvent", "graphs", "make_scheme", "simulate",
           "solve_nash", "theory_report"]

"""Restarting a team of :mod:`robots_nash.env.vector` in place: the state of ``Simulation.reset`` without
rebuilding it.

An autoreset of the vector environment restarts a team on the same game and graph with a new start
``x0``. :meth:`Simulation.reset <robots_nash.sim.simulation.Simulation.reset>` then builds every form of
the run again (about 0.5 ms at N = 8, a quarter of a 64-team step when episodes last 200 steps).
:class:`TeamStart` keeps a copy of every array the loop writes (network, estimate store, work arrays,
scheme, plant, safety form and counters) as it stood after a full reset, before the loop's first
phase; a restart copies them back into the live arrays and writes what depends on ``x0`` through the
same functions as ``Simulation.reset`` (:func:`~robots_nash.sim.build.initial_estimates`, the plant's
own ``reset``, :func:`~robots_nash.sim.phases.reset_network`). The loop's arrays stay the same
objects, so the batch's typed Lists of loop arguments and views stay valid.

It applies where nothing else of the reset depends on ``x0`` or on the run so far: a perfect network,
the eager estimate store, no Python hook (game, scheme or plant), no safety filter, a plant that keeps
no record of its own; otherwise :func:`team_start` gives None and the team is reset in full.
``tests/env/test_vector_reset.py`` checks that both give the same state, bit for bit.
"""
from __future__ import annotations

import numpy as np

from ..errors import check_array
from ..sim import phases as ph
from ..sim.build import initial_estimates, plant_form
from ..sim.plant import check_state_shape
from ..sim.status import Status
from . import batch

try:
    from numba import typed
except ImportError as exc:  # pragma: no cover - numba is a dependency of the loop
    raise ImportError(f"robots_nash.env.restart needs numba ({exc})") from exc

__all__ = ["TeamStart", "live_forms", "team_start"]

#: The plant form's fields that are numbers (a restart keeps the form only if they are unchanged).
_PLANT_SCALARS = ("kind", "hook", "c_step", "scale", "substeps", "step_fn", "model", "data", "map", "lookahead")


def live_forms(sim) -> tuple:
    """The forms of ``sim`` whose arrays the loop writes and ``Simulation.reset`` builds again."""
    return sim._scheme_form, sim._plant_form, sim._net, sim._store, sim._work, sim._safety, sim._ctr


def _arrays(forms) -> list[np.ndarray]:
    """Every distinct array of ``forms`` (NamedTuples of arrays and numbers, or arrays), in field order."""
    out, seen = [], set()
    for f in forms:
        for a in ([f] if isinstance(f, np.ndarray) else list(f)):
            if isinstance(a, np.ndarray) and id(a) not in seen:
                seen.add(id(a))
                out.append(a)
    return out


def team_start(sim) -> TeamStart | None:
    """A :class:`TeamStart` of ``sim`` just reset (``Simulation.reset`` and ``set_controls``, before
    ``step_to_control``), or None when an in-place restart would not give the state of a full reset."""
    opt, net = sim.options, sim._net
    if (net.faulty or sim._par.lazy or sim.tracked or sim.topology is not None or opt.safety is not None
            or sim._game_form.hook or sim._scheme_form.hook or sim._plant_form.hook
            or callable(getattr(sim.plant, "start_record", None))):
        return None
    return TeamStart(sim, [a for a in _arrays(live_forms(sim)) if a.flags.writeable])  # nothing writes the others


class TeamStart:
    """The arrays of a team at t = 0 (as :func:`team_start` takes them), to restart it in place."""

    def __init__(self, sim, arrays: list[np.ndarray]):
        self.forms, self.rec = live_forms(sim), sim._rec
        self._groups: dict[str, tuple] = {}  # dtype -> typed Lists of the flat live arrays and their copies
        self._saved = []  # the few that are not contiguous: copied by numpy
        for a in arrays:
            if not a.size:
                continue
            if not a.flags.c_contiguous:
                self._saved.append((a, a.copy()))
                continue
            live, saved = self._groups.setdefault(a.dtype.str, (typed.List(), typed.List()))
            live.append(a.reshape(-1))
            saved.append(a.copy().reshape(-1))
        # a plant whose form is its own live buffers (the ideal plant) is reset by its reset() alone
        f, new = sim._plant_form, plant_form(sim.plant, sim.dt_s, sim.n_agents, sim.dim)
        self._live_plant = all(getattr(new, k) is getattr(f, k) for k in ("P", "V", "U"))

    def fits(self, sim) -> bool:
        """True while ``sim`` still runs on the forms this start was taken of (no buffer grown, no
        full reset since; the records are not restored, but the batch's loop arguments hold them)."""
        return sim._rec is self.rec and all(a is b for a, b in zip(live_forms(sim), self.forms))

    def restart(self, sim, x0: np.ndarray) -> bool:
        """Put ``sim`` back at t = 0 from ``x0`` (N, n), as ``sim.reset(x0=x0)`` followed by
        ``set_controls(zeros)`` would; False if the plant's form changed (then reset it in full)."""
        N, n = sim.n_agents, sim.dim
        x0 = check_state_shape("x0", check_array("x0", x0), N, n).copy()
        X0 = initial_estimates(sim.options.estimates0, x0).reshape(N, N * n)  # refuses a bad x0 first
        for live, saved in self._groups.values():
            batch.restore(live, saved)
        for live, saved in self._saved:
            np.copyto(live, saved)
        sim.plant.reset(x0, sim.v0)
        if not (self._live_plant or self._same_plant(sim)):
            return False
        sim.x0 = x0
        net, w = sim._net, sim._work
        net.Xh[...] = X0  # everyone has broadcast X0 at t = 0 (build_net), the eager store holds it
        sim._store.X[...] = X0
        ph.reset_network(net)
        w.x[...] = x0
        w.v[...] = sim.v0
        sim.status = Status.RUNNING
        return True

    def _same_plant(self, sim) -> bool:
        """The plant's form after its reset is the live one, or has its numbers: its buffers are then
        copied into the live ones."""
        old = sim._plant_form
        new = plant_form(sim.plant, sim.dt_s, sim.n_agents, sim.dim)
        if new is old:
            return True
        if any(getattr(new, k) != getattr(old, k) for k in _PLANT_SCALARS):
            return False
        for k in ("P", "V", "U", "offset", "alarm"):
            a, b = getattr(old, k), getattr(new, k)
            if a is not b:
                if a.shape != b.shape:
                    return False
                a[...] = b
        return True

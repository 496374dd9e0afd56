"""The one loop: a compiled driver that calls the phases of :mod:`robots_nash.sim.phases`.

Time is discretised with step ``dt``. At each step boundary ``t_s = s dt``:

1. read ``x, v`` from the plant; own estimates are the true strategies (``x^i_i = x_i``);
2. communication (after t = 0): a graph that changes takes this step's edge set
   (:mod:`robots_nash.model.topology`), messages due now arrive (faults), the scheme decides who
   broadcasts (eq. ``der`` for the event rules; the ends of links that formed broadcast too: the
   handshake), broadcasters set ``xh^i = x^i`` and the consensus terms and the disagreement are
   updated;
3. check for divergence and record;
4. eq. ``dsur`` gives ``u`` (with the kink selection, and any control override), the safety
   filter (when on) minimally changes it to keep robots apart and inside the arena, the
   estimates advance over the step (``xh`` held), eq. ``eta`` advances, and the plant is
   stepped with ``u`` held (a C-stepped plant that raises an instability alarm, such as MuJoCo
   ignoring a huge control, ends the run as diverged at the next step).

The last boundary ``t = duration_s`` is evaluated too (steps 1-3), so a periodic scheme
broadcasts exactly ``floor(duration_s / period_s)`` times after t = 0.
With ``estimate_frames = None`` the record step keeps no estimate snapshots (an empty buffer).

:func:`advance` runs steps until ``s_end`` with no Python in between. Where an object has no
compiled form (a game, scheme or plant of your own), :func:`advance` stops at that object's
one hook point and returns a ``NEED_*`` status; :class:`~robots_nash.sim.simulation.Simulation`
calls the Python method and calls :func:`advance` again, which resumes in the same step
(the phase is kept in the counters). Every run goes through this one driver.
"""
from __future__ import annotations

from ..model.communication import SCHEME_EVENT, SCHEME_PYTHON
from ..model.compiled import njit
from ..model.games import GAME_PYTHON
from ..model.topology import TOPO_FIXED
from . import phases as ph
from .forms import Counter
from .plant import PLANT_PYTHON
from .status import Status

__all__ = ["AT_CONTROL", "DIVERGED", "EVENTS_FULL", "FINISHED", "GRAPH_FULL", "NEED_DECISION", "NEED_GRADIENT",
           "NEED_PLANT_STEP", "NEED_SCHEME_ADVANCE", "QUEUE_FULL", "RUNNING", "advance"]

#: What :func:`advance` returns (:class:`~robots_nash.sim.status.Status`, as plain ints for the compiled code).
RUNNING, FINISHED, DIVERGED = int(Status.RUNNING), int(Status.FINISHED), int(Status.DIVERGED)
EVENTS_FULL, QUEUE_FULL, GRAPH_FULL = int(Status.EVENTS_FULL), int(Status.QUEUE_FULL), int(Status.GRAPH_FULL)
NEED_DECISION, NEED_GRADIENT = int(Status.NEED_DECISION), int(Status.NEED_GRADIENT)
NEED_SCHEME_ADVANCE, NEED_PLANT_STEP = int(Status.NEED_SCHEME_ADVANCE), int(Status.NEED_PLANT_STEP)
#: Paused where eq. ``dsur`` is about to compute the control (``ctr[Counter.PAUSE]``).
AT_CONTROL = int(Status.AT_CONTROL)
#: Where a step resumes (``ctr[Counter.PHASE]``).
PH_START, PH_DECIDED, PH_GRADIENT, PH_SCHEME, PH_PLANT = 0, 1, 2, 3, 4

_STEP, _PHASE, _NWHO, _EVENTS, _PAUSE = Counter.STEP, Counter.PHASE, Counter.NWHO, Counter.EVENTS, Counter.PAUSE


@njit
def _broadcast(s, nw, par, game, net, store, work):
    """Phase 2 after the decision: send, then re-anchor what changed and the senders' errors."""
    if net.faulty:
        ph.send_faulty(s, nw, par, net, store, work)
    else:
        ph.broadcast_perfect(s, nw, par, net, store, work)
    ph.rebase_marked(s, par, store, net, game, work.mark)
    for q in range(nw):
        w = work.who[q]
        work.err2[w] = ph.row_error2(w, s, par, store, net, work.x)


@njit
def advance(s_end, par, game, scheme, net, topo, store, plant, rec, work, safety, ctr):
    """Advance the run from step ``ctr[STEP]`` (and phase ``ctr[PHASE]``) towards ``s_end``.

    Parameters
    ----------
    s_end : int
        Stop before reading step ``s_end`` (``RUNNING``).
    par : Params; game : GameForm; scheme : SchemeForm; net : Net; store : Store;
    plant : PlantForm; rec : Records; work : Work
        The typed state (:mod:`robots_nash.sim.forms`); updated in place.
    topo : TopologyForm
        The graph's changes (:class:`~robots_nash.model.topology.TopologyForm`; skipped for a
        fixed graph).
    safety : SafetyForm
        The safety filter (:class:`~robots_nash.model.safety.SafetyForm`; skipped when ``safety.on``
        is False).
    ctr : (Counter.SIZE,) int64
        Counters: step, records, snapshots, events, phase, broadcasters this step, the
        convergence steps (``Counter.CONV``) and the pause: ``ctr[PAUSE] = s + 1`` stops step
        ``s`` after its communication instant and gradients, just before eq. ``dsur``
        (``AT_CONTROL``; the counter is cleared).

    Returns
    -------
    int
        ``RUNNING``, ``FINISHED`` (the last step was recorded), ``DIVERGED`` (the state at
        ``ctr[STEP]`` was not finite or beyond ``par.bound``, or the C-stepped plant raised an
        instability alarm stepping to it; nothing of it was recorded),
        ``EVENTS_FULL`` / ``QUEUE_FULL`` (grow the event buffers / the message pool and call
        again), ``GRAPH_FULL`` (grow the changing graph's arrays and call again),
        ``AT_CONTROL`` (the pause asked for; calling again resumes), or ``NEED_*``: call the
        Python hook of that object, then call again.
    """
    s, phase = ctr[_STEP], ctr[_PHASE]
    while True:
        if phase == PH_START:
            if s >= s_end:
                ctr[_STEP], ctr[_PHASE] = s, PH_START
                return RUNNING
            ph.read_plant(par, plant, store, work)
            ctr[_NWHO] = 0
            if s > 0:
                if not par.every_step and ctr[_EVENTS] + work.who.size > rec.ev_s.size:
                    ctr[_STEP] = s
                    return EVENTS_FULL
                if topo.kind != TOPO_FIXED and s % topo.every == 0:
                    if ph.update_topology(s, par, topo, net, plant, scheme, store, game, work) < 0:
                        ctr[_STEP] = s
                        return GRAPH_FULL
                if net.faulty and ph.deliver(s, net):
                    work.mark[:] = 1
                    ph.rebase_marked(s, par, store, net, game, work.mark)
                if scheme.kind >= SCHEME_EVENT:  # event, static and Python schemes read them
                    ph.all_errors(s, par, store, net, work)
                phase = PH_DECIDED
                if scheme.kind == SCHEME_PYTHON:
                    ctr[_STEP], ctr[_PHASE] = s, phase
                    return NEED_DECISION
                ctr[_NWHO] = ph.decide(s, scheme, net, work)
            phase = PH_DECIDED
        if phase == PH_DECIDED:
            if topo.hs_pending[0]:
                ctr[_NWHO] = ph.merge_handshakes(topo, work, ctr[_NWHO])
            nw = ctr[_NWHO]
            if net.faulty and nw > 0 and net.q_nfree[0] < net.ei.size:
                ctr[_STEP], ctr[_PHASE] = s, PH_DECIDED
                return QUEUE_FULL
            if nw > 0:
                _broadcast(s, nw, par, game, net, store, work)
                ph.log_events(s, nw, par, rec, work, ctr)
            if topo.stale_pending[0]:
                ph.rebase_stale(s, par, store, net, game, topo, work, nw)
            if not ph.check_and_record(s, par, store, rec, work, ctr):
                ctr[_STEP], ctr[_PHASE] = s, PH_DECIDED
                return DIVERGED
            if s == par.n_steps:
                ctr[_STEP], ctr[_PHASE] = s, PH_DECIDED
                return FINISHED
            phase = PH_GRADIENT
            if game.kind == GAME_PYTHON:
                ctr[_STEP], ctr[_PHASE] = s, phase
                return NEED_GRADIENT
            ph.game_gradient(s, par, game, store, work)
        if phase == PH_GRADIENT:
            if ctr[_PAUSE] == s + 1:
                ctr[_PAUSE] = 0
                ctr[_STEP], ctr[_PHASE] = s, PH_GRADIENT
                return AT_CONTROL
            ph.control(par, game, net, work)
            if safety.on:
                ph.safety_filter(safety, work, ctr)
            ph.advance_estimates(par, store, net)
            phase = PH_SCHEME
            if scheme.kind == SCHEME_PYTHON:
                ctr[_STEP], ctr[_PHASE] = s, phase
                return NEED_SCHEME_ADVANCE
            ph.eta_step(scheme, net, work)
        if phase == PH_SCHEME:
            phase = PH_PLANT
            if plant.kind == PLANT_PYTHON:
                ctr[_STEP], ctr[_PHASE] = s, phase
                return NEED_PLANT_STEP
            if not ph.plant_step(par, plant, work):  # the C step's plant went unstable
                ctr[_STEP], ctr[_PHASE] = s + 1, PH_DECIDED
                return DIVERGED
        s += 1
        phase = PH_START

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

The driver never asks which scheme, game or plant it runs: it reads what their forms say they
do. ``hook`` (scheme, game, plant): stop at the hook point; the scheme's ``reads_errors``: compute
the trigger errors; the scheme's ``every`` / ``trigger`` / ``dynamic`` steer eqs. ``der`` and
``eta`` (:mod:`robots_nash.sim.phases.trigger`); the plant's ``map`` and ``c_step`` how it is
read, actuated and stepped (:mod:`robots_nash.sim.phases.io`). A new scheme or plant builds its
form; it edits nothing here. A status that must grow a buffer resumes at the start of its step.
"""
from __future__ import annotations

from ..model.compiled import njit, njit_callee, njit_inline
from ..model.topology import TOPO_FIXED
from . import phases as ph
from .forms import Counter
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


@njit_inline
def _at(ctr, s, phase, status):
    """Keep where the step resumes (``ctr[STEP]``, ``ctr[PHASE]``) and return ``status``."""
    ctr[_STEP], ctr[_PHASE] = s, phase
    return status


# The step's parts stay in one body. The phases called at every step are inlined into it
# (numba's ``inline="always"``): a call passes every field of the state's NamedTuples, hundreds of
# words, and inlining them made N = 5 1.3x faster than a call each (scripts/bench_against.py).
# Wrapping the body's own parts in inlined helpers that take the NamedTuples instead made N = 5
# 2.3x slower (measured 0.44x), so the driver keeps its branches here. What a run may lack (a
# changing graph, faulty links, the safety filter: None) is tested in the small helpers below,
# inlined on numba's IR: numba prunes an ``is None`` branch on the driver's argument before typing,
# so nothing of them is left for None, and the driver's own branches stay under the complexity
# target. Compiled as functions of their own instead, they cost about 0.5-1 s of CPU each to compile
# cold (LLVM inlined them, so the machine code was the same; scripts/compile_cost.py).
@njit_inline
def _events_full(every_step, n_events, n_agents, capacity):
    """The event log may not hold this step's broadcasts (a scheme that logs them)."""
    return not every_step and n_events + n_agents > capacity


@njit_inline
def _graph_full(s, par, topo, net, plant, scheme, work):
    """A changing graph takes its edge set at this step, if due; True when its arrays are full (never
    for a fixed graph, ``topo`` None)."""
    if topo is None:
        return False
    return s % topo.every == 0 and ph.update_topology(s, par, topo, net, plant, scheme, work) < 0


@njit_inline
def _full(s, par, topo, net, plant, scheme, rec, work, ctr):
    """``EVENTS_FULL`` or ``GRAPH_FULL`` when that buffer must grow before step ``s``, else ``RUNNING``."""
    if _events_full(par.every_step, ctr[_EVENTS], work.who.size, rec.ev_s.size):
        return EVENTS_FULL
    return GRAPH_FULL if _graph_full(s, par, topo, net, plant, scheme, work) else RUNNING


@njit_inline
def _queue_short(faults, nw):
    """The message pool may not hold this step's faulty broadcasts (one message per edge); never
    without faulty links (``faults`` None)."""
    if faults is None:
        return False
    return nw > 0 and faults.q_nfree[0] < faults.ei.size


@njit_inline
def _arrivals(s, par, store, faults, game, work):
    """The faulty links' messages due now arrive (nothing without faulty links, ``faults`` None)."""
    if faults is not None:
        ph.arrivals(s, par, store, faults, game, work)


@njit_inline
def _handshakes(topo, work, nw):
    """This step's broadcasters with the ends of links that formed (the handshake; ``nw`` for a
    fixed graph, ``topo`` None)."""
    if topo is None:
        return nw
    return ph.merge_handshakes(topo, work, nw) if topo.hs_pending[0] else nw


@njit_inline
def _stale(s, par, store, net, game, topo, work, nw):
    """Re-anchor the rows a changing graph left stale (none for a fixed graph, ``topo`` None)."""
    if topo is not None and topo.stale_pending[0]:
        ph.rebase_stale(s, par, store, net, game, topo, work, nw)


@njit_inline
def _record(s, par, store, rec, work, ctr):
    """Check and record step ``s``: ``DIVERGED`` (nothing kept), ``FINISHED`` (the last step) or ``RUNNING``."""
    if not ph.check_and_record(s, par, store, rec, work, ctr):
        return DIVERGED
    return FINISHED if s == par.n_steps else RUNNING


@njit_inline
def _filter(safety, work, ctr):
    """The safety filter on this step's control (none when off, ``safety`` None)."""
    if safety is not None:
        ph.safety_filter(safety, work, ctr)


@njit_callee
def _broadcast(s, nw, par, game, net, faults, store, rec, work, ctr, agg):
    """Phase 2 after the decision: send, re-anchor what changed and the senders' errors, log (the
    aggregate estimator, ``agg`` not None: :func:`~robots_nash.sim.phases.agg_broadcast`)."""
    if agg is not None:
        ph.agg_broadcast(s, nw, par, net, agg, rec, work, ctr)
    else:
        if faults is not None:
            ph.send_faulty(s, nw, par, faults, store, work)
        else:
            ph.broadcast_perfect(s, nw, par, net, store, work)
        ph.rebase_marked(s, par, store, net, game, work.mark)
        for q in range(nw):
            w = work.who[q]
            work.err2[w] = ph.row_error2(w, s, par, store, net, work.x)
        ph.log_events(s, nw, par, rec, work, ctr)


def advance(s_end, par, game, scheme, net, topo, store, plant, rec, work, safety, ctr, agg=None):
    """Advance the run from step ``ctr[STEP]`` (and phase ``ctr[PHASE]``) towards ``s_end`` (stop before
    reading step ``s_end``).

    The state (:mod:`robots_nash.sim.forms`: ``par``, ``net``, ``store``, ``rec``, ``work``), the forms
    (``game``, ``scheme``, ``plant``; ``topo``, skipped for a fixed graph; ``safety``, skipped when not
    ``on``) and the counters ``ctr`` (:class:`~robots_nash.sim.forms.Counter`; ``ctr[PAUSE] = s + 1``
    pauses step ``s`` just before eq. ``dsur``) are updated in place.

    Returns a :class:`~robots_nash.sim.status.Status` as an int: ``RUNNING``, ``FINISHED`` (the last step
    was recorded), ``DIVERGED`` (the state at ``ctr[STEP]`` was not finite or beyond ``par.bound``, or the
    C-stepped plant raised its alarm stepping to it; nothing of it recorded), ``EVENTS_FULL`` /
    ``QUEUE_FULL`` / ``GRAPH_FULL`` (grow that buffer and call again), ``AT_CONTROL`` (the pause asked
    for), or ``NEED_*`` (call that object's Python hook, then call again).

    ``agg`` is the aggregate estimator's state (:class:`~robots_nash.model.estimators.AggregateForm`,
    ``rule.estimator = "aggregate"``: ``store`` is then unused and ``net`` holds the tracking
    variables' broadcasts, :mod:`robots_nash.sim.phases.aggregate`), or None: the paper's estimates.

    The compiled driver :func:`_advance` takes the faulty links, a changing graph, the safety
    filter and the aggregate estimator as None when the run has none of them: numba then drops
    those phases before typing them (the estimator's too, :mod:`robots_nash.sim.phases.estimator`),
    so a run compiles (and caches) only the phases it uses, one specialisation per combination
    (``scripts/compile_cost.py``: about 30 s of CPU for a coverage run, cold).
    """
    return _advance(s_end, par, game, scheme, net, net if net.faulty else None,
                    None if topo.kind == TOPO_FIXED else topo, store, plant, rec, work,
                    safety if safety.on else None, ctr, agg)


@njit
def _advance(s_end, par, game, scheme, net, faults, topo, store, plant, rec, work, safety, ctr, agg):
    """:func:`advance`, compiled; ``faults`` (the ``net`` when its links are faulty), ``topo``,
    ``safety`` and ``agg`` are None for a perfect network, a fixed graph, no safety filter and the
    paper's estimates."""
    s, phase = ctr[_STEP], ctr[_PHASE]
    while True:
        if phase == PH_START:
            if s >= s_end:
                return _at(ctr, s, PH_START, RUNNING)
            ph.read_plant(par, plant, store, work)
            ctr[_NWHO] = 0
            if s > 0:  # every agent broadcast at t = 0 already (the initial network)
                full = _full(s, par, topo, net, plant, scheme, rec, work, ctr)
                if full != RUNNING:
                    return _at(ctr, s, PH_START, full)
                _arrivals(s, par, store, faults, game, work)
                if scheme.reads_errors:
                    ph.est_errors(s, par, store, net, work, agg)
                if scheme.hook:
                    return _at(ctr, s, PH_DECIDED, NEED_DECISION)
                ctr[_NWHO] = ph.decide(s, scheme, net, work)
            phase = PH_DECIDED
        if phase == PH_DECIDED:
            ctr[_NWHO] = _handshakes(topo, work, ctr[_NWHO])
            nw = ctr[_NWHO]
            if _queue_short(faults, nw):
                return _at(ctr, s, PH_DECIDED, QUEUE_FULL)
            if nw > 0:
                _broadcast(s, nw, par, game, net, faults, store, rec, work, ctr, agg)
            _stale(s, par, store, net, game, topo, work, nw)
            recorded = _record(s, par, store, rec, work, ctr)
            if recorded != RUNNING:
                return _at(ctr, s, PH_DECIDED, recorded)
            phase = PH_GRADIENT
            if game.hook:
                return _at(ctr, s, phase, NEED_GRADIENT)
            ph.est_gradient(s, par, game, store, work, agg)
        if phase == PH_GRADIENT:
            if ctr[_PAUSE] == s + 1:
                ctr[_PAUSE] = 0
                return _at(ctr, s, PH_GRADIENT, AT_CONTROL)
            ph.est_control(par, game, net, work, agg)  # the aggregate's: eq. agg-u, and eq. agg-z over the step
            _filter(safety, work, ctr)
            ph.est_advance(par, store, net, agg)
            phase = PH_SCHEME
            if scheme.hook:
                return _at(ctr, s, phase, NEED_SCHEME_ADVANCE)
            ph.eta_step(scheme, net, work)
        if phase == PH_SCHEME:
            phase = PH_PLANT
            if plant.hook:
                return _at(ctr, s, phase, NEED_PLANT_STEP)
            if not ph.plant_step(par, plant, work):  # the C step's plant went unstable
                return _at(ctr, s + 1, PH_DECIDED, DIVERGED)
        s += 1
        phase = PH_START

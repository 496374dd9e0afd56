"""A steppable simulation: the one thing the CLI, the viewer, the environment and the tests drive.

:class:`Simulation` owns the typed state of a run (:mod:`robots_nash.sim.forms`, built by
:mod:`robots_nash.sim.build` within the memory budget of :mod:`robots_nash.sim.budget`),
advances it with the one compiled loop (:func:`robots_nash.sim.loop.advance`), answers the
loop's hook requests for Python objects (a game, scheme or plant of your own), and offers
read-only views of the state. Control overrides, pushes and a change of scheme come from
:class:`~robots_nash.sim.influence.OutsideInfluence`, the
:class:`~robots_nash.sim.record.RunRecord` so far from :class:`~robots_nash.sim.recording.Recorder`.
:func:`simulate` is a thin call of it.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import DivergenceError, ParameterError, check_array, check_positive
from ..model.communication import Scheme
from ..model.estimators import aggregate_form, check_estimator, tracked_width
from ..model.games import GAME_AGGREGATIVE, Game, own_entries
from ..model.graphs import Graph
from ..model.rule import StrategyRule
from ..model.safety import STAT_FIELDS, SafetyFilter
from ..model.topology import TOPO_FIXED, Topology, grow
from . import compile_notice
from . import loop as L
from . import phases as ph
from .budget import (
    LAZY_MIN_AGENTS,
    MEMORY_LIMIT_BYTES,
    RECORD_LIMIT_BYTES,
    eager_limit_agents,
    estimate_schedule,
    memory_advice,
    run_footprint,
)
from .build import (
    build_net,
    build_params,
    build_records,
    build_store,
    build_work,
    check_types,
    choose_store,
    grow_edges,
    grow_queue,
    initial_estimates,
    plant_form,
    safety_form,
    topology_form,
    tracked_ne,
)
from .forms import Counter, Net
from .influence import OutsideInfluence
from .plant import IdealPlant, Plant, check_state_shape, strategies
from .record import RunRecord
from .recording import Recorder
from .run_options import RunOptions
from .status import GROW, HOOKS, Status

__all__ = ["LAZY_MIN_AGENTS", "MAX_CHUNK_STEPS", "MEMORY_LIMIT_BYTES", "RECORD_LIMIT_BYTES", "NetworkView",
           "RunOptions", "Simulation", "build_net", "eager_limit_agents", "estimate_schedule", "finish",
           "grow_edges", "grow_queue", "initial_estimates", "memory_advice", "run_footprint", "simulate"]

#: The compiled loop returns to Python at least this often (Ctrl-C, progress).
MAX_CHUNK_STEPS = 2000

compile_notice.install()  # a first run says on stderr that it compiles the loop (compile_notice.set_enabled)


class NetworkView:
    """Read-only views of the network for a Python scheme: ``Xhat``, ``C`` (N, N, n), ``dis`` (N,)
    (the aggregate estimator: ``Xhat``, ``C`` (N, m), the tracking variables' broadcasts)."""

    def __init__(self, net: Net, N: int, n: int, tracked: int = 0):
        shape = (N, N, n) if not tracked else (N, tracked)
        self.Xhat = _readonly(net.Xh.reshape(shape))
        self.C = _readonly(net.C.reshape(shape))
        self.dis = _readonly(net.dis)


def _readonly(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


class Simulation(OutsideInfluence, Recorder):
    """Eq. ``dsur`` under a communication scheme on a plant, advanced step by step.

    Parameters
    ----------
    game, graph : Game, Graph
        The game and the communication graph (validated objects).
    k, alpha : float
        Rule gains, both > 0 (1/s).
    scheme : Scheme
        Communication scheme (:mod:`robots_nash.model.communication`).
    duration_s, dt_s : float
        Horizon and step (s); ``duration_s / dt_s`` is rounded to whole steps.
    plant : Plant, optional
        Defaults to :class:`~robots_nash.sim.plant.IdealPlant`.
    options : RunOptions, optional
        Initial state, recording, faults, kink selection, estimate store.
    **option_fields
        Any :class:`RunOptions` field, overriding ``options`` (``x0=...``, ``record_every=10``).

    Notes
    -----
    ``step(n)`` advances ``n`` steps compiled, with no Python per step unless an object has
    no compiled form; chunked stepping gives exactly the trajectory and event log of one
    long call. The views (``time_s``, ``positions``, ``estimates``...) describe the state at
    the current step boundary before its communication instant (after it, while paused by
    :meth:`step_to_control`).
    """

    def __init__(self, game: Game, graph: Graph, *, k: float, alpha: float, scheme: Scheme, duration_s: float,
                 dt_s: float, plant: Plant | None = None, options: RunOptions | None = None, **option_fields):
        check_types(game, graph, scheme)
        opt = RunOptions.of(options, option_fields)
        self.game, self.scheme, self.options = game, scheme, opt
        #: The graph that changes during the run (None: ``graph`` is fixed).
        self.topology = graph if isinstance(graph, Topology) else None
        N, n = self.n_agents, self.dim = game.n_agents, game.dim
        self.duration_s = check_positive("duration_s", duration_s)
        self.dt_s = dt_s = check_positive("dt_s", dt_s)
        self.n_steps = int(round(self.duration_s / dt_s))
        if self.n_steps < 1:
            raise ParameterError("duration_s", f">= dt_s = {dt_s:g}", duration_s)
        self.plant = plant if plant is not None else IdealPlant(N, n)
        self.x0 = check_state_shape("x0", game.default_x0() if opt.x0 is None else opt.x0, N, n).copy()
        self.v0 = check_state_shape("v0", np.zeros((N, n)) if opt.v0 is None else opt.v0, N, n).copy()
        #: The graph at t = 0 (a changing graph's first edge set).
        self.graph = graph if self.topology is None else self._start_graph()
        self.rule = StrategyRule(game, self.graph, k, alpha, kink=opt.kink, dt_s=dt_s)
        ne = opt.nash_equilibrium
        self.nash_equilibrium = None if ne is None else check_state_shape("nash_equilibrium", ne, N, n).copy()
        self._game_form = game.compiled_form()
        #: The estimator (``rule.estimator``, :mod:`robots_nash.model.estimators`).
        self.estimator = check_estimator(opt.estimator, self._game_form, faulty=opt.faults is not None and
                                         opt.faults.active, changing=self.topology is not None,
                                         deadzone=float(opt.estimate_deadzone or 0.0), hooked_scheme=False)
        #: m, the numbers each robot tracks and broadcasts (0: the paper's N n estimates).
        self.tracked = tracked_width(self._game_form, n) if self.estimator.aggregate else 0
        # the aggregate estimator keeps no estimate store: lazy, nothing materialised at the plant's read
        self.store_kind = "aggregate" if self.tracked else choose_store(opt.estimates, N, self._game_form.kind)
        self._par = build_params(opt, self.rule, game, self.x0, self.nash_equilibrium, dt_s=dt_s, n_steps=self.n_steps,
                                 lazy=self.store_kind != "eager", every_step=bool(scheme.every_step))
        self.divergence_bound = self._par.bound
        #: Bytes of the run's arrays by item (:func:`~robots_nash.sim.budget.run_footprint`).
        self._rec, self.footprint = build_records(opt, self._par, N, n, n_edges=int(self.graph.edges.shape[0]),
                                                  aggregative=self._game_form.kind == GAME_AGGREGATIVE,
                                                  ne=self._tracked_ne(), tracked=self.tracked,
                                                  body_floats=int(getattr(self.plant, "recorded_floats", 0)))
        if opt.safety is not None and not isinstance(opt.safety, SafetyFilter):
            raise ParameterError("safety", "a robots_nash.model.safety.SafetyFilter or None", opt.safety)
        self.reset()

    # ---- set-up ---------------------------------------------------------------------------------
    def _start_graph(self) -> Graph:
        """A changing graph's edge set at t = 0, from the plant's positions after its reset (m)."""
        t, N = self.topology, self.n_agents
        if getattr(t, "n_agents", N) != N:
            raise ParameterError("graph", f"a topology on {N} agents (the game's N)", f"{t.n_agents} agents")
        if getattr(t, "planar", False) and self.dim != 2:
            raise ParameterError("graph.kind", f"a planar game (dim 2: positions in the plane) for a {t.name} graph",
                                 f"a game of dimension {self.dim}")
        if self.options.faults is not None and self.options.faults.active:
            raise ParameterError("faults", f"no faults with a graph that changes ({t.name}): only the perfect "
                                 "network is modelled there", self.options.faults)
        self.plant.reset(self.x0, self.v0)
        P = np.asarray(plant_form(self.plant, self.dt_s, N, self.dim).P, dtype=float)
        return t.initial_graph(P.copy())

    def _tracked_ne(self) -> np.ndarray:
        """The NE the loop measures the error against at every step (see
        :func:`~robots_nash.sim.build.tracked_ne`)."""
        return tracked_ne(self.nash_equilibrium, self.dim)

    def reset(self, x0: np.ndarray | None = None, v0: np.ndarray | None = None) -> None:
        """Back to t = 0: from ``x0``, ``v0`` (default: the run's own), initial estimates, everyone
        broadcasting; records cleared. Control overrides are kept."""
        N, n = self.n_agents, self.dim
        if x0 is not None:
            self.x0 = check_state_shape("x0", check_array("x0", x0), N, n).copy()
            if not self.tracked:
                initial_estimates(self.options.estimates0, self.x0)  # refuse a bad x0 before changing anything
        if v0 is not None:
            self.v0 = check_state_shape("v0", check_array("v0", v0), N, n).copy()
        if self.topology is not None and x0 is not None:
            self.graph = self._start_graph()
            self.rule = StrategyRule(self.game, self.graph, self.rule.k, self.rule.alpha, kink=self.options.kink,
                                     dt_s=self.dt_s)
        self.plant.reset(self.x0, self.v0)
        start = getattr(self.plant, "start_record", None)  # a plant that records its own state (wheeled robots)
        if callable(start):
            start(self._par.record_every, self.n_steps)
        self.scheme.reset(self.graph, self.rule.k, self.rule.alpha, self.dt_s, N)
        self._scheme_form = self.scheme.compiled_form()
        if self.tracked:  # a Python scheme reads the paper's (N, N, n) views
            check_estimator(self.estimator.name, self._game_form, faulty=False, changing=False, deadzone=0.0,
                            hooked_scheme=self._scheme_form.hook)
        self._plant_form = plant_form(self.plant, self.dt_s, N, n)
        self._topo = topology_form(self.topology, self.graph, self.scheme, self.dt_s)
        self._agg = aggregate_form(self._game_form, N, n) if self.tracked else None
        # fresh: the store takes it over; the aggregate estimator's broadcasts at t = 0 are y_i(0) = phi(x_i(0))
        X0 = initial_estimates(self.options.estimates0, self.x0) if not self.tracked else self._y(self.x0)
        self._net = build_net(self.rule, self.graph, X0, self.options.faults,
                              edge_capacity=2 * self._topo.pi.size if self.topology is not None else 0)
        self._store = build_store(X0, self._par.lazy, n) if not self.tracked else build_store(None, True, n, N)
        self._work = build_work(self.x0, self.v0, getattr(self, "_work", None), self._net.ei.size,
                                row_width=self.tracked)
        self._pairs0 = self._topo.pi[:self._topo.npairs[0]].copy(), self._topo.pj[:self._topo.npairs[0]].copy(), \
            self._topo.pw[:self._topo.npairs[0]].copy()
        if not self.tracked:
            ph.rebase_marked(0, self._par, self._store, self._net, self._game_form, self._work.mark)
        self._ctr = np.zeros(Counter.SIZE, dtype=np.int64)
        self._ctr[Counter.CONV:] = -1  # no step checked yet, none above a tolerance
        self._safety = safety_form(self.options.safety, N, n, self._rec.times.size)
        self.status = Status.RUNNING
        self._netview = NetworkView(self._net, N, n, self.tracked)

    def _y(self, x: np.ndarray) -> np.ndarray:
        """``y_i = phi(x_i) + z_i`` (N, m) of the aggregate estimator at strategies ``x`` (N, n)."""
        y = np.array(self._agg.Z)
        y[:, :self.dim] += x
        if self._agg.squares:
            y[:, self.dim] += np.einsum("ia,ia->i", x, x)
        return y

    # ---- stepping -----------------------------------------------------------------------------
    @property
    def step_index(self) -> int:
        """The current step ``s`` (``time_s = s dt_s``)."""
        return int(self._ctr[Counter.STEP])

    @property
    def finished(self) -> bool:
        """True once the last step was recorded or the run diverged."""
        return self.status in (Status.FINISHED, Status.DIVERGED)

    @property
    def diverged(self) -> bool:
        """True once the state became non-finite or exceeded the divergence bound (see :attr:`message`)."""
        return self.status == Status.DIVERGED

    def step(self, n_steps: int = 1) -> Status:
        """Advance ``n_steps`` steps (reaching the horizon also records its last boundary).

        Returns the loop status (:class:`~robots_nash.sim.status.Status` ``RUNNING``, ``FINISHED``
        or ``DIVERGED``).
        """
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
            raise ParameterError("n_steps", "an integer >= 0", n_steps)
        target = self.step_index + int(n_steps)
        if target >= self.n_steps:
            target = self.n_steps + 1  # process the final boundary too
        while not self.finished and self.step_index < target:
            self._advance(min(target, self.step_index + MAX_CHUNK_STEPS))
        return self.status

    @property
    def at_control(self) -> bool:
        """True while paused by :meth:`step_to_control`: the current step's communication
        instant has happened and eq. ``dsur`` has not yet computed its control."""
        return self.status == Status.RUNNING and int(self._ctr[Counter.PHASE]) == L.PH_GRADIENT

    def step_to_control(self, n_steps: int = 0) -> Status:
        """Advance ``n_steps`` steps, then through the next step's communication instant, and
        pause just before eq. ``dsur`` computes that step's control.

        The views then show what every agent knows when it chooses ``u`` (after this
        instant's broadcasts), and :meth:`set_control_override` acts on this very step: an
        outside policy observes, sets the control, and calls ``step_to_control(1)`` (what
        :mod:`robots_nash.env` does). Interleaved with :meth:`step`, the trajectory and
        event log are exactly those of an uninterrupted run. At the horizon the last
        boundary is recorded and the run finishes (there is no control to choose).

        Returns the loop status, as :meth:`step`.
        """
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
            raise ParameterError("n_steps", "an integer >= 0", n_steps)
        target = self.step_index + int(n_steps)
        if self.finished or target >= self.n_steps:
            return self.step(n_steps)
        if self.at_control and n_steps == 0:
            return self.status
        self._ctr[Counter.PAUSE] = target + 1
        while True:
            self._advance(min(target + 1, self.step_index + MAX_CHUNK_STEPS))
            if self.finished or self.at_control:
                break
        self._ctr[Counter.PAUSE] = 0
        return self.status

    def run(self, progress: Callable[[int, int], None] | None = None) -> Status:
        """Advance to the end (``progress(step, n_steps)`` about 100 times when given)."""
        every = max(1, self.n_steps // 100) if progress is not None else MAX_CHUNK_STEPS
        while not self.finished:
            self.step(min(every, MAX_CHUNK_STEPS))
            if progress is not None and not self.finished:
                progress(self.step_index, self.n_steps)
        if progress is not None:
            progress(self.n_steps, self.n_steps)
        return self.status

    def _advance(self, s_end: int) -> None:
        start = self.step_index
        while True:
            status = Status.of(L.advance(s_end, self._par, self._game_form, self._scheme_form, self._net, self._topo,
                                         self._store, self._plant_form, self._rec, self._work, self._safety,
                                         self._ctr, self._agg))
            if status in GROW:
                self._grow(status)
            elif status in HOOKS:
                self._hook(status)
            elif status == Status.AT_CONTROL:
                status = Status.RUNNING  # paused inside the step (see at_control)
                break
            else:  # RUNNING, FINISHED, DIVERGED (Status.of refused any other number)
                break
        self.status = status
        advanced = getattr(self.plant, "advanced", None)
        if not self._plant_form.hook and callable(advanced):
            advanced(self.step_index - start, self.dt_s)

    def loop_arguments(self, s_end: int) -> tuple:
        """The arguments of one call of the compiled loop ``loop._advance`` towards ``s_end``, as
        :func:`~robots_nash.sim.loop.advance` passes them (live state: a batch driver calls the loop
        with them; renew them after :meth:`reset` or a grown buffer)."""
        net, topo, safety = self._net, self._topo, self._safety
        return (s_end, self._par, self._game_form, self._scheme_form, net, net if net.faulty else None,
                None if topo.kind == TOPO_FIXED else topo, self._store, self._plant_form, self._rec, self._work,
                safety if safety.on else None, self._ctr, self._agg)

    def answer(self, status: int) -> None:
        """Answer a status that a call of the compiled loop with :meth:`loop_arguments` returned
        (grow that buffer, or call that Python hook), as :meth:`step` does between its calls;
        the loop then resumes where it stopped. Renew the loop arguments afterwards."""
        status = Status.of(int(status))
        if status in GROW:
            self._grow(status)
        elif status in HOOKS:
            self._hook(status)

    def _grow(self, status: Status) -> None:
        """Make room for what the loop ran out of (``status`` in :data:`~robots_nash.sim.status.GROW`)."""
        if status == Status.EVENTS_FULL:
            self._grow_events()
        elif status == Status.GRAPH_FULL:
            self._grow_graph()
        elif status == Status.QUEUE_FULL:
            self._net = grow_queue(self._net)
            self._netview = NetworkView(self._net, self.n_agents, self.dim, self.tracked)
        else:
            raise RuntimeError(f"no buffer grows for {status!r}")

    def _grow_graph(self) -> None:
        self._topo = grow(self._topo)
        cap = 2 * self._topo.pi.size
        self._net = grow_edges(self._net, cap)
        self._work = self._work._replace(emark=np.zeros(cap, dtype=np.int64))
        self._netview = NetworkView(self._net, self.n_agents, self.dim, self.tracked)

    def _grow_events(self) -> None:
        r = self._rec
        self._rec = r._replace(ev_s=np.concatenate([r.ev_s, np.zeros_like(r.ev_s)]),
                               ev_a=np.concatenate([r.ev_a, np.zeros_like(r.ev_a)]))

    def _hook(self, status: Status) -> None:
        """The one place where Python objects plug into the loop (``status`` in
        :data:`~robots_nash.sim.status.HOOKS`)."""
        w, s = self._work, self.step_index
        if status == Status.NEED_DECISION:
            mask = self.scheme.decide(s, w.err2.copy(), self._netview)
            who = np.zeros(0, dtype=np.int64) if mask is None else np.flatnonzero(np.asarray(mask, dtype=bool))
            w.who[:who.size] = who
            self._ctr[Counter.NWHO] = who.size
        elif status == Status.NEED_GRADIENT:
            N, n = self.n_agents, self.dim
            w.grad[:] = self.game.smooth_gradient(_readonly(self._store.X.reshape(N, N, n)))
        elif status == Status.NEED_SCHEME_ADVANCE:
            nw = int(self._ctr[Counter.NWHO])
            if nw:
                self.scheme.broadcasted(w.who[:nw].copy(), w.err2.copy(), self._netview)
            self.scheme.advance(self._netview)
        elif status == Status.NEED_PLANT_STEP:
            p, f = self.plant, self._plant_form
            p.apply(w.u)
            p.step(self.dt_s)
            f.P[:] = p.positions()
            f.V[:] = p.velocities()
        else:
            raise RuntimeError(f"no Python hook answers {status!r}")

    # ---- views (outside influence: OutsideInfluence; the record: Recorder) ------------------------
    @property
    def time_s(self) -> float:
        """The current time ``s dt_s`` (s)."""
        return self.step_index * self.dt_s

    @property
    def positions(self) -> np.ndarray:
        """Strategies ``x`` (N, n) at the current step (read from the plant)."""
        return strategies(self._plant_form)[0]

    @property
    def velocities(self) -> np.ndarray:
        """Velocities ``v`` (N, n) at the current step (strategy units per s, read from the plant)."""
        return strategies(self._plant_form)[1]

    @property
    def estimates(self) -> np.ndarray:
        """Every agent's estimate vector ``x^i`` (N, N, n), own entries the strategies; the
        aggregate estimator's tracking variables ``y_i`` (N, m) instead (eq. ``agg-y``)."""
        N, n = self.n_agents, self.dim
        x = self.positions
        if self.tracked:
            return self._y(x)
        if self._par.lazy:
            X = np.empty((N, N * n))
            ph.materialise_rows(self.step_index, self._par, self._store, x, X)
        else:  # the eager store holds the rows themselves (materialise_row copies them)
            X = self._store.X.copy()
        X = X.reshape(N, N, n)
        own_entries(X)[...] = x
        return X

    @property
    def eta(self) -> np.ndarray:
        """``eta_i`` (N,) of the dynamic trigger (eq. ``eta``); zeros for other schemes."""
        return self._scheme_form.eta.copy()

    @property
    def last_broadcasts(self) -> np.ndarray:
        """``xh^i`` (N, N, n): what each agent last broadcast (the aggregate estimator: ``yh_i`` (N, m))."""
        return self._netview.Xhat.copy()

    @property
    def received(self) -> np.ndarray:
        """``r_ij`` per directed edge ``graph.edges[e] = (i, j)``: (E, N, n), the last value of j's
        that reached i (``xh^j`` on a perfect network)."""
        net, N, n = self._net, self.n_agents, self.dim
        src = net.R if net.faulty else net.Xh[net.ej]
        return np.array(src).reshape((-1, N, n) if not self.tracked else src.shape)

    @property
    def consensus(self) -> np.ndarray:
        """``C_i = sum_j a_ij (xh^i - r_ij)`` (N, N, n): each agent's consensus term of eq.
        ``dsur`` (the loop's own numbers), a function of its own broadcast and what it received
        (the aggregate estimator: ``sum_j a_ij (yh_i - yh_j)`` (N, m), eq. ``agg-z``)."""
        return self._netview.C.copy()

    @property
    def broadcasts(self) -> np.ndarray:
        """Broadcasts per agent after t = 0, int (N,)."""
        return self._work.counts.copy()

    @property
    def error(self) -> float:
        """``max_i ||x_i - x_i*||`` now (nan without a Nash equilibrium)."""
        if self.nash_equilibrium is None:
            return float("nan")
        return float(np.max(np.linalg.norm(self.positions - self.nash_equilibrium, axis=-1)))

    @property
    def control(self) -> np.ndarray:
        """The control ``u`` (N, n) of the last step (after overrides)."""
        return self._work.u.copy()

    @property
    def nominal_control(self) -> np.ndarray:
        """The rule's control ``u`` (N, n) of the last step before the safety filter (after
        overrides); equals :attr:`control` without a filter."""
        return self._safety.u_nom.copy() if self._safety.on else self._work.u.copy()

    @property
    def safety_stats(self) -> dict | None:
        """The safety filter's counters so far (see :class:`~robots_nash.sim.record.SafetyLog`),
        or None without a filter."""
        f = self._safety
        if not f.on:
            return None
        out = {name: float(f.stats[k]) for k, name in enumerate(STAT_FIELDS)}
        for name in ("interventions", "steps_with_interventions", "infeasible_steps", "infeasible_robot_steps",
                     "steps"):
            out[name] = int(out[name])
        return out

    @property
    def hooks(self) -> dict[str, str]:
        """The objects the loop calls in Python (no compiled form), and why."""
        out = {}
        if self._game_form.hook:
            out["game"] = f"{type(self.game).__name__}.smooth_gradient (no compiled form)"
        if self._scheme_form.hook:
            out["scheme"] = f"{type(self.scheme).__name__}.decide (no compiled form)"
        if self._plant_form.hook:
            out["plant"] = getattr(self.plant, "hook_reason", "") or f"{type(self.plant).__name__} (no compiled form)"
        return out

    def network_stats(self) -> dict:
        """The network model (``"perfect"`` or ``"faulty"``) and, with faults, its settings and
        message counts so far."""
        net = self._net
        if not net.faulty:
            return {"model": "perfect"}
        f = self.options.faults
        return {"model": "faulty", "loss": f.loss, "delay_steps": f.delay_steps, "quantum": f.quantum,
                "seed": f.seed, "messages_sent": int(net.sent.sum()), "messages_dropped": int(net.dropped.sum()),
                "messages_delivered": int(net.delivered.sum())}

    @property
    def current_edges(self) -> np.ndarray:
        """The undirected edges ``(i, j)``, ``i < j`` (M, 2), of the graph at this step (a changing
        graph's current edge set; the fixed graph's edges otherwise)."""
        if self.topology is None:
            e = self.graph.edges
            return np.asarray(e[e[:, 0] < e[:, 1]], dtype=np.int64)
        m = int(self._topo.npairs[0])
        return np.stack([self._topo.pi[:m], self._topo.pj[:m]], axis=1).copy()

    @property
    def message(self) -> str:
        """Why the run diverged, where and when (empty while it has not)."""
        if not self.diverged:
            return ""
        s = self.step_index
        why = getattr(self.plant, "instability", "")
        if isinstance(why, str) and why:  # the plant said why (MuJoCo ignored the control, reset the state...)
            return f"the run diverged at t = {s * self.dt_s:.4g} s (step {s}): the plant reported {why}"
        return (f"the run diverged at t = {s * self.dt_s:.4g} s (step {s}): a state became "
                f"non-finite or exceeded {self.divergence_bound:.3g} in magnitude")


def simulate(game: Game, graph: Graph, *, k: float, alpha: float, scheme: Scheme, duration_s: float, dt_s: float,
             plant: Plant | None = None, options: RunOptions | None = None,
             progress: Callable[[int, int], None] | None = None, raise_on_divergence: bool = True,
             **option_fields) -> RunRecord:
    """Run eq. ``dsur`` under ``scheme`` on ``plant`` for ``duration_s`` seconds.

    A thin call of :class:`Simulation` (same parameters, ``**option_fields`` are
    :class:`RunOptions` fields) that runs to the end.

    Parameters
    ----------
    progress : callable(step, n_steps), optional
        Called about 100 times during the run.
    raise_on_divergence : bool
        True: raise :class:`~robots_nash.errors.DivergenceError` (with the partial record
        attached); False: return the partial record with ``diverged = True``.
    """
    sim = Simulation(game, graph, k=k, alpha=alpha, scheme=scheme, duration_s=duration_s, dt_s=dt_s, plant=plant,
                     options=options, **option_fields)
    return finish(sim, progress=progress, raise_on_divergence=raise_on_divergence)


def finish(sim: Simulation, *, progress: Callable[[int, int], None] | None = None,
           raise_on_divergence: bool = True) -> RunRecord:
    """Run ``sim`` to its end and return its record (see :func:`simulate` for the parameters)."""
    sim.run(progress)
    record = sim.record(copy=False)  # the simulation ends here: its buffers become the record
    if sim.diverged and raise_on_divergence:
        rec = sim._rec
        last = {"x": rec.last_x.copy(), "v": rec.last_v.copy(), "estimates": record.final_estimates}
        raise DivergenceError(record.message, time_s=sim.time_s, step=sim.step_index, last_state=last, record=record)
    return record

"""The simulation loop: plant + rule (eq. ``dsur``) + communication scheme.

Time is discretised with step ``dt``. At each step boundary ``t_s = s * dt``:

1. read ``x, v`` from the plant and tie every agent's own estimate to it (``x^i_i = x_i``);
2. the scheme decides who broadcasts (everyone at ``t = 0``); broadcasters set
   ``xh^i = x^i`` and the consensus terms ``L xh`` are recomputed (only then);
3. record (every ``record_every`` steps) and check for divergence;
4. compute ``u`` from eq. ``dsur``, advance the estimates ``x^i_-i`` (exact over the step,
   since ``xh`` is held), advance the scheme's internal variables (eq. ``eta``),
   hand ``u`` to the plant (held over the step) and step the plant.

The last boundary ``t = duration_s`` is evaluated too (steps 1-3), so a periodic scheme
broadcasts exactly ``floor(duration_s / period_s)`` times after t = 0.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from . import fastloop
from .communication import Scheme
from .errors import DivergenceError, ParameterError
from .estimates import EagerEstimates, LazyEstimates
from .games import Game, own_entries
from .network import Faults, FaultyNetwork, PerfectNetwork
from .graphs import Graph
from .plant import IdealPlant, Plant, check_state_shape
from .record import EventLog, LoopResult, RunRecord
from .rule import StrategyRule, check_positive


#: From this many agents on, aggregative games use the O(N n)-per-step lazy estimate store.
LAZY_MIN_AGENTS = 32


def initial_estimates(mode, x0: np.ndarray) -> np.ndarray:
    """Initial estimate array (N, N, n).

    ``"zeros"``: agents know nothing of the others (``x^i_j(0) = 0``, j != i);
    ``"true"``: every agent knows ``x(0)``; or an explicit (N, N, n) array.
    Own entries are always ``x_i(0)``.
    """
    N, n = x0.shape
    if isinstance(mode, str):
        if mode == "zeros":
            X = np.zeros((N, N, n))
        elif mode == "true":
            X = np.broadcast_to(x0, (N, N, n)).copy()
        else:
            raise ParameterError("estimates0", "'zeros', 'true' or an (N, N, n) array", mode)
    else:
        X = np.array(mode, dtype=float)
        if X.shape != (N, N, n):
            raise ParameterError("estimates0", f"shape ({N}, {N}, {n})", f"shape {X.shape}")
    own_entries(X)[...] = x0
    return X


def _numpy_loop(game, rule, scheme, plant, net, est, *, n_steps, dt_s, record_every, est_every, bound,
                times, pos, vel, est_t, est_buf, progress) -> LoopResult:
    """The loop of :func:`simulate` in numpy (any game, scheme, network and plant).

    Fills the record buffers; ``net`` is reset and ``est`` anchored at t = 0.
    """
    N, n = game.n_agents, game.dim
    last_x, last_v = np.zeros((N, n)), np.zeros((N, n))
    ev_steps: list[np.ndarray] = []
    ev_agents: list[np.ndarray] = []
    r = e_r = 0
    progress_every = max(1, n_steps // 100)
    diverged = False
    needs_errors = scheme.needs_errors
    for s in range(n_steps + 1):
        x = plant.positions()
        v = plant.velocities()
        est.set_own(x, s)
        # 2. communication at t_s
        err2 = None
        if s > 0:
            changed = net.deliver(s)
            if changed is not None:
                est.rebase(changed, net.C, net.Xhat, s)
            if needs_errors:
                err2 = est.err2(net.Xhat, s)
            mask = scheme.decide(s, err2, net)
            if mask is not None:
                who = np.nonzero(mask)[0]
                changed = net.broadcast(s, who, est.rows(who, s))
                est.rebase(changed, net.C, net.Xhat, s)
                if needs_errors:  # only the broadcasters' errors changed (0 unless quantised)
                    err2[who] = est.err2_rows(net.Xhat, who, s)
                scheme.broadcasted(who, err2, net)
                if not scheme.every_step:
                    ev_agents.append(who)
                    ev_steps.append(np.full(who.size, s))
        # 3. check, then record (a diverged state is reported, never recorded)
        final = s == n_steps
        snap = s % est_every == 0 or final
        X = est.full(s) if snap else None
        bad = not (np.abs(x).max() <= bound and np.abs(v).max() <= bound
                   and (not snap or np.abs(X).max() <= bound))
        if bad:
            diverged = True
            break
        if s % record_every == 0 or final:
            times[r] = s * dt_s
            pos[r], vel[r] = x, v
            r += 1
        if snap:
            est_t[e_r], est_buf[e_r] = s * dt_s, X
            e_r += 1
        last_x[:], last_v[:] = x, v
        if final:
            break
        # 4. rule, estimates, scheme, plant
        u = rule.control_from(v, x, est.gradient(game, s), own_entries(net.C))
        est.advance(net.C)  # x^i_-i += -alpha dt S_i C_i (a no-op for the lazy store)
        scheme.advance(net)
        plant.apply(u)
        plant.step(dt_s)
        if progress is not None and s % progress_every == 0:
            progress(s, n_steps)
    empty = np.zeros(0, dtype=int)
    return LoopResult(step=s, n_records=r, n_estimates=e_r, diverged=diverged,
                      event_steps=np.concatenate(ev_steps) if ev_steps else empty,
                      event_agents=np.concatenate(ev_agents) if ev_agents else empty,
                      last_x=last_x, last_v=last_v)


def simulate(game: Game, graph: Graph, *, k: float, alpha: float, scheme: Scheme,
             duration_s: float, dt_s: float, plant: Plant | None = None,
             x0: np.ndarray | None = None, v0: np.ndarray | None = None,
             estimates0="zeros", nash_equilibrium: np.ndarray | None = None,
             record_every: int = 1, estimate_frames: int = 200,
             estimate_budget_bytes: int = 64 * 2**20,
             divergence_bound: float | None = None,
             progress: Callable[[int, int], None] | None = None,
             raise_on_divergence: bool = True, kink: str = "implicit",
             faults: Faults | None = None, keep_network_log: bool = False,
             estimates: str | None = None, engine: str = "auto") -> RunRecord:
    """Run eq. ``dsur`` under ``scheme`` on ``plant`` for ``duration_s`` seconds.

    Parameters
    ----------
    game, graph : the game and communication graph (validated objects).
    k, alpha : float
        Rule gains, both > 0.
    scheme : Scheme
        Communication scheme (see :mod:`robots_nash.communication`).
    duration_s, dt_s : float
        Horizon and step (s); ``duration_s / dt_s`` is rounded to whole steps.
    plant : Plant, optional
        Defaults to :class:`~robots_nash.plant.IdealPlant`.
    x0, v0 : (N, n) arrays, optional
        Initial strategies (default ``game.default_x0()``) and velocities (default 0, as the
        proof of Theorem 2 assumes).
    estimates0 : "zeros" | "true" | (N, N, n) array
        Initial estimates, see :func:`initial_estimates`.
    nash_equilibrium : (N, n) array, optional
        Errors are measured against it.
    record_every : int
        Record positions / velocities every this many steps (and at the end).
    estimate_frames : int
        Approximate number of estimate snapshots kept (memory: frames * N^2 n floats).
    estimate_budget_bytes : int
        Upper bound on the memory of those snapshots (fewer frames for large N).
    divergence_bound : float, optional
        A state with ``|value|`` above it counts as diverged. Default
        ``1e6 * max(1, |x0|, |x*|, |c|)``.
    progress : callable(step, n_steps), optional
        Called about 100 times during the run.
    kink : {"implicit", "explicit"}
        Subgradient selection at kinks in the sampled loop, see
        :class:`~robots_nash.rule.StrategyRule` (default: chattering-free implicit).
    faults : Faults, optional
        Communication faults (loss, delay, quantisation); see :mod:`robots_nash.network`.
    keep_network_log : bool
        Keep every message (for tests of the fault model); the network is returned in
        ``record.meta["network_object"]`` then.
    estimates : {"lazy", "eager"}, optional
        Estimate store (:mod:`robots_nash.estimates`); default lazy for aggregative games
        with at least ``LAZY_MIN_AGENTS`` agents, eager otherwise. Both give the same
        trajectory up to rounding.
    engine : {"auto", "compiled", "numpy"}
        ``"compiled"``: the whole loop (rule, communication, recording and, for
        :class:`~robots_nash.plant.IdealPlant` / :class:`~robots_nash.mujoco_plant.MuJoCoPlant`,
        the plant) runs in machine code (:mod:`robots_nash.kernels`); it supports the
        built-in games and schemes on a perfect network and raises ParameterError naming
        what it does not support. ``"numpy"``: the reference numpy loop (any game, scheme,
        network, plant). ``"auto"`` (default): compiled when supported, else numpy. Both
        give the same trajectory and events up to rounding (tested);
        ``record.meta["engine"]`` says which ran and ``record.meta["engine_reason"]`` why
        ``"auto"`` fell back to numpy.
    raise_on_divergence : bool
        True: raise :class:`DivergenceError` (with the partial record attached);
        False: return the partial record with ``diverged = True``.
    """
    N, n = game.n_agents, game.dim
    duration_s = check_positive("duration_s", duration_s)
    dt_s = check_positive("dt_s", dt_s)
    if isinstance(record_every, bool) or int(record_every) != record_every or record_every < 1:
        raise ParameterError("record_every", "an integer >= 1", record_every)
    n_steps = int(round(duration_s / dt_s))
    if n_steps < 1:
        raise ParameterError("duration_s", f">= dt_s = {dt_s:g}", duration_s)
    rule = StrategyRule(game, graph, k, alpha, kink=kink, dt_s=dt_s)
    plant = plant if plant is not None else IdealPlant(N, n)
    x0 = check_state_shape("x0", game.default_x0() if x0 is None else x0, N, n)
    v0 = check_state_shape("v0", np.zeros((N, n)) if v0 is None else v0, N, n)
    ne = None if nash_equilibrium is None else check_state_shape("nash_equilibrium", nash_equilibrium, N, n)
    if divergence_bound is None:
        scale = max(1.0, float(np.abs(x0).max()), float(np.abs(game.centers).max()),
                    0.0 if ne is None else float(np.abs(ne).max()))
        divergence_bound = 1e6 * scale
    X0 = initial_estimates(estimates0, x0)
    plant.reset(x0, v0)
    scheme.reset(graph, rule.k, rule.alpha, dt_s, N)
    if estimates is None:
        estimates = "lazy" if N >= LAZY_MIN_AGENTS and game.aggregate is not None else "eager"
    if estimates not in ("lazy", "eager"):
        raise ParameterError("estimates", "'lazy', 'eager' or None (automatic)", estimates)
    if engine not in ("auto", "compiled", "numpy"):
        raise ParameterError("engine", "'auto', 'compiled' or 'numpy'", engine)

    n_rec = n_steps // record_every + 2
    times = np.empty(n_rec)
    pos = np.empty((n_rec, N, n))
    vel = np.empty((n_rec, N, n))
    estimate_frames = int(max(2, min(estimate_frames, estimate_budget_bytes // X0.nbytes)))
    est_every = max(1, n_steps // estimate_frames)
    n_est = n_steps // est_every + 2
    est_t = np.empty(n_est)
    est_buf = np.empty((n_est, N, N, n))
    net = PerfectNetwork(rule, graph) if faults is None or not faults.active else FaultyNetwork(
        rule, graph, faults, keep_log=keep_network_log)
    net.reset(X0)

    reason = None if engine == "numpy" else fastloop.compiled_problem(
        game, scheme, plant, type(net) is PerfectNetwork and not keep_network_log, dt_s)
    if engine == "compiled" and reason is not None:
        raise ParameterError("engine", "a run the compiled engine supports (or engine='auto' / 'numpy')", reason)
    used = "numpy" if engine == "numpy" or reason is not None else "compiled"
    buffers = dict(n_steps=n_steps, dt_s=dt_s, record_every=record_every, est_every=est_every,
                   bound=divergence_bound, times=times, pos=pos, vel=vel, est_t=est_t, est_buf=est_buf,
                   progress=progress)
    if used == "compiled":
        out = fastloop.run(game=game, graph=graph, rule=rule, scheme=scheme, plant=plant, net=net, X0=X0,
                           lazy=estimates == "lazy", **buffers)
    else:
        est = (LazyEstimates if estimates == "lazy" else EagerEstimates)(X0, -rule.alpha * dt_s)
        est.rebase(None, net.C, net.Xhat, 0)
        out = _numpy_loop(game, rule, scheme, plant, net, est, **buffers)
    s, r, e_r, diverged = out.step, out.n_records, out.n_estimates, out.diverged
    last = {"x": out.last_x if r else x0.copy(), "v": out.last_v if r else v0.copy()}
    message = "" if not diverged else (
        f"the run diverged at t = {s * dt_s:.4g} s (step {s}): a state became "
        f"non-finite or exceeded {divergence_bound:.3g} in magnitude")

    if progress is not None:
        progress(n_steps, n_steps)
    last["estimates"] = est_buf[e_r - 1].copy()  # the last snapshot (the final state unless diverged)
    if diverged and times[r - 1] < (s - 1) * dt_s:  # keep the last finite state in the record
        times[r], pos[r], vel[r] = (s - 1) * dt_s, last["x"], last["v"]
        r += 1
    events = EventLog(n_agents=N, agents=out.event_agents, times_s=out.event_steps * dt_s, dt_s=dt_s,
                      every_step=scheme.every_step,
                      n_steps=(s if not diverged else s - 1) if scheme.every_step else s)
    P = pos[:r]
    if ne is not None:
        errors = np.max(np.linalg.norm(P - ne, axis=-1), axis=-1)
    else:
        errors = np.full(r, np.nan)
    # views of the preallocated buffers (untouched tail pages are never made resident)
    record = RunRecord(times_s=times[:r], positions=P, velocities=vel[:r],
                       errors=errors, estimates=est_buf[:e_r], estimate_times_s=est_t[:e_r],
                       final_estimates=last["estimates"], events=events, nash_equilibrium=ne, dt_s=dt_s,
                       diverged=diverged, message=message,
                       meta={"k": rule.k, "alpha": rule.alpha, **scheme.params(),
                             "duration_s": duration_s, "dt_s": dt_s, "n_steps": n_steps,
                             "plant": type(plant).__name__, "kink": kink, "engine": used,
                             "engine_reason": (reason or "") if used == "numpy" and engine == "auto" else "",
                             "estimates": estimates,
                             "network": net.stats(), "graph": graph.name, "game": game.name})
    if keep_network_log:
        record.meta["network_object"] = net
    if diverged and raise_on_divergence:
        raise DivergenceError(message, time_s=s * dt_s, step=s, last_state=last, record=record)
    return record

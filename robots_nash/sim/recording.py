"""Making the :class:`~robots_nash.sim.record.RunRecord` of a simulation.

:class:`Recorder` holds the methods of :class:`~robots_nash.sim.simulation.Simulation` that turn
its record buffers, event log, safety and topology logs and settings into the plain data of a
:class:`~robots_nash.sim.record.RunRecord` (which plots, videos and tables then only read).
"""
from __future__ import annotations

import math

import numpy as np

from .forms import Counter
from .record import STEP_TOLERANCES, EventLog, RunRecord, SafetyLog, TopologyLog
from .status import Status

__all__ = ["Recorder"]


class Recorder:
    """The record of a :class:`~robots_nash.sim.simulation.Simulation` (a base of it: the methods
    read its counters ``_ctr``, buffers ``_rec``, forms and views)."""

    def record(self, copy: bool = True) -> RunRecord:
        """The :class:`~robots_nash.sim.record.RunRecord` of everything so far.

        ``copy=False`` gives views of the simulation's record buffers instead of copies (no
        second copy of the positions, velocities and estimate snapshots in memory; what
        :func:`~robots_nash.sim.simulation.finish` does): valid until the simulation is stepped
        again or reset.
        """
        ctr, rec, par = self._ctr, self._rec, self._par
        s, e_r = int(ctr[Counter.STEP]), int(ctr[Counter.EST])
        take = (lambda a: a.copy()) if copy else (lambda a: a)  # noqa: E731
        times, pos, vel = self._recorded_rows(copy)
        ne = self.nash_equilibrium
        errors = _errors(pos, ne) if ne is not None else np.full(len(times), np.nan)
        n_ev = int(ctr[Counter.EVENTS])
        every = bool(par.every_step)
        if self.status == Status.FINISHED or (self.diverged and not every) or self.at_control:
            evaluated = s  # communication instants 1..s were evaluated
        else:
            evaluated = max(s - 1, 0)
        events = EventLog(n_agents=self.n_agents, agents=rec.ev_a[:n_ev].copy(),
                          times_s=rec.ev_s[:n_ev] * self.dt_s, dt_s=self.dt_s, every_step=every, n_steps=evaluated)
        est = take(rec.est_buf[:e_r].reshape(e_r, self.n_agents, self.n_agents, self.dim))
        body = getattr(self.plant, "body_record", None)  # what the plant recorded itself (wheeled robots' headings)
        body = (body(np.rint(times / self.dt_s).astype(np.int64), copy) if callable(body) else None) or {}
        return RunRecord(times_s=times, positions=pos, velocities=vel, errors=errors, estimates=est,
                         estimate_times_s=rec.est_t[:e_r].copy(),
                         final_estimates=est[-1].copy() if e_r else self.estimates, events=events,
                         nash_equilibrium=ne, dt_s=self.dt_s, diverged=self.diverged, message=self.message,
                         meta=self._meta(), safety=self._safety_log(len(times)), topology=self._topology_log(s),
                         step_time_to=self._step_time_to(), **body)

    def _recorded_rows(self, copy: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Times (T,), positions and velocities (T, N, n) recorded so far; a diverged run's last
        finite state is appended when it was not recorded (into the buffers' spare row if
        ``copy`` is False)."""
        rec, s, r = self._rec, int(self._ctr[Counter.STEP]), int(self._ctr[Counter.REC])
        if not (self.diverged and r and rec.times[r - 1] < (s - 1) * self.dt_s):
            if not copy:
                return rec.times[:r], rec.pos[:r], rec.vel[:r]
            return rec.times[:r].copy(), rec.pos[:r].copy(), rec.vel[:r].copy()
        if not copy and r < len(rec.times):  # the buffers have a spare row: no copy of the rest
            rec.times[r], rec.pos[r], rec.vel[r] = (s - 1) * self.dt_s, rec.last_x, rec.last_v
            return rec.times[:r + 1], rec.pos[:r + 1], rec.vel[:r + 1]
        return (np.append(rec.times[:r], (s - 1) * self.dt_s), np.concatenate([rec.pos[:r], rec.last_x[None]]),
                np.concatenate([rec.vel[:r], rec.last_v[None]]))

    def _step_time_to(self) -> dict:
        """``{tol: time_s}`` of :data:`~robots_nash.sim.record.STEP_TOLERANCES` from the loop's per-step
        tracking (:attr:`RunRecord.step_time_to`, :meth:`RunRecord.time_to`'s definition at step resolution)."""
        rec, ne, conv = self._rec, self.nash_equilibrium, self._ctr[Counter.CONV:]
        last = int(conv[0])
        if last < 0 or ne is None or rec.ne.shape != ne.shape or not np.array_equal(rec.ne, ne):
            return {}  # nothing evaluated, or the NE changed since the run began: the record's errors decide
        out = {}
        for k, tol in enumerate(STEP_TOLERANCES):
            above = int(conv[1 + k])
            out[tol] = 0.0 if above < 0 else math.nan if above >= last else (above + 1) * self.dt_s
        return out

    def _topology_log(self, s: int) -> TopologyLog | None:
        t = self._topo
        if self.topology is None:
            return None
        g = int(t.lg_n[0])
        return TopologyLog(n_agents=self.n_agents, dt_s=self.dt_s, n_steps=max(s, 1), pairs0=self._pairs0,
                           steps=t.lg_s[:g].copy(), i=t.lg_i[:g].copy(), j=t.lg_j[:g].copy(), weights=t.lg_w[:g].copy(),
                           handshakes=int(t.counts[1]), params=self.topology.params())

    def _safety_log(self, rows: int) -> SafetyLog | None:
        f = self._safety
        if not f.on:
            return None
        corr = np.zeros((rows, self.n_agents))
        r = min(rows, int(self._ctr[Counter.REC]))
        corr[:r] = f.corr[:r]
        return SafetyLog(corrections=corr, interventions=f.acted.copy(), stats=self.safety_stats,
                         min_distance=float(np.sqrt(f.d2)))

    def _meta(self) -> dict:
        hooks = self.hooks
        return {"k": self.rule.k, "alpha": self.rule.alpha, **self.scheme.params(), "duration_s": self.duration_s,
                "dt_s": self.dt_s, "n_steps": self.n_steps, "plant": type(self.plant).__name__,
                "kink": self.options.kink, "engine": "compiled" if not hooks else "compiled+python hooks",
                "python_hooks": hooks, "estimates": self.store_kind, "network": self.network_stats(),
                "graph": self.graph.name if self.topology is None else self.topology.name, "game": self.game.name,
                **({"estimate_deadzone": self.options.estimate_deadzone} if self.options.estimate_deadzone else {}),
                **({"estimator": self.estimator.name} if self.tracked else {}),
                **self._safety_meta()}

    def _safety_meta(self) -> dict:
        out = {}
        f = self.options.safety
        if f is not None:
            out["safety"] = {"min_distance": f.min_distance, "k0": f.k0, "k1": f.k1, "sensing_radius": f.radius,
                             "walls": None if f.arena_lo is None else [list(map(float, f.arena_lo)),
                                                                      list(map(float, f.arena_hi))],
                             "ctrl_limit": f.ctrl_limit, "swerve": f.swerve, "slack_weight": f.slack_weight,
                             "split": f.split, **({"blend_speed": f.blend_speed} if f.split == "blend" else {})}
        contacts = getattr(self.plant, "contact_stats", None)
        if callable(contacts) and contacts() is not None:
            out["contacts"] = contacts()
        realism = getattr(self.plant, "realism_stats", None)  # a wheeled robot: where the wheels fell short
        if callable(realism):
            out["realism"] = realism()
        return out


def _errors(pos: np.ndarray, ne: np.ndarray, rows: int = 4096) -> np.ndarray:
    """``max_i ||pos[t, i] - ne[i]||`` per row t of (T, N, n) ``pos``, in blocks of ``rows`` rows
    (temporaries of ``rows`` records, not of the whole run)."""
    out = np.empty(len(pos))
    for a in range(0, len(pos), rows):
        out[a:a + rows] = np.max(np.linalg.norm(pos[a:a + rows] - ne, axis=-1), axis=-1)
    return out

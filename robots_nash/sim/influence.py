"""Outside influence on a running simulation: control overrides, pushes, a change of scheme.

:class:`OutsideInfluence` holds the methods of :class:`~robots_nash.sim.simulation.Simulation`
through which a policy, a viewer or a test acts on a run between steps; they write the state
the loop reads next (the override mask and controls, the plant, the scheme's compiled form).
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError, check_array
from ..model.communication import Scheme
from .build import check_types

__all__ = ["OutsideInfluence"]


class OutsideInfluence:
    """What acts on a :class:`~robots_nash.sim.simulation.Simulation` from outside (a base of it:
    the methods read and write its state, ``_work``, ``_plant_form``, ``scheme``, ``_par``)."""

    def set_control_override(self, agents, u) -> None:
        """From the next step on, agents ``agents`` (int or sequence) receive ``u`` (len, n) (or
        (n,) for all of them) instead of eq. ``dsur``'s control, until :meth:`clear_control_override`.

        The rest of the loop (estimates, broadcasts, eq. ``eta``) runs as usual.
        """
        idx = self._agents("agents", agents)
        u = check_array("u", u)
        try:
            u = np.broadcast_to(u, (idx.size, self.dim))
        except ValueError:
            raise ParameterError("u", f"finite real numbers of shape ({self.dim},) or ({idx.size}, {self.dim}) "
                                 f"(one row per agent given)", f"an array of shape {u.shape}") from None
        self._work.ov_u[idx] = u
        self._work.ov_mask[idx] = True

    def set_controls(self, u) -> None:
        """Every agent receives ``u`` (N, n) from the next control on (the fast form of
        :meth:`set_control_override` for all agents, what an environment step calls)."""
        w = self._work
        w.ov_u[...] = check_array("u", u, w.ov_u.shape)
        w.ov_mask[...] = True

    def clear_control_override(self, agents=None) -> None:
        """Give ``agents`` (default: all) eq. ``dsur``'s control again."""
        idx = np.arange(self.n_agents) if agents is None else self._agents("agents", agents)
        self._work.ov_mask[idx] = False

    def push(self, agent: int, displacement) -> None:
        """Displace robot ``agent`` by ``displacement`` (n,) strategy units, now; the rule sees the
        new position at the next step and steers the robot back."""
        (i,) = self._agents("agent", [agent])
        d = check_array("displacement", displacement)
        if d.size != self.dim:  # (n,), or any shape holding n numbers (a (1, n) row)
            raise ParameterError("displacement", f"{self.dim} finite real numbers", f"an array of shape {d.shape}")
        d = d.reshape(-1)
        push = getattr(self.plant, "push", None)
        if not callable(push):
            raise ParameterError("plant", "a plant with a push(agent, displacement) method",
                                 type(self.plant).__name__)
        push(int(i), d)
        f = self._plant_form
        if f.hook:  # the loop's copy of the state follows the plant
            f.P[:] = self.plant.positions()
            f.V[:] = self.plant.velocities()

    def set_scheme(self, scheme: Scheme) -> None:
        """Communicate by ``scheme`` from the current step on, keeping the state of the run.

        Positions, velocities, estimates, last broadcasts, the step and the broadcast counts carry
        on; ``scheme`` is reset for this run's graph, gains and step, so a dynamic trigger starts
        with ``eta = eta0`` and decides at the current step's communication instant. A periodic
        scheme broadcasts at the steps that are multiples of its period, as in a run that used it
        from the start.

        The event log of :meth:`~robots_nash.sim.recording.Recorder.record` keeps individual
        broadcasts only for the stretches of the run under schemes that do not broadcast at every
        step, and its ``every_step`` describes the scheme in use when it is made;
        :attr:`~robots_nash.sim.simulation.Simulation.broadcasts` counts every broadcast of the run.
        """
        check_types(self.game, self.graph, scheme)
        if self.topology is not None:
            raise ParameterError("scheme", "no change of scheme during a run on a graph that changes", scheme)
        scheme.reset(self.graph, self.rule.k, self.rule.alpha, self.dt_s, self.n_agents)
        self.scheme = scheme
        self._scheme_form = scheme.compiled_form()
        self._par = self._par._replace(every_step=bool(scheme.every_step))

    def _agents(self, name: str, agents) -> np.ndarray:
        """``agents`` (an index or a sequence of them) as int64 (k,), or ParameterError naming ``name``."""
        idx = np.atleast_1d(np.asarray(agents))
        if idx.dtype.kind not in "iu" or idx.ndim != 1 or np.any((idx < 0) | (idx >= self.n_agents)):
            raise ParameterError(name, f"agent indices in 0..{self.n_agents - 1}", agents)
        return idx.astype(np.int64)

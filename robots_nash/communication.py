"""Communication schemes: who broadcasts ``xh^i <- x^i`` at each step.

One small interface (:class:`Scheme`): at every step boundary ``t = step * dt`` after
t = 0 (where every agent broadcasts, ``t_0^i = 0``) the simulator calls
:meth:`Scheme.decide`, which returns a boolean mask of the agents that broadcast now;
after the network (:mod:`robots_nash.network`) has sent them it calls
:meth:`Scheme.broadcasted`, then :meth:`Scheme.advance` to move internal variables over
the step. Schemes keep what they computed in ``decide`` for ``advance``, so each step
costs one pass over the estimates.

* :class:`Continuous` -- everyone at every step (eq. ``csur`` sampled at the step).
* :class:`Periodic` -- everyone every ``period_s`` seconds (Theorem 2, ``Delta``).
* :class:`DynamicEvent` -- eq. ``eta`` for ``eta_i`` and trigger eq. ``der`` (Theorem 4).
* :class:`StaticEvent` -- the same trigger with the ``rho * eta_i`` term removed.

Event triggers are evaluated on step boundaries, so two broadcasts of one agent are at
least one step apart. A trigger needs ``||xh^i - x^i|| > 0``: re-sending an unchanged
value carries no information (this only matters for the static rule at exact consensus).
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from .errors import ParameterError
from .graphs import Graph
from .rule import check_positive


class Scheme(ABC):
    """Decides, each step, which agents broadcast."""

    name = "scheme"
    #: True when every agent broadcasts at every step (the log is then implicit).
    every_step = False

    def reset(self, graph: Graph, k: float, alpha: float, dt: float, n_agents: int) -> None:
        """Prepare for a run of ``n_agents`` with step ``dt`` (s)."""
        self.n_agents, self.dt = n_agents, dt

    #: True when :meth:`decide` needs the errors ``||xh^i - x^i||^2``.
    needs_errors = False

    @abstractmethod
    def decide(self, step: int, err2: np.ndarray | None, net) -> np.ndarray | None:
        """Agents that broadcast at ``t = step * dt``: bool (N,), or None for nobody.

        ``err2`` (N,) are ``||xh^i - x^i||^2`` (None unless :attr:`needs_errors`); ``net``
        (:mod:`robots_nash.network`) holds the broadcast values ``net.Xhat`` and the
        disagreement ``net.dis``.
        """

    def broadcasted(self, who: np.ndarray, err2: np.ndarray | None, net) -> None:
        """Agents ``who`` (int array) have just broadcast; ``err2`` are the errors after it."""

    def advance(self, net) -> None:
        """Move internal variables over one step (after the broadcasts of this instant)."""

    def params(self) -> dict:
        return {"scheme": self.name}


class Continuous(Scheme):
    """Broadcast at every step: the sampled version of eq. ``csur``."""

    name = "continuous"
    every_step = True

    def reset(self, graph, k, alpha, dt, n_agents):
        super().reset(graph, k, alpha, dt, n_agents)
        self._all = np.ones(n_agents, dtype=bool)

    def decide(self, step, err2, net):
        return self._all


class Periodic(Scheme):
    """Everyone broadcasts every ``period_s`` seconds, synchronously (Theorem 2).

    Parameters
    ----------
    period_s : float
        ``Delta`` (s), > 0 and an integer multiple of the step ``dt``.
    """

    name = "periodic"

    def __init__(self, period_s: float):
        self.period_s = check_positive("period_s", period_s)

    def reset(self, graph, k, alpha, dt, n_agents):
        super().reset(graph, k, alpha, dt, n_agents)
        ratio = self.period_s / dt
        self.period_steps = int(round(ratio))
        if self.period_steps < 1 or abs(ratio - self.period_steps) > 1e-6 * max(1.0, ratio):
            raise ParameterError("period_s", f"a positive integer multiple of dt_s = {dt:g} s",
                                 self.period_s)
        self._all = np.ones(n_agents, dtype=bool)

    def decide(self, step, err2, net):
        return self._all if step % self.period_steps == 0 else None

    def params(self):
        return {"scheme": self.name, "period_s": self.period_s}


class _EventBase(Scheme):
    """Shared machinery of the event-triggered rules (eq. ``der``)."""

    def __init__(self, b: float = 0.01, rho: float = 3.0, eta0: float = 1.0):
        self.b = check_positive("b", b)
        self.rho = check_positive("rho", rho)
        self.eta0 = check_positive("eta0", eta0)

    def reset(self, graph, k, alpha, dt, n_agents):
        super().reset(graph, k, alpha, dt, n_agents)
        #: beta_1 = alpha ||R L|| / k and beta_2 = (alpha - 1) k ||L|| / 2 (below eq. ``eta``).
        self.beta1 = alpha * graph.norm_RL / k
        self.beta2 = (alpha - 1.0) * k * graph.norm_L / 2.0
        #: m_i^2 = beta_1 + beta_2 + 2 d_i, the weight of ||xh^i - x^i||^2 in eq. ``der``.
        self.m2 = self.beta1 + self.beta2 + 2.0 * graph.degrees
        self.eta = np.full(n_agents, self.eta0)
        #: eq. ``eta`` over one step: ``eta <- decay eta + forcing_gain (dis - m2 err2)``.
        self.decay = math.exp(-self.b * dt)
        self.forcing_gain = (1.0 - self.decay) / self.b
        self.err2 = np.zeros(n_agents)

    @abstractmethod
    def _threshold(self, dis: np.ndarray) -> np.ndarray:
        ...

    needs_errors = True

    def decide(self, step, err2, net):
        self.err2 = err2
        fire = (self.m2 * err2 >= self._threshold(net.dis)) & (err2 > 0.0)
        return fire if fire.any() else None

    def broadcasted(self, who, err2, net):
        self.err2 = err2  # 0 for the broadcasters unless values are quantised

    def advance(self, net):
        """Eq. ``eta`` over one step: exact for ``-b eta``, forcing held at the step start."""
        self.eta = self.decay * self.eta + self.forcing_gain * (net.dis - self.m2 * self.err2)

    def params(self):
        return {"scheme": self.name, "b": self.b, "rho": self.rho, "eta0": self.eta0}


class DynamicEvent(_EventBase):
    """Dynamic event-triggered rule of Theorem 4.

    Agent i broadcasts at the first step boundary where (eq. ``der``, with the paper's
    ``sum_i`` read as ``sum_j``)::

        (beta_1 + beta_2 + 2 d_i) ||xh^i - x^i||^2 >= (1/2) sum_j a_ij ||xh^i - xh^j||^2 + rho eta_i

    and ``eta_i`` follows eq. ``eta``::

        eta_i' = -b eta_i + (1/2) sum_j a_ij ||xh^i - xh^j||^2 - (2 d_i + beta_1 + beta_2) ||xh^i - x^i||^2

    Parameters
    ----------
    b : float
        Decay rate of eta (1/s), > 0. Paper: 0.01.
    rho : float
        Weight of eta in the trigger, > 0. Paper: 3.
    eta0 : float
        ``eta_i(0) > 0`` (not stated in the paper).
    """

    name = "event"

    def _threshold(self, dis):
        return dis + self.rho * self.eta


class StaticEvent(_EventBase):
    """Static baseline: eq. ``der`` without the ``rho eta_i`` term (eta is not used)."""

    name = "static"

    def _threshold(self, dis):
        return dis

    def advance(self, net):
        return None

    def params(self):
        return {"scheme": self.name}


def make_scheme(name: str, period_s: float | None = None, b: float = 0.01, rho: float = 3.0,
                eta0: float = 1.0) -> Scheme:
    """Build a scheme by name: ``continuous``, ``periodic``, ``event`` or ``static``."""
    if name == "continuous":
        return Continuous()
    if name == "periodic":
        if period_s is None:
            raise ParameterError("period_s", "a period (s) for the periodic scheme", None)
        return Periodic(period_s)
    if name == "event":
        return DynamicEvent(b=b, rho=rho, eta0=eta0)
    if name == "static":
        return StaticEvent(b=b, rho=rho, eta0=eta0)
    raise ParameterError("scheme", "one of 'continuous', 'periodic', 'event', 'static'", name)

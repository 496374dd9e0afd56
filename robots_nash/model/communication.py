"""Communication schemes: who broadcasts ``xh^i <- x^i`` at each step.

A scheme is its parameters plus a compiled form (:class:`SchemeForm`): the one loop
(:mod:`robots_nash.sim`) evaluates the built-in rules below in machine code, eq. ``der`` and
eq. ``eta`` in :mod:`robots_nash.sim.phases`. A scheme of your own subclasses :class:`Scheme`
and implements :meth:`Scheme.decide` (and, if it has internal variables,
:meth:`Scheme.broadcasted` / :meth:`Scheme.advance`); the loop calls them through its
Python hook at every step boundary ``t = step * dt`` after t = 0 (where every agent
broadcasts, ``t_0^i = 0``).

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
from typing import NamedTuple

import numpy as np

from ..errors import ParameterError, check_positive
from .compiled import overridden
from .graphs import Graph
from .registry import SCHEMES

__all__ = ["Continuous", "DynamicEvent", "Periodic", "PeriodicEvent", "SCHEME_CONTINUOUS", "SCHEME_EVENT",
           "SCHEME_PERIODIC", "SCHEME_PYTHON", "SCHEME_STATIC", "Scheme", "SchemeForm", "StaticEvent", "make_scheme"]

#: Kinds of :class:`SchemeForm`: labels only (the loop reads the form's behaviour flags).
SCHEME_CONTINUOUS, SCHEME_PERIODIC, SCHEME_EVENT, SCHEME_STATIC, SCHEME_PYTHON = range(5)


class SchemeForm(NamedTuple):
    """A scheme's compiled form: what the loop does, as flags and numbers
    (read by :func:`robots_nash.sim.phases.decide` and ``eta_step``; see
    :mod:`robots_nash.sim.phases.trigger`). Build it with :meth:`build`.

    Attributes
    ----------
    kind : int
        ``SCHEME_*``, a label; the loop never reads it.
    m2 : (N,)
        ``m_i^2 = beta_1 + beta_2 + 2 d_i``, the weight of ``||xh^i - x^i||^2`` in eq. ``der``
        (a graph that changes rewrites it when ``trigger`` or ``dynamic``).
    eta : (N,)
        ``eta_i``, advanced in place (the scheme's own :attr:`DynamicEvent.eta`).
    hook : bool
        The loop calls the scheme's Python methods (``decide``, ``broadcasted``, ``advance``)
        through its hook; the flags below are then unused.
    reads_errors : bool
        The loop computes every agent's ``||xh^i - x^i||^2`` at every communication instant
        (for the trigger, eq. ``eta`` or the hook).
    every : int
        The scheme is evaluated at the steps that are multiples of ``every`` (>= 1).
    trigger : bool
        At those steps eq. ``der`` decides per agent (True), or every agent broadcasts (False).
    dynamic : bool
        ``rho eta_i`` is in eq. ``der``'s threshold and eq. ``eta`` advances ``eta`` every step.
    rho, decay, gain : float
        eq. ``der``'s ``rho``; eq. ``eta`` over one step: ``eta <- decay eta + gain (dis - m2 err2)``.
    """

    kind: int
    m2: np.ndarray
    eta: np.ndarray
    hook: bool = False
    reads_errors: bool = False
    every: int = 1
    trigger: bool = False
    dynamic: bool = False
    rho: float = 0.0
    decay: float = 0.0
    gain: float = 0.0

    @classmethod
    def build(cls, kind: int, n_agents: int, *, m2: np.ndarray | None = None, eta: np.ndarray | None = None,
              hook: bool = False, reads_errors: bool = False, every: int = 1, trigger: bool = False,
              dynamic: bool = False, rho: float = 0.0, decay: float = 0.0, gain: float = 0.0) -> SchemeForm:
        """The form with every field of the type the compiled loop was compiled for (another type
        would compile the loop anew); ``m2`` and ``eta`` default to zeros (N,), ``eta`` is kept as
        given (the loop advances it in place)."""
        if isinstance(every, bool) or int(every) != every or every < 1:
            raise ParameterError("SchemeForm.every", "an integer >= 1 (steps between evaluations)", every)
        for name, a in (("m2", m2), ("eta", eta)):
            if a is not None and (not isinstance(a, np.ndarray) or a.dtype != np.float64 or a.shape != (n_agents,)
                                  or not a.flags.c_contiguous):
                raise ParameterError(f"SchemeForm.{name}", f"a float64 array of shape ({n_agents},)", a)
        z = np.zeros(n_agents)
        return cls(int(kind), z if m2 is None else m2, z.copy() if eta is None else eta, bool(hook),
                   bool(reads_errors), int(every), bool(trigger), bool(dynamic), float(rho), float(decay), float(gain))


class Scheme:
    """Decides, each step, which agents broadcast.

    Subclass it for a scheme of your own and implement :meth:`decide`; the built-in schemes
    are compiled (:meth:`compiled_form`) and do not go through these methods.
    """

    name = "scheme"
    #: True when every agent broadcasts at every step (the log is then implicit).
    every_step = False

    def reset(self, graph: Graph, k: float, alpha: float, dt: float, n_agents: int) -> None:
        """Prepare for a run of ``n_agents`` with step ``dt`` (s)."""
        self.n_agents, self.dt = n_agents, dt

    def compiled_form(self) -> SchemeForm:
        """What the loop runs (after :meth:`reset`): here the Python hook."""
        return SchemeForm.build(SCHEME_PYTHON, self.n_agents, hook=True, reads_errors=True)

    def decide(self, step: int, err2: np.ndarray, net) -> np.ndarray | None:
        """Agents that broadcast at ``t = step * dt``: bool (N,), or None for nobody.

        ``err2`` (N,) are ``||xh^i - x^i||^2``; ``net`` has read-only views ``Xhat`` (N, N, n),
        the last broadcasts, ``C`` (N, N, n), the consensus terms, and ``dis`` (N,), the
        disagreement ``(1/2) sum_j a_ij ||xh^i - xh^j||^2``.
        """
        raise NotImplementedError(f"{type(self).__name__} must implement decide() (a scheme of your own)")

    def broadcasted(self, who: np.ndarray, err2: np.ndarray, net) -> None:
        """Agents ``who`` (int array) have just broadcast; ``err2`` are the errors after it."""

    def advance(self, net) -> None:
        """Move internal variables over one step (after the broadcasts of this instant)."""

    def params(self) -> dict:
        return {"scheme": self.name}

    def _own_form(self, owner: type, form: SchemeForm) -> SchemeForm:
        """``form`` unless ``type(self)`` overrides the Python methods (then the hook)."""
        if overridden(self, owner, ("decide", "broadcasted", "advance")):
            return Scheme.compiled_form(self)
        return form


@SCHEMES.register("continuous", theorem="Theorem 1", directed_theorem="Corollary 1", params=(), cycle=True)
class Continuous(Scheme):
    """Broadcast at every step: the sampled version of eq. ``csur``."""

    every_step = True

    def compiled_form(self) -> SchemeForm:
        return self._own_form(Continuous, SchemeForm.build(SCHEME_CONTINUOUS, self.n_agents))


@SCHEMES.register("periodic", theorem="Theorem 2", params=("period_s",), cycle=True, label="Delta = {period_s:g} s")
class Periodic(Scheme):
    """Everyone broadcasts every ``period_s`` seconds, synchronously (Theorem 2).

    Parameters
    ----------
    period_s : float
        ``Delta`` (s), > 0 and an integer multiple of the step ``dt``.
    """

    def __init__(self, period_s: float):
        self.period_s = check_positive("period_s", period_s)

    def reset(self, graph, k, alpha, dt, n_agents):
        super().reset(graph, k, alpha, dt, n_agents)
        ratio = self.period_s / dt
        self.period_steps = int(round(ratio))
        if self.period_steps < 1 or abs(ratio - self.period_steps) > 1e-6 * max(1.0, ratio):
            raise ParameterError("period_s", f"a positive integer multiple of dt_s = {dt:g} s",
                                 self.period_s)

    def compiled_form(self) -> SchemeForm:
        return self._own_form(Periodic, SchemeForm.build(SCHEME_PERIODIC, self.n_agents, every=self.period_steps))

    def params(self):
        return {"scheme": self.name, "period_s": self.period_s}


class _EventBase(Scheme):
    """Shared parameters of the event-triggered rules (eq. ``der``)."""

    kind = SCHEME_EVENT
    #: ``rho eta_i`` in the trigger and eq. ``eta`` advanced (:attr:`SchemeForm.dynamic`).
    dynamic = True
    #: Steps between evaluations of the trigger (:attr:`SchemeForm.every`).
    every = 1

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

    def compiled_form(self) -> SchemeForm:
        m2 = np.array(np.broadcast_to(self.m2, (self.n_agents,)), dtype=float)  # writable: a changing graph sets it
        return self._own_form(type(self)._owner(), SchemeForm.build(
            self.kind, self.n_agents, m2=m2, eta=self.eta, reads_errors=True, trigger=True, every=self.every,
            dynamic=self.dynamic, rho=self.rho, decay=self.decay, gain=self.forcing_gain))

    def params(self):
        return {"scheme": self.name, "b": self.b, "rho": self.rho, "eta0": self.eta0}


@SCHEMES.register("event", theorem="Theorem 4", params=("b", "rho", "eta0"), cycle=True,
                  label="b = {b:g}, rho = {rho:g}")
class DynamicEvent(_EventBase):
    """Dynamic event-triggered rule of Theorem 4.

    Agent i broadcasts at the first step boundary where (eq. ``der``, with the paper's
    ``sum_i`` read as ``sum_j``)::

        (beta_1 + beta_2 + 2 d_i) ||xh^i - x^i||^2 >= (1/2) sum_j a_ij ||xh^i - xh^j||^2 + rho eta_i

    and ``eta_i`` follows eq. ``eta``::

        eta_i' = -b eta_i + (1/2) sum_j a_ij ||xh^i - xh^j||^2 - (2 d_i + beta_1 + beta_2) ||xh^i - x^i||^2

    Both are compiled (:func:`robots_nash.sim.phases.decide`, ``eta_step``).

    Parameters
    ----------
    b : float
        Decay rate of eta (1/s), > 0. Paper: 0.01.
    rho : float
        Weight of eta in the trigger, > 0. Paper: 3.
    eta0 : float
        ``eta_i(0) > 0`` (not stated in the paper).
    """

    kind = SCHEME_EVENT

    @staticmethod
    def _owner() -> type:
        return DynamicEvent


@SCHEMES.register("static", theorem=None, params=("b", "rho", "eta0"), cycle=False, baseline=True)
class StaticEvent(_EventBase):
    """Static baseline: eq. ``der`` without the ``rho eta_i`` term (eta is not used)."""

    kind = SCHEME_STATIC
    dynamic = False

    @staticmethod
    def _owner() -> type:
        return StaticEvent

    def params(self):
        return {"scheme": self.name}


@SCHEMES.register("periodic_event", theorem=None, params=("sample_period_s", "b", "rho", "eta0"), cycle=True,
                  compare=False, label="h = {sample_period_s:g} s, b = {b:g}, rho = {rho:g}",
                  no_theorem="the paper's Theorem 4 is for a trigger evaluated at every instant, not at multiples "
                             "of communication.sample_period_s (periodic event-triggered communication, Heemels, "
                             "Donkers and Teel, IEEE TAC 2013)")
class PeriodicEvent(_EventBase):
    """Periodic event-triggered rule: eq. ``der`` evaluated only at multiples of a sample period h.

    Radios and processors sample: agent i checks the dynamic trigger of :class:`DynamicEvent`
    (eq. ``der``) at ``t = k h`` only, and broadcasts there when it holds; ``eta_i`` follows eq.
    ``eta`` at every step in between, as in :class:`DynamicEvent` (Heemels, Donkers and Teel,
    "Periodic event-triggered control for linear systems", IEEE TAC 2013). Two broadcasts of one
    agent are at least h apart. No theorem of the paper covers it (the run's warnings say so).

    Parameters
    ----------
    sample_period_s : float
        h (s), > 0 and an integer multiple of the step ``dt``.
    b, rho, eta0 : float
        As for :class:`DynamicEvent`.
    """

    def __init__(self, sample_period_s: float, b: float = 0.01, rho: float = 3.0, eta0: float = 1.0):
        super().__init__(b=b, rho=rho, eta0=eta0)
        self.sample_period_s = check_positive("sample_period_s", sample_period_s)

    def reset(self, graph, k, alpha, dt, n_agents):
        super().reset(graph, k, alpha, dt, n_agents)
        ratio = self.sample_period_s / dt
        self.every = int(round(ratio))
        if self.every < 1 or abs(ratio - self.every) > 1e-6 * max(1.0, ratio):
            raise ParameterError("sample_period_s", f"a positive integer multiple of dt_s = {dt:g} s",
                                 self.sample_period_s)

    @staticmethod
    def _owner() -> type:
        return PeriodicEvent

    def params(self):
        return {**super().params(), "sample_period_s": self.sample_period_s}


def make_scheme(name: str, period_s: float | None = None, b: float = 0.01, rho: float = 3.0,
                eta0: float = 1.0, **params: float) -> Scheme:
    """Build a registered scheme by name (:data:`~robots_nash.model.registry.SCHEMES`).

    Each scheme takes the parameters its entry lists (fact ``params``) from the keywords; a
    parameter it needs that is None is an error naming it.
    """
    entry = SCHEMES[name]
    given = {"period_s": period_s, "b": b, "rho": rho, "eta0": eta0, **params}
    kwargs = {}
    for key in entry.fact("params", ()):
        if given.get(key) is None:
            raise ParameterError(key, f"a value for the {name} scheme", None)
        kwargs[key] = given[key]
    return entry.cls(**kwargs)

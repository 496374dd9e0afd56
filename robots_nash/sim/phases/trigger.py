"""Communication: who broadcasts (eq. ``der``) and the dynamic variable ``eta`` (eq. ``eta``), compiled.

Both read only the behaviour a scheme's form describes
(:class:`~robots_nash.model.communication.SchemeForm`), never which scheme it is:

* ``every``: the scheme is evaluated at the steps that are multiples of ``every`` (1: every step);
* ``trigger``: at such a step, eq. ``der`` decides per agent (True), or everyone broadcasts (False);
* ``dynamic``: the ``rho eta_i`` term is in eq. ``der``'s threshold, and eq. ``eta`` advances
  ``eta`` at every step (True), or neither (False).

So continuous is ``every = 1``; periodic ``every = period / dt``; the dynamic event rule
``trigger``, ``dynamic``; the static one ``trigger`` alone; a periodic event-triggered rule
(eq. ``der`` evaluated at multiples of a sample period h, eq. ``eta`` every step) is
``every = h / dt``, ``trigger``, ``dynamic``.
"""
from __future__ import annotations

from ...model.communication import SchemeForm
from ...model.compiled import njit_callee

__all__ = ["decide", "eta_step"]


@njit_callee
def decide(s: int, scheme: SchemeForm, net, work) -> int:
    """The agents that broadcast at step ``s`` into ``work.who``; returns how many.

    None unless ``s`` is a multiple of ``scheme.every``. Then everyone (no ``trigger``), or
    (eq. ``der``) those with ``m_i^2 ||xh^i - x^i||^2 >= dis_i + rho eta_i`` and
    ``||xh^i - x^i|| > 0``, with ``m_i^2 = beta_1 + beta_2 + 2 d_i``; without ``dynamic`` the
    threshold is ``dis_i`` alone. ``work.err2`` must hold this step's errors for the trigger.
    """
    net_dis = net.dis
    scheme_eta = scheme.eta
    scheme_m2 = scheme.m2
    scheme_rho = scheme.rho
    every = scheme.every
    trigger = scheme.trigger
    dynamic = scheme.dynamic
    work_err2 = work.err2
    work_who = work.who
    N, nw = work_err2.size, 0  # one return, the form's fields read first: as fast as a branch on a kind
    if every == 1 or s % every == 0:
        if not trigger:
            for i in range(N):
                work_who[nw] = i
                nw += 1
        else:
            for i in range(N):
                e2 = work_err2[i]
                thr = net_dis[i] + scheme_rho * scheme_eta[i] if dynamic else net_dis[i]
                if scheme_m2[i] * e2 >= thr and e2 > 0.0:
                    work_who[nw] = i
                    nw += 1
    return nw


@njit_callee
def eta_step(scheme: SchemeForm, net, work) -> None:
    """Eq. ``eta`` over one step (a ``dynamic`` scheme), exact for ``-b eta`` with the forcing held
    at the step start: ``eta_i <- e^{-b dt} eta_i + (1 - e^{-b dt}) / b (dis_i - m_i^2 ||xh^i - x^i||^2)``."""
    net_dis = net.dis
    scheme_decay = scheme.decay
    scheme_eta = scheme.eta
    scheme_gain = scheme.gain
    scheme_m2 = scheme.m2
    work_err2 = work.err2
    if scheme.dynamic:
        for i in range(scheme_eta.size):
            scheme_eta[i] = scheme_decay * scheme_eta[i] + scheme_gain * (net_dis[i] - scheme_m2[i] * work_err2[i])

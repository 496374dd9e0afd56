"""The estimator's phases, chosen when the loop is compiled (``rule.estimator``).

The driver (:mod:`robots_nash.sim.loop`) calls :func:`est_errors`, :func:`est_gradient`,
:func:`est_control` and :func:`est_advance` with the aggregate estimator's form ``agg``
(:class:`~robots_nash.model.estimators.AggregateForm`) or None. Each is inlined into the driver
(numba's ``inline="always"``) and tests ``agg is None``: numba prunes that branch on the type of
the driver's argument before typing, so None compiles exactly the paper's phases
(:mod:`~robots_nash.sim.phases.estimates`, :mod:`~robots_nash.sim.phases.control`) and a form the
aggregate estimator's (:mod:`~robots_nash.sim.phases.aggregate`). No branch is left in the
compiled step, and the driver's body keeps one call per phase. (Compiled code: njit callers,
:mod:`robots_nash.model.compiled`.)
"""
from __future__ import annotations

from ...model.compiled import njit_inline
from .aggregate import agg_errors, agg_gradient, agg_step
from .control import control, game_gradient
from .estimates import advance_estimates, all_errors

__all__ = ["est_advance", "est_control", "est_errors", "est_gradient"]

# Plain inlined functions, not ``overload``s: numba compiles an overload's implementation on its
# own (lowering included) before inlining its typed IR, which made a cold first run about 10 s
# slower (scripts/compile_cost.py).


@njit_inline
def est_errors(s, par, store, net, work, agg):
    """The trigger's errors ``err2`` of every agent: the estimates' (:func:`all_errors`) or the
    tracking variables' (:func:`agg_errors`)."""
    if agg is None:
        all_errors(s, par, store, net, work)
    else:
        agg_errors(agg, net, work)


@njit_inline
def est_gradient(s, par, game, store, work, agg):
    """The smooth gradients ``work.grad``: at the estimates (:func:`game_gradient`) or at the
    tracked aggregate (:func:`agg_gradient`)."""
    if agg is None:
        game_gradient(s, par, game, store, work)
    else:
        agg_gradient(game, agg, work)


@njit_inline
def est_control(par, game, net, work, agg):
    """The control ``work.u``: eq. ``dsur`` (:func:`control`) or eq. ``agg-u`` with eq. ``agg-z``'s
    step (:func:`agg_step`)."""
    if agg is None:
        control(par, game, net, work)
    else:
        agg_step(par, game, net, agg, work)


@njit_inline
def est_advance(par, store, net, agg):
    """The estimates' step along ``S_i C_i`` (:func:`advance_estimates`); nothing for the aggregate
    estimator (its step is in :func:`est_control`)."""
    if agg is None:
        advance_estimates(par, store, net)

"""The compiled forms' decorators (:mod:`robots_nash.model.compiled`): a function compiled without a
Python entry gives compiled callers what the plain one gives, and refuses a Python call."""
from __future__ import annotations

import numpy as np
import pytest

from robots_nash.model.compiled import njit, njit_callee
from robots_nash.model.safety.qp import project_polytope
from robots_nash.sim import phases as ph


def _weighted(a, w):
    out = 0.0
    for k in range(a.size):
        out += a[k] * w ** k
    return out


plain = njit(_weighted)
callee = njit_callee(_weighted)


@njit
def _through_plain(a, w):
    return plain(a, w)


@njit
def _through_callee(a, w):
    return callee(a, w)


def test_a_compiled_caller_gets_the_same_bits_through_a_callee_without_python_entry():
    a = np.random.default_rng(3).normal(size=17)
    expected = sum(a[k] * 0.7 ** k for k in range(a.size))  # independent: plain Python
    got = _through_callee(a, 0.7)
    assert got == _through_plain(a, 0.7)
    assert got == pytest.approx(expected, rel=1e-14)


@pytest.mark.parametrize("fn, name", [(callee, "_weighted"), (ph.edge_terms, "edge_terms"),
                                      (ph.broadcast_perfect, "broadcast_perfect"),
                                      (project_polytope, "project_polytope")])
def test_a_python_call_of_a_callee_is_a_clear_type_error(fn, name):
    # without the refusal numba would enter machine code that has no Python entry (a crash)
    with pytest.raises(TypeError, match=rf"{name} is compiled code without a Python entry: call it from an njit"):
        fn(np.zeros(2), 1.0)


def test_a_callee_is_still_a_numba_dispatcher():
    from numba.core.dispatcher import Dispatcher

    assert isinstance(callee, Dispatcher) and isinstance(ph.edge_terms, Dispatcher)
    assert callee.py_func is _weighted

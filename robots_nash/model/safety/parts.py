"""The safety form's numbers and arrays, grouped by job as the per-robot code takes them (compiled).

Taken once per step, outside the loop over robots (:func:`parts`): every access to a form's array
inside that loop costs a reference count (measured: 0.5 us per robot at N = 100).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..compiled import njit_inline

__all__ = ["Gains", "Memory", "PairList", "Parts", "Rows", "Walls", "Work", "pair_list_of", "parts"]


class Gains(NamedTuple):
    """The numbers of one robot's rows and QP (strategy units; see :class:`~.filter.SafetyForm`)."""

    k0: float
    k1: float
    kvi: float
    kvj: float
    d2: float
    r2: float
    ulim: float
    swerve: float
    soft: float
    blend: float


class Walls(NamedTuple):
    """The arena walls: ``on`` (False: none), ``lo``, ``hi`` (2,)."""

    on: bool
    lo: np.ndarray
    hi: np.ndarray


class Rows(NamedTuple):
    """One robot's QP rows ``G[k] . u >= c[k]`` (unit normals; G (M, 2), c (M,)), and ``nbr`` (M,) int64:
    the neighbour of each pair row."""

    G: np.ndarray
    c: np.ndarray
    nbr: np.ndarray


class Work(NamedTuple):
    """Scratch of the QP methods and the statistics: active rows ``act``, multipliers ``lam``, the
    Cholesky factor ``gram``, vectors ``r``, ``z``, ``wv``, the form's ``stats`` and ``qcert`` (see
    :class:`~.filter.SafetyForm`)."""

    act: np.ndarray
    lam: np.ndarray
    gram: np.ndarray
    r: np.ndarray
    z: np.ndarray
    wv: np.ndarray
    stats: np.ndarray
    qcert: np.ndarray


class Memory(NamedTuple):
    """The unknowns ``y`` and centre ``y0`` of one robot's QP, and what each robot keeps from step to
    step: ``warm`` (the fallback's last solution), ``cert`` (the last infeasibility certificate),
    ``wact`` (the last active set)."""

    y: np.ndarray
    y0: np.ndarray
    warm: np.ndarray
    cert: np.ndarray
    wact: np.ndarray


class PairList(NamedTuple):
    """The pair rows of one step: robot i's ``deg[i]`` rows ``G``, ``c``, ``nbr`` at ``i (C + 8)``."""

    G: np.ndarray
    c: np.ndarray
    nbr: np.ndarray
    deg: np.ndarray


class Parts(NamedTuple):
    """A :class:`~.filter.SafetyForm` by job."""

    rows: Rows
    walls: Walls
    gains: Gains
    work: Work
    mem: Memory


@njit_inline
def parts(f):
    """The :class:`Parts` of the form ``f``."""
    gains = Gains(f.k0, f.k1, f.kvi, f.kvj, f.d2, f.r2, f.ulim, f.swerve, f.soft, f.blend)
    work = Work(f.act, f.lam, f.gram, f.r, f.z, f.wv, f.stats, f.qcert)
    return Parts(Rows(f.G, f.c, f.nbr), Walls(f.walls, f.lo, f.hi), gains, work,
                 Memory(f.y, f.y0, f.warm, f.cert, f.wact))


@njit_inline
def pair_list_of(f):
    """The form's :class:`PairList`."""
    return PairList(f.pg, f.pc, f.pn, f.deg)

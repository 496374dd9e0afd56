"""The memory budget of a run: what it allocates, and what to change when that does not fit.

:func:`run_footprint` counts the bytes of the arrays a :class:`~robots_nash.sim.simulation.Simulation`
allocates; the scenario loader (``simulation.memory_gib``) and the simulation itself refuse a run
over budget before anything is allocated, with :func:`memory_advice` naming the option that makes
it fit. :func:`estimate_schedule` decides how many estimate snapshots a run keeps.
"""
from __future__ import annotations

import math

from ..errors import ParameterError, check_int

__all__ = ["LAZY_MIN_AGENTS", "MEMORY_LIMIT_BYTES", "RECORD_LIMIT_BYTES", "check_memory", "check_record_limit",
           "eager_limit_agents", "estimate_schedule", "memory_advice", "record_rows", "run_footprint"]

#: From this many agents on, aggregative games use the O(N n)-per-step lazy estimate store.
LAZY_MIN_AGENTS = 32
#: The most memory the record buffers of one run may take (positions, velocities, snapshots).
RECORD_LIMIT_BYTES = 8 * 2**30
#: Default memory a run may allocate (estimate arrays, network, records, event log); see run_footprint.
MEMORY_LIMIT_BYTES = 8 * 2**30


def estimate_schedule(n_steps: int, N: int, n: int, estimate_frames: int | None,
                      estimate_budget_bytes: int) -> tuple[int, int]:
    """``(est_every, buffer frames)`` of the estimate snapshots of a run.

    ``estimate_frames = None`` (or 0, as scenario files write it): no snapshots at all (the
    record's final estimates are then materialised when it is made); otherwise ``frames = max(2,
    min(estimate_frames, budget // (8 N^2 n)))`` snapshots are aimed at, one every
    ``est_every = max(1, n_steps // frames)`` steps.
    """
    if not estimate_frames:
        return n_steps + 1, 0
    frames = int(max(2, min(estimate_frames, estimate_budget_bytes // max(1, 8 * N * N * n))))
    est_every = max(1, n_steps // frames)
    return est_every, n_steps // est_every + 2


def record_rows(n_steps: int, record_every: int) -> int:
    """Rows of a run's record (the loop's, and a plant's own): every ``record_every``-th of ``n_steps``
    steps (``record_every`` clamped to 1 .. n_steps + 1) from step 0, the last step, and one spare for the
    last finite state of a run that diverges."""
    return n_steps // max(1, min(record_every, n_steps + 1)) + 2


def run_footprint(N: int, n: int, n_steps: int, *, n_edges: int, lazy: bool, record_every: int = 1,
                  estimate_frames: int | None = 200, estimate_budget_bytes: int = 64 * 2**20, faulty: bool = False,
                  delay_hi: int = 0, events: int = 0, tracked: int = 0, body_floats: int = 0) -> dict[str, int]:
    """Bytes a run allocates, by item (what :class:`~robots_nash.sim.simulation.Simulation` checks
    against ``memory_limit_bytes`` before allocating).

    Parameters
    ----------
    N, n, n_steps : int
        Agents, strategy dimension, steps.
    n_edges : int
        Directed edges E (2 per undirected edge).
    lazy : bool
        Lazy estimate store (aggregative games): anchors and drifts, two (N, N n) arrays;
        eager: one materialised (N, N n) array.
    record_every, estimate_frames, estimate_budget_bytes : int
        As in :class:`~robots_nash.sim.simulation.RunOptions`.
    faulty, delay_hi : bool, int
        A ``[faults]`` run and its largest delay (steps): per-link received values (E, N n) and a
        message pool of ``E (1 + min(max(delay_hi, 1), 8))`` rows of N n floats.
    events : int
        Broadcasts the event log is sized for (16 bytes each; at least ``max(4 N, 1024)``).
    tracked : int
        m of the aggregate estimator (``rule.estimator = "aggregate"``), 0 for the paper's: its
        ``estimates`` are 3 arrays of 8 N m bytes (``z``, ``yh``, ``C``) and its ``snapshots`` the
        final tracking variables (8 N m bytes; no snapshots during the run).
    body_floats : int
        Floats per robot per record that the plant records itself (``recorded_floats``; 3 for a wheeled
        robot: its heading and two wheel speeds), counted with the ``records``.

    Returns
    -------
    dict of str to int
        Bytes of ``estimates``: 3 (eager: the store, which takes the initial estimates over, the
        last broadcasts ``xh`` and the consensus terms ``C``) or 4 (lazy: the anchors, which take
        the initial estimates over, the drifts, ``xh`` and ``C``) arrays of 8 N^2 n bytes;
        ``snapshots``: the estimate snapshots and their times, twice (a copied record copies them),
        or without snapshots the final estimates the record materialises; ``records``: times,
        positions and velocities and the plant's own rows, twice (ditto); ``network``: 12 numbers of 8
        bytes per edge (the Laplacian, the rule's columns, the edge lists), and for faults the per-link values and the
        message pool; ``event_log``: broadcast steps and agents;
        ``total``: their sum.
    """
    W = N * n
    row = 8 * N * (tracked or W)
    est_every, n_est = estimate_schedule(n_steps, N, n, None if tracked else estimate_frames, estimate_budget_bytes)
    n_rec = record_rows(n_steps, record_every)
    out = {"estimates": row * (4 if lazy and not tracked else 3),
           "snapshots": 2 * 8 * n_est * (1 + N * W) + (row if n_est == 0 else 0),
           "records": 2 * 8 * n_rec * (1 + 2 * W + N * body_floats),
           "network": 8 * n_edges * 12 + (8 * n_edges * W * (2 + min(max(delay_hi, 1), 8)) if faulty else 0),
           "event_log": 16 * max(events, 4 * N, 1024)}
    out["total"] = sum(out.values())
    return out


def memory_advice(fp: dict[str, int], limit: int, N: int, n: int, n_steps: int, lazy: bool,
                  aggregative: bool, tracked: int = 0, body_floats: int = 0) -> tuple[str, str, object]:
    """``(field, expected, got)`` for a run whose :func:`run_footprint` ``fp`` exceeds ``limit`` bytes:
    the option that makes it fit (``estimate_frames``, ``record_every``) or, when the estimate
    arrays alone do not fit, the number of agents at which they stop fitting (``tracked``: m of
    the aggregate estimator, whose arrays are linear in N; 0 for the paper's; ``body_floats`` as in
    :func:`run_footprint`)."""
    head = f"a run that fits in {limit / 2**30:.3g} GiB (it would need {fp['total'] / 2**30:.3g} GiB"
    rest = fp["total"] - fp["snapshots"] - fp["records"]
    W = N * n
    min_snap, per_frame = 8 * N * (tracked or W), 16 * (1 + N * W)  # estimate_frames = 0: the final estimates only
    per_rec = 16 * (1 + 2 * W + N * body_floats)
    min_rec = 3 * per_rec  # record_every = n_steps: 3 records
    if rest + min_snap + min_rec <= limit:
        snaps = fp["snapshots"] / 2**30
        if rest + fp["snapshots"] + min_rec <= limit:
            every = -(-n_steps // max(1, (limit - rest - fp["snapshots"]) // per_rec - 2))
            return "record_every", f"{head}, {fp['records'] / 2**30:.3g} GiB of it recorded positions and " \
                f"velocities; record_every >= {every} makes it fit)", "too many records"
        if rest + min_snap + fp["records"] <= limit:
            frames = (limit - rest - fp["records"]) // per_frame - 2
            fit = (f"estimate_frames <= {frames}" if frames >= 2 else
                   "estimate_frames = 0 (None in the Python API: no snapshots)")
            return "estimate_frames", f"{head}, {snaps:.3g} GiB of it estimate snapshots; {fit} makes it fit)", \
                "too many snapshots"
        every = -(-n_steps // max(1, (limit - rest - min_snap) // per_rec - 2))
        return "estimate_frames", (f"{head}, {snaps:.3g} GiB of it estimate snapshots and "
                                   f"{fp['records'] / 2**30:.3g} GiB records; estimate_frames = 0 (None in the "
                                   f"Python API) with record_every >= {every} makes it fit)"), \
            "too many snapshots and records"
    if tracked:
        return "n_agents", (f"{head}; the aggregate estimator and the network keep 3 arrays of N m = {N * tracked} "
                            f"floats ({fp['estimates'] / 2**30:.3g} GiB) and {fp['network'] / 2**30:.3g} GiB of "
                            f"edges: fewer agents or a sparser graph make it fit)"), N
    arrays = 4 if lazy else 3
    n_max = int(math.isqrt(max(0, limit) // (arrays * 8 * max(1, n))))
    store = "lazy" if lazy else "eager"
    why = ("" if aggregative or lazy else
           "; the game is not aggregative, so its estimates must be materialised (the eager store)")
    return "n_agents", (f"{head}; the {store} estimate store and the network keep {arrays} arrays of N^2 n = "
                        f"{N * W} floats, {fp['estimates'] / 2**30:.3g} GiB, which exceed the budget above N = "
                        f"{n_max}{why})"), N


def eager_limit_agents(n: int, budget_bytes: int) -> int:
    """The largest N whose eager estimate arrays (3 of 8 N^2 n bytes) fit in ``budget_bytes``."""
    return int(math.isqrt(max(0, budget_bytes) // (3 * 8 * max(1, n))))


def check_record_limit(n_steps: int, N: int, n: int, n_rec: int, n_est: int, record_every: object) -> None:
    """Refuse, before allocating, records of ``n_rec`` rows and ``n_est`` estimate snapshots that
    exceed :data:`RECORD_LIMIT_BYTES`, naming the ``record_every`` that makes them fit."""
    need = 8 * (n_rec * (1 + 2 * N * n) + n_est * (1 + N * N * n))
    if need <= RECORD_LIMIT_BYTES:
        return
    per = 8 * (1 + 2 * N * n)
    fit = -(-n_steps * per // max(1, RECORD_LIMIT_BYTES - 8 * n_est * (1 + N * N * n))) + 1
    raise ParameterError("record_every", f"a run whose records fit in {RECORD_LIMIT_BYTES / 2**30:.0f} GiB "
                         f"(it would need {need / 2**30:.3g} GiB for {n_steps} steps; record_every >= "
                         f"{fit} makes it fit)", record_every)


def check_memory(fp: dict[str, int], limit: object, N: int, n: int, n_steps: int, lazy: bool,
                 aggregative: bool, tracked: int = 0, body_floats: int = 0) -> None:
    """Refuse a run whose :func:`run_footprint` ``fp`` exceeds ``limit`` (``memory_limit_bytes``,
    an int >= 1), with the advice of :func:`memory_advice`."""
    check_int("memory_limit_bytes", limit, 1)
    if fp["total"] > limit:
        raise ParameterError(*memory_advice(fp, limit, N, n, n_steps, lazy, aggregative, tracked, body_floats))

"""Markdown tables read from run records: the paper's Table 2 and scheme comparisons.

Agents are labelled 1..N in these human-facing tables, as in the paper; data files
(``events.csv``, ``trajectory.npz``) use the 0-based array index.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from ..sim.record import STEP_TOLERANCES, RunRecord

__all__ = ["TOLERANCES", "compare_table", "convergence_facts", "divergence_note", "table2"]

#: Error tolerances (strategy units) of the comparison table.
TOLERANCES = STEP_TOLERANCES  # the ones the loop tracks at step resolution


def _fmt(v: float | None, spec: str = ".4g") -> str:
    if v is None or not math.isfinite(v):
        return "-"
    return format(v, spec)


def _markdown(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def table2(record: RunRecord) -> str:
    """The paper's Table 2 for ``record``: per agent, events and min / mean / max interval.

    Events are broadcasts after t = 0 (every agent's initial broadcast ``t_0 = 0`` is not
    counted); intervals are measured from t = 0, in seconds. The layout is the paper's
    (one column per agent) up to 10 agents, transposed (one row per agent) beyond.
    """
    counts = record.events.counts()
    iv = record.events.intervals()
    N = record.n_agents
    stats = [[str(int(counts[i])), _fmt(iv["min"][i]), _fmt(iv["mean"][i]), _fmt(iv["max"][i])]
             for i in range(N)]
    names = ["Event times", "Min interval (s)", "Mean interval (s)", "Max interval (s)"]
    if N <= 10:
        header = ["Agent"] + [str(i + 1) for i in range(N)]
        rows = [[name] + [stats[i][r] for i in range(N)] for r, name in enumerate(names)]
    else:
        header = ["Agent"] + names
        rows = [[str(i + 1)] + stats[i] for i in range(N)]
    return _markdown(header, rows)


def convergence_facts(record: RunRecord, tolerances: Sequence[float] = TOLERANCES) -> dict:
    """Time to each tolerance, broadcasts (all agents) until then, final error, divergence."""
    out: dict = {"final_error": record.final_error,
                 "final_time_s": float(record.times_s[-1]) if record.times_s.size else None,  # a zero-row record
                 "broadcasts_total": int(record.events.counts().sum()),
                 "diverged": bool(record.diverged), "message": record.message}
    for tol in tolerances:
        t = record.time_to(tol)
        out[f"time_to_{tol:g}"] = None if math.isnan(t) else t
        out[f"broadcasts_to_{tol:g}"] = None if math.isnan(t) else int(record.events.until(t).sum())
    return out


def divergence_note(record: RunRecord) -> str:
    """Why and when ``record`` diverged, as its message says it ("" when it did not): the same
    text (and numbers) the command line prints, with the leading "the run " dropped."""
    if not record.diverged:
        return ""
    text = record.message or f"diverged at t = {float(record.times_s[-1]):.4g} s"
    return text[len("the run "):] if text.startswith("the run ") else text


def compare_table(records: Mapping[str, RunRecord],
                  tolerances: Sequence[float] = TOLERANCES) -> str:
    """One row per scheme: time to each tolerance, broadcasts until then, final error.

    Broadcasts are summed over agents and exclude t = 0; "-" means the tolerance was not
    reached (and stayed reached) within the horizon.
    """
    header = ["Scheme"]
    for tol in tolerances:
        header += [f"Time to {tol:g} (s)", f"Broadcasts to {tol:g}"]
    header += ["Broadcasts (total)", "Final error", "Note"]
    rows = []
    for name, rec in records.items():
        f = convergence_facts(rec, tolerances)
        row = [name]
        for tol in tolerances:
            b = f[f"broadcasts_to_{tol:g}"]
            row += [_fmt(f[f"time_to_{tol:g}"]), "-" if b is None else str(b)]
        row += [str(f["broadcasts_total"]), _fmt(f["final_error"], ".3e"), divergence_note(rec)]
        rows.append(row)
    return _markdown(header, rows)


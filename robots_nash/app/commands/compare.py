"""``robots-nash compare``: the scenario under several communication schemes, side by side."""
from __future__ import annotations

import sys
import warnings
from pathlib import Path

from ...model.registry import SCHEMES
from ..config import ScenarioError, Setup
from .common import COMMAND_FILES, EXIT_DIVERGED, EXIT_OK, InputError, claim, load, out_dir, simulate, warn

__all__ = ["cmd_compare", "compare_names", "default_schemes", "missing_params"]

#: How a missing scheme parameter is asked for ("a value" when not listed).
_WANTED = {"period_s": "a period (s)"}


def default_schemes() -> tuple[str, ...]:
    """The schemes ``compare`` runs without ``--schemes``: every registered one but the baselines and
    those registered with ``compare=False`` (fact)."""
    return tuple(e.name for e in SCHEMES if not e.fact("baseline", False) and e.fact("compare", True))


def missing_params(setup: Setup, schemes) -> list[str]:
    """One problem per parameter a scheme of ``schemes`` needs that ``[communication]`` leaves unset."""
    com = setup.scenario.communication
    return [f"communication.{p}: expected {_WANTED.get(p, 'a value')} for {name!r} in --schemes, got nothing"
            for name in schemes for p in SCHEMES[name].fact("params", ()) if getattr(com, p, None) is None]


def compare_names(setup: Setup) -> list[str]:
    """The files ``compare`` writes: ``compare.md``, ``compare.json`` and the figure ``compare`` in each
    of ``output.figure_formats``."""
    from ..outputs import figure_names
    figures = figure_names(["compare"], setup.scenario.output.figure_formats)
    return [m for n in COMMAND_FILES["compare"] for m in (figures if n == "compare.png" else [n])]


def _write_compare(args, setup: Setup, records: dict, out: Path) -> str:
    """Commit ``compare.md``, the ``compare`` figure (``compare.png``, and ``.pdf`` / ``.svg`` as
    ``output.figure_formats`` asks) and ``compare.json``; returns the table. A library's
    warning raised while writing becomes one ``warning:`` line of ours, never a raw one."""
    from .. import plots, tables
    from ..outputs import json_safe, output_batch

    title = setup.scenario.name or Path(setup.source).stem
    table = tables.compare_table(records)
    head = (f"# {title}: communication schemes compared\n\nPlant {setup.scenario.simulation.plant}, "
            f"graph {setup.graph.name}, k = {setup.scenario.rule.k:g}, alpha = "
            f"{setup.scenario.rule.alpha:g}, dt = {setup.scenario.simulation.dt_s:g} s. Error = "
            f"max_i ||x_i - x_i*||; broadcasts summed over agents, t = 0 not counted.\n\n")
    with output_batch(out, command="compare", overwrite=args.overwrite) as batch, \
            warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        batch.write_text("compare.md", head + table)
        o = setup.scenario.output
        batch.save_figures("compare", plots.compare(records, title), o.figure_formats, o.dpi)
        batch.write_summary("compare.json", json_safe(
            {"scenario": setup.scenario.to_dict(), "nash_equilibrium": setup.nash.x,
             "schemes": {n: {**tables.convergence_facts(r), "broadcasts": r.events.counts(),
                             **({} if r.topology is None else {"graph": r.topology.summary(setup.union_window_s)})}
                         for n, r in records.items()}}))
    for w in dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught):
        print(f"warning: {w}", file=sys.stderr)
    return table


def cmd_compare(args) -> int:
    """``compare``: run each scheme of ``--schemes`` on the same scenario; a table, a figure, a JSON file."""
    schemes = list(dict.fromkeys(p.strip() for p in args.schemes.split(",") if p.strip()))
    bad = [p for p in schemes if p not in SCHEMES]
    if bad or not schemes:
        raise InputError(f"--schemes: expected a comma-separated list of {', '.join(SCHEMES.names())}, "
                         f"got {args.schemes!r}")
    setup = load(args)
    missing = missing_params(setup, schemes)
    if missing:
        raise ScenarioError(setup.source, missing)
    out = out_dir(args, setup, "-compare")
    claim(out, compare_names(setup), args.overwrite)
    plants = {name: setup.make_plant() for name in schemes}
    theory = setup.theory().to_dict()
    for name in schemes:
        warn(setup, theory, name, tail="; the comparison goes ahead")

    records = {}
    for name in schemes:
        records[name] = simulate(setup, name, scheme=name, plant=plants[name],
                                 raise_on_divergence=False)
        for text in dict.fromkeys(getattr(plants[name], "warnings", ())):  # MuJoCo's, as `run` says them
            print(f"warning: {setup.source}: scheme {name}: MuJoCo: {text}", file=sys.stderr)
    table = _write_compare(args, setup, records, out)
    print(table, end="")
    print(f"outputs: {out}/{', '.join(compare_names(setup))}")
    diverged = [name for name, rec in records.items() if rec.diverged]
    for name in diverged:  # the table's note is this message (tables.divergence_note)
        print(f"error: {setup.source}: scheme {name}: {records[name].message}", file=sys.stderr)
    return EXIT_DIVERGED if diverged else EXIT_OK

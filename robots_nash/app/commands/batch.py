"""``robots-nash sweep`` and ``bench``: many runs, one table, one JSON file, one figure."""
from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from ..interrupts import Interrupted
from .common import BENCH_SIZES, COMMAND_FILES, EXIT_OK, InputError, claim, out_path

__all__ = ["MAX_LINE", "SweepProgress", "cmd_bench", "cmd_sweep", "figure_options", "int_list", "point_text",
           "progress_line", "sweep_names"]

#: Longest progress line ``sweep`` prints on stderr (characters); a longer point is cut with ``...``.
MAX_LINE = 160


def int_list(flag: str, text: str | None, bounds: tuple[int, int | None] = (0, None)) -> list[int] | None:
    """Comma-separated integers in ``bounds`` (``[low, high]``, ``high`` None: no upper bound)."""
    if text is None:
        return None
    low, high = bounds
    want = f"integers >= {low}" if high is None else f"integers in {low}..{high}"
    try:
        vals = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{flag}: expected comma-separated {want}, got {text!r}") from None
    if not vals or min(vals) < low or (high is not None and max(vals) > high):
        raise InputError(f"{flag}: expected comma-separated {want}, got {text!r}")
    return vals


def point_text(overrides: Sequence[str], n_sets: int, reference: str = "periodic") -> str:
    """What a progress line calls a run: its own overrides (not the sweep's ``--set`` ones), a
    reference run as ``periodic reference: communication.period_s=0.1``."""
    own = list(overrides[n_sets:])
    if own and own[0] == f"communication.scheme=\"{reference}\"":
        return f"{reference} reference: " + " ".join(own[1:])
    return " ".join(own) or "the scenario as it is"


def progress_line(done: int, total: int, text: str, elapsed_s: float, width: int = MAX_LINE) -> str:
    """``"sweep: 3/9 done after 7.3 s: communication.rho=3 communication.eta0=10"``, the run's text cut
    (ending in ``...``) so that the line has at most ``width`` characters."""
    head = f"sweep: {done}/{total} done after {elapsed_s:.1f} s: "
    room = max(3, width - len(head))
    return head + (text if len(text) <= room else text[:room - 3] + "...")


class SweepProgress:
    """The ``progress`` of :func:`~robots_nash.app.sweep.run_sweep` that ``sweep`` uses: one line on
    ``stream`` (stderr) when the runs begin and one as each run finishes, on a terminal and in a
    pipe alike (flushed, plain text, at most :data:`MAX_LINE` characters)."""

    def __init__(self, n_sets: int, engine: str, reference: str, stream=None):
        self.n_sets, self.engine, self.reference, self.stream = n_sets, engine, reference, stream

    def __call__(self, done: int, total: int, overrides: list[str] | None, elapsed_s: float) -> None:
        if overrides is None:
            line = f"sweep: {total} runs on the {self.engine} engine; a line as each one finishes"
        else:
            line = progress_line(done, total, point_text(overrides, self.n_sets, self.reference), elapsed_s)
        print(line[:MAX_LINE], file=self.stream or sys.stderr, flush=True)


def figure_options(scenario: str, sets: Sequence[str]) -> tuple[list[str], int]:
    """``output.figure_formats`` and ``output.dpi`` of the sweep's scenario with ``--set``; PNG at the
    default dpi if it does not load (the sweep's own check then reports it, naming the point)."""
    from ..config import ScenarioError, load_scenario
    from ..outputs import DEFAULT_DPI

    try:
        o = load_scenario(scenario, list(sets)).output
    except ScenarioError:
        return ["png"], DEFAULT_DPI
    return list(o.figure_formats), o.dpi


def sweep_names(formats: Sequence[str]) -> list[str]:
    """The files ``sweep`` writes: ``sweep.md``, ``sweep.json`` and ``pareto`` in each of ``formats``."""
    from ..outputs import figure_names
    figures = figure_names(["pareto"], formats)
    return [m for n in COMMAND_FILES["sweep"] for m in (figures if n == "pareto.png" else [n])]


def cmd_sweep(args) -> int:
    """Every point and ``--periodic`` value is checked before the first one runs. SIGINT, SIGTERM
    and SIGHUP stop a running sweep at once (exit 128 + signum: 130, 143, 129): its points are
    cancelled and the processes it started on this machine ended; nothing is written."""
    from .. import sweep
    from ..outputs import json_safe, output_batch
    seeds = int_list("--seeds", args.seeds)
    try:
        periods = [float(v) for v in args.periodic.split(",") if v.strip()] if args.periodic else []
    except ValueError:
        raise InputError(f"--periodic: expected comma-separated periods in seconds, got {args.periodic!r}") from None
    out = out_path(args.out, Path("runs") / (Path(args.scenario).stem + "-sweep"))  # before any run
    formats, dpi = figure_options(args.scenario, args.set)
    names = sweep_names(formats)
    claim(out, names, args.overwrite)
    progress = SweepProgress(len(args.set), args.engine, sweep.reference_scheme())
    try:
        with sweep.interruptible(Interrupted):
            res = sweep.run_sweep(args.scenario, args.grid, sets=args.set, seeds=seeds, engine=args.engine,
                                  address=args.address, workers=args.workers, periodic_reference=periods,
                                  progress=progress)
    except sweep.SweepError as exc:
        raise InputError(str(exc)) from None
    table = sweep.to_markdown(res)
    with output_batch(out, command="sweep", overwrite=args.overwrite) as batch:
        batch.write_text("sweep.md", f"# Sweep of {args.scenario}\n\nGrids: {', '.join(args.grid)}; "
                                     f"fixed: {', '.join(args.set) or 'none'}; engine {args.engine}.\n\n"
                         + table)
        batch.write_summary("sweep.json", json_safe(res))
        batch.save_figures("pareto", sweep.plot(res), formats, dpi)
    print(table, end="")
    print(f"outputs: {out}/{', '.join(names)}")
    return EXIT_OK


def cmd_bench(args) -> int:
    """``bench``: the loop against raw ``mj_step``, and the video export."""
    from .. import bench
    sizes = int_list("--sizes", args.sizes, BENCH_SIZES) or ([5, 20] if args.quick else [5, 20, 100, 500])
    out = out_path(args.out, Path("runs") / "bench")
    claim(out, COMMAND_FILES["bench"], args.overwrite)
    prox = int_list("--proximity", args.proximity, BENCH_SIZES) if args.proximity else []
    res = bench.run_bench(sizes=tuple(sizes), quick=args.quick, render=not args.no_render, proximity=tuple(prox))
    from ..outputs import output_batch
    with output_batch(out, command="bench", overwrite=args.overwrite) as batch:
        batch.write_text("bench.md", bench.to_markdown(res) + "\n")
        batch.write_summary("bench.json", res)  # strict JSON: a rate that could not be measured is null
    print(bench.to_markdown(res))
    print(f"outputs: {out}/bench.md, bench.json")
    return EXIT_OK

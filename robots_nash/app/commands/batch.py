"""``robots-nash sweep`` and ``bench``: many runs, one table, one JSON file, one figure."""
from __future__ import annotations

from pathlib import Path

from ..interrupts import Interrupted
from .common import BENCH_SIZES, COMMAND_FILES, EXIT_OK, InputError, claim, out_path

__all__ = ["cmd_bench", "cmd_sweep", "int_list"]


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
    claim(out, COMMAND_FILES["sweep"], args.overwrite)
    try:
        with sweep.interruptible(Interrupted):
            res = sweep.run_sweep(args.scenario, args.grid, sets=args.set, seeds=seeds, engine=args.engine,
                                  address=args.address, workers=args.workers, periodic_reference=periods)
    except sweep.SweepError as exc:
        raise InputError(str(exc)) from None
    table = sweep.to_markdown(res)
    with output_batch(out, command="sweep", overwrite=args.overwrite) as batch:
        batch.write_text("sweep.md", f"# Sweep of {args.scenario}\n\nGrids: {', '.join(args.grid)}; "
                                     f"fixed: {', '.join(args.set) or 'none'}; engine {args.engine}.\n\n"
                         + table)
        batch.write_summary("sweep.json", json_safe(res))
        batch.save_figure("pareto.png", sweep.plot(res))
    print(table, end="")
    print(f"outputs: {out}/sweep.md, sweep.json, pareto.png")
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

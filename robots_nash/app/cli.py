"""The ``robots-nash`` command line (also ``python -m robots_nash``).

Sub-commands::

    robots-nash run SCENARIO [--out DIR] [--set KEY=VALUE ...] [--no-video] [--require-video]
    robots-nash check SCENARIO [--set KEY=VALUE ...]
    robots-nash compare SCENARIO --schemes continuous,periodic,event[,static] [--out DIR] [--set ...]
    robots-nash show SCENARIO [--set KEY=VALUE ...]
    robots-nash watch SCENARIO [--set ...] [--speed X] [--for SECONDS] [--kick-at T] [--trace FILE]
    robots-nash sweep SCENARIO --grid FIELD=V1,V2,... [--grid ...] [--set ...] [--seeds 0,1]
                      [--engine local|dask|ray] [--address ADDR] [--workers N] [--periodic 0.1] [--out DIR]
    robots-nash bench [--quick] [--sizes 5,20,100,500] [--no-render] [--out DIR]

Exit codes: 0 success; 2 invalid input (one message on stderr, nothing written);
3 the run diverged (outputs up to the divergence written, ``diverged: true``);
4 ``--require-video`` and the video could not be written after the run (other outputs kept);
1 any other error of this package; 130 / 143 interrupted by SIGINT (Ctrl-C) / SIGTERM.

Warnings (stderr, the command still runs): ``run``, ``compare`` and ``check`` print
``warning: FILE: ...`` when the game is not strongly monotone (Assumption 2, ``w <= 0``) or
the theorem of the chosen scheme fails (continuous: Theorem 1 / Corollary 1 on a digraph;
periodic: Theorem 2 including ``Delta < tau``; event: Theorem 4; static: none), listing
every failing condition with both sides. The conditions are sufficient, not necessary.

Interrupts: the first SIGINT / SIGTERM / SIGHUP stops the command (further ones are ignored
while it cleans up; exit code 128 + the signal: 130 / 143 / 129). Outputs are written all at
once at the end (:mod:`robots_nash.app.rundir`): a ``run`` is one transaction, its video
included (rendered into a staging directory inside DIR, moved into place with the data files
in one step, rolled back on failure), so an interrupted or failed run -- during the
simulation, the figures or the video encoding -- leaves its output directory as it was.

Ownership: the program replaces or removes only files it wrote (DIR's manifest,
``.robots_nash-manifest.json``, lists them with their SHA-256). A rerun removes its own earlier
files that it does not write again (an earlier ``video.mp4`` beside a ``--no-video`` rerun);
a file the user put in the way of a name to write is refused up front (exit 2, naming it)
unless ``--overwrite``.

Up front (exit 2, before anything is simulated): the scenario, the ``--out`` directory
(it must take files: a probe file is created and removed there, see
:func:`robots_nash.app.rundir.probe_directory`; names in the way, see above), and the video's
scene (the camera must see it; a game with more than 2-D strategies has no video: with
``--require-video`` that is an error, otherwise a warning and the run goes ahead without one).
A write that still fails (a full disk, an encoder that dies) is one ``error:`` line and exit 1,
the directory as it was. stdout and stderr carry messages, never data: the outputs are
committed before the summary is printed, and a closed stdout (``| head -1``) is not an error.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import DivergenceError, RobotsNashError
from .config import PAPER_CONSTANTS, ScenarioError, Setup, build_setup, load_scenario
from .config.loading import tag_overrides

__all__ = ["BENCH_SIZES", "EPILOG", "EXIT_DIVERGED", "EXIT_ERROR", "EXIT_INVALID", "EXIT_OK", "EXIT_VIDEO",
           "InputError", "Interrupted", "LONG_RUN_STEPS", "SCHEMES", "STOP_SIGNALS", "build_parser", "cmd_bench",
           "COMMAND_FILES", "cmd_check",
           "cmd_compare", "cmd_run", "cmd_show", "cmd_sweep", "cmd_watch", "main"]

EXIT_OK, EXIT_ERROR, EXIT_INVALID, EXIT_DIVERGED, EXIT_VIDEO = 0, 1, 2, 3, 4
#: After SIGINT / SIGTERM the exit code is 128 + the signal number: 130 / 143.
SCHEMES = ("continuous", "periodic", "event", "static")
#: Runs with at least this many steps (or on MuJoCo) show a progress bar on a terminal.
LONG_RUN_STEPS = 2000


class InputError(RobotsNashError):
    """Invalid command-line input that is not part of a scenario file (exit code 2)."""


#: Robot counts ``bench --sizes`` accepts (its graphs include a ring: n >= 3).
BENCH_SIZES = (3, 2000)


# ---- helpers -------------------------------------------------------------------------------
def _out_path(out: str | None, default: Path) -> Path:
    """``--out`` (``default`` when not given): an empty or blank DIR is refused, not defaulted;
    the directory must take files (:func:`~robots_nash.app.outputs.probe_directory`)."""
    if out is not None and not out.strip():
        raise InputError(f"--out: expected a directory name, got {out!r} (leave --out out for the "
                         f"default {default}/)")
    path = default if out is None else Path(out)
    if path.exists() and not path.is_dir():
        raise InputError(f"--out {path}: expected a directory, got an existing file")
    from .outputs import probe_directory
    try:
        probe_directory(path)
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename and Path(exc.filename) != path else ""
        raise InputError(f"--out {path}: expected a directory where files can be written, got: "
                         f"{exc.strerror or exc}{where}") from None
    return path


def _load(args) -> Setup:
    """:func:`~robots_nash.app.config.load_setup` of ``args.scenario`` with ``args.set``; the
    problems found while building the core objects (graph, game, NE) are tagged ``(from --set)``
    like the schema's and cross-field ones when they involve an overridden field."""
    scenario = load_scenario(args.scenario, args.set)
    try:
        return build_setup(scenario, str(args.scenario))
    except ScenarioError as exc:
        raise ScenarioError(exc.source, tag_overrides(exc.problems, args.set)) from None


def _out_dir(args, setup: Setup, suffix: str = "") -> Path:
    return _out_path(args.out, Path("runs") / (Path(setup.source).stem + suffix))


#: The files each command writes besides ``run`` (checked against the user's files up front).
COMMAND_FILES = {"compare": ("compare.md", "compare.png", "compare.json"),
                 "sweep": ("sweep.md", "sweep.json", "pareto.png"),
                 "bench": ("bench.md", "bench.json")}


def _claim(out: Path, names, overwrite: bool) -> None:
    """Refuse, before any work, names in ``out`` that hold files the program did not write
    (:func:`~robots_nash.app.rundir.check_targets`; exit 2 unless ``--overwrite``)."""
    from .rundir import check_targets
    check_targets(out, names, overwrite=overwrite)


def _on_terminal() -> bool:
    """Progress bars only when both stdout and stderr are terminals (never in logs or pipes)."""
    return sys.stdout.isatty() and sys.stderr.isatty()


def _progress(setup: Setup, label: str):
    """A ``(callback, context manager)`` pair: a rich bar on a terminal for long runs.

    Without a terminal a long run prints one line, ``"<label>: <steps> steps ..."``.
    """
    sim = setup.scenario.simulation
    steps = round(sim.duration_s / sim.dt_s)
    if steps < LONG_RUN_STEPS and sim.plant != "mujoco":
        return None, contextlib.nullcontext()
    if not _on_terminal():  # a log: one line instead of a bar
        print(f"{label}: {steps} steps of dt = {sim.dt_s:g} s on the {sim.plant} plant ...",
              file=sys.stderr, flush=True)
        return None, contextlib.nullcontext()
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    bar = Progress(TextColumn(label), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                   TimeRemainingColumn(), console=Console(stderr=True), transient=True)
    task = bar.add_task(label, total=steps)
    return (lambda s, n: bar.update(task, completed=s)), bar


def _video_progress():
    """``(callback(frame, n_frames), context manager)``: a rich bar with frames done / total, frames
    per second and the time left, on a terminal only (else ``(None, nullcontext)``)."""
    if not _on_terminal():
        return None, contextlib.nullcontext()
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    bar = Progress(TextColumn("video"), BarColumn(), MofNCompleteColumn(), TextColumn("frames"),
                   TextColumn("{task.fields[fps]} fps"), TimeRemainingColumn(), console=Console(stderr=True),
                   transient=True)
    task = bar.add_task("video", total=None, fps="-")
    start = time.perf_counter()

    def update(k: int, n: int) -> None:
        rate = k / max(time.perf_counter() - start, 1e-9)
        bar.update(task, completed=k, total=n, fps=f"{rate:.1f}")

    return update, bar


def _simulate(setup: Setup, label: str, **kwargs):
    callback, bar = _progress(setup, label)
    with bar:
        return setup.run(progress=callback, **kwargs)


def _divergence_hint(setup: Setup, theory: dict) -> str:
    com = setup.scenario.communication
    if com.scheme == "periodic":
        th2 = next(t for t in theory["theorems"] if t["theorem"] == "Theorem 2")
        tau = th2["tau"]["tau_s"]
        bound = "undefined for these k, alpha (xi^2 <= 0)" if tau is None else f"{tau:.4g} s"
        return (f"the period Delta = communication.period_s = {com.period_s:g} s is likely above "
                f"the stability limit (Theorem 2's sufficient bound tau, eq. tau, is {bound}); "
                f"try a smaller communication.period_s")
    return ("the gains k, alpha or the step dt_s may be outside the stable range; see "
            "`robots-nash check` for the theorems' conditions")


def _warn(setup: Setup, theory, scheme: str | None = None, tail: str = "") -> None:
    """Print :meth:`Setup.theory_warnings` on stderr, one ``warning: FILE: ...`` line each."""
    for text in setup.theory_warnings(theory, scheme):
        print(f"warning: {setup.source}: {text}{tail}", file=sys.stderr)


def _fmt_vec(a: np.ndarray) -> str:
    """``[v, ...]`` for a vector, ``[(x, y), ...]`` for (N, n > 1); float noise shown as 0."""
    a = np.asarray(a, dtype=float)
    a = np.where(np.abs(a) < 1e-12 * max(1.0, float(np.abs(a).max(initial=0.0))), 0.0, a)
    if a.ndim == 2 and a.shape[1] > 1:
        return "[" + ", ".join("(" + ", ".join(f"{v:.6g}" for v in row) + ")" for row in a) + "]"
    return "[" + ", ".join(f"{v:.6g}" for v in a.ravel()) + "]"


def _print_ne(setup: Setup) -> None:
    ne = setup.nash
    print("Nash equilibrium (solve_nash, forward-backward splitting):")
    for i in range(setup.game.n_agents):
        kink = "  (on its kink c_i)" if ne.on_kink[i] else ""
        print(f"  agent {i + 1}: x* = {_fmt_vec(ne.x[i])}, residual dist(0, dJ_i) = "
              f"{ne.residual[i]:.2e}{kink}")
    print(f"  certificate: max residual = {ne.max_residual:.2e} after {ne.iterations} iterations")


# ---- video -------------------------------------------------------------------------------
def _video_module():
    """``(write_video, VideoUnavailable, None)`` or ``(None, None, reason)``."""
    try:
        from ..render import video
    except ImportError as exc:
        return None, None, f"robots_nash.render.video could not be imported ({exc})"
    unavailable = getattr(video, "VideoUnavailable", RuntimeError)
    return video.write_video, unavailable, None


def _video_plan(args, setup: Setup) -> tuple[bool, str, object]:
    """``(want_video, reason skipped, scene)``, decided before the run.

    A game with more than 2-D strategies has no robot scene: an error with
    ``--require-video``, otherwise a warning now. The frame, the layout and the size of the video's
    plan are checked now (:meth:`Setup.video_settings`: a plan beyond the budget is an error naming
    ``output.speed`` / ``output.fps``; a frame too small for the layout draws one that fits, with a
    warning), and the scene the video will draw is built now (:meth:`Setup.video_scene`), so a
    scene the camera cannot show is an error before the run. Without a video nothing of
    ``[output]`` is checked beyond its types.
    """
    want = not args.no_video and (setup.scenario.output.video or args.require_video)
    if not want:
        return False, ("--no-video" if args.no_video else "output.video = false"), None
    dim = setup.game.dim
    if dim > 2:
        why = (f"a video needs 1- or 2-dimensional strategies (the robot scene is a rail or a plane), "
               f"the game has {dim}-dimensional ones")
        if args.require_video:
            raise ScenarioError(setup.source, [f"output.video: expected a game with 1- or 2-dimensional "
                                               f"strategies for --require-video, got {dim}-dimensional "
                                               f"strategies (drop --require-video, or use --no-video)"])
        print(f"warning: {setup.source}: video skipped: {why}; the run goes ahead without one "
              f"(set output.video = false or pass --no-video to silence this)", file=sys.stderr)
        return False, why, None
    layout, note = setup.video_settings()  # frame, layout and the plan's size: refused now, not after the run
    if note is not None:
        print(f"warning: {setup.source}: {note}", file=sys.stderr)
    setup.scenario.output.layout = layout  # what the video draws (and summary.json records)
    return True, "", setup.video_scene()


def _write_video(write_video, unavailable, setup: Setup, record, batch, scene) -> tuple[list[Path], str]:
    """Render ``video.mp4`` (and ``video.gif`` when ``output.gif``), ``final.png`` and ``poster.png``
    into ``batch``; ``(final paths, reason skipped)``.

    One call of :func:`robots_nash.render.video.write_video` renders the run once (the scenario's
    layout and caption) into the batch's staging directory, returning the last frame and the
    poster, which go into the batch as PNGs; all of it is moved into place when the batch commits.
    It raises ``VideoUnavailable`` (no GL context, ffmpeg failure) with the reason. On a terminal a
    progress bar shows the frames.
    """
    from .outputs import STILL_FILES, png_bytes, video_caption

    o = setup.scenario.output
    mp4 = batch.reserve("video.mp4")
    gif = batch.reserve("video.gif") if o.gif else None
    extra = {} if scene is None else {"scene": scene}
    callback, bar = _video_progress()
    try:
        with bar:
            result = write_video(record, mp4, graph=setup.graph, plant_options=setup.scenario.plant, fps=o.fps,
                                 speed=o.speed, width=o.width, height=o.height, camera=o.camera, layout=o.layout,
                                 caption=video_caption(setup), stills=True, gif_path=gif, progress=callback,
                                 **setup.scene_extras(), **extra)
    except unavailable as exc:
        for name in ("video.mp4", "video.gif"):
            batch.drop(name)
        return [], str(exc)
    for name, key in zip(STILL_FILES, ("final_frame", "poster_frame")):
        image = result.get(key) if hasattr(result, "get") else None
        if image is not None:
            batch.write_bytes(name, png_bytes(image))
    return [batch.directory / name for name in ("video.mp4", "video.gif", *STILL_FILES) if name in batch.names], ""


# ---- commands ------------------------------------------------------------------------------
def _run_names(setup: Setup, want_video: bool) -> list[str]:
    """Every name ``run`` may write for ``setup`` (checked against the user's files up front)."""
    from .outputs import OPTIONAL_FILES, RUN_FILES, STILL_FILES

    names = [*RUN_FILES, *(OPTIONAL_FILES if setup.topology is not None else ())]
    if want_video:
        names += ["video.mp4", *(["video.gif"] if setup.scenario.output.gif else []), *STILL_FILES]
    return names


def cmd_run(args) -> int:
    if args.no_video and args.require_video:
        raise InputError("--no-video and --require-video: expected at most one of them, got both")
    setup = _load(args)
    out = _out_dir(args, setup)
    want_video, skip_reason, scene = _video_plan(args, setup)
    write_video = unavailable = None
    if want_video:
        write_video, unavailable, skip_reason = _video_module()
        if write_video is None and args.require_video:
            raise InputError(f"--require-video: expected a working video writer, got: {skip_reason}")
    _claim(out, _run_names(setup, want_video), args.overwrite)
    plant = setup.make_plant()  # MuJoCo model errors surface here, before anything is written
    theory = setup.theory().to_dict()
    paper = setup.theory(PAPER_CONSTANTS).to_dict() if setup.is_paper_game else None
    _warn(setup, theory, tail="; the run goes ahead")

    t0 = time.perf_counter()
    try:
        record = _simulate(setup, "simulating", plant=plant)
    except DivergenceError as exc:
        record = exc.record
    wall = time.perf_counter() - t0

    from .outputs import output_batch, run_summary, write_run_files
    engine = list(dict.fromkeys(getattr(plant, "warnings", ())))  # MuJoCo's warnings (no MUJOCO_LOG.TXT)
    for text in engine:
        print(f"warning: {setup.source}: MuJoCo: {text}", file=sys.stderr)
    summary = run_summary(setup, record, theory=theory, wall_time_s=wall,
                          theory_paper_constants=paper, plant_warnings=engine)
    for text in summary.get("warnings", []):
        print(f"warning: {setup.source}: {text}", file=sys.stderr)
    videos: list[Path] = []
    # one transaction: the data files, the video and its stills are committed together, or nothing is;
    # the summary is printed only once they are (stdout is not the data: a closed pipe loses nothing)
    with output_batch(out, command="run", overwrite=args.overwrite) as batch:
        write_run_files(batch, setup, record, summary)
        if write_video is not None and record.diverged:
            skip_reason = "the run diverged"
        elif write_video is not None:
            videos, skip_reason = _write_video(write_video, unavailable, setup, record, batch, scene)
    _print_run(setup, summary, out)
    _print_videos(videos, skip_reason, batch.removed)
    if record.diverged:
        said = f" (MuJoCo: {engine[0]})" if engine else ""
        print(f"error: {setup.source}: {record.message}{said}; {_divergence_hint(setup, theory)}",
              file=sys.stderr)
        return EXIT_DIVERGED
    if args.require_video and skip_reason:
        print(f"error: --require-video: the video could not be written: {skip_reason}",
              file=sys.stderr)
        return EXIT_VIDEO
    if want_video and skip_reason:  # the run is fine, but say on stderr why there is no video
        print(f"warning: video skipped: {skip_reason}; every other output is written",
              file=sys.stderr)
    return EXIT_OK


def _print_run(setup: Setup, summary: dict, out: Path) -> None:
    s = setup.scenario
    print(f"{s.name or Path(setup.source).stem}: {setup.game.name} game, N = {setup.game.n_agents}, "
          f"graph {setup.graph_label}, scheme {s.communication.scheme}, plant {s.simulation.plant}")
    print(f"  NE x* = {_fmt_vec(setup.nash.x)} (certificate {setup.nash.max_residual:.1e})")
    err = summary["final_error"]
    print(f"  final error max_i ||x_i - x_i*|| = {'-' if err is None else format(err, '.3e')} "
          f"at t = {summary['final_time_s']:g} s")
    for tol in ("1e-2", "1e-3"):
        t = summary[f"time_to_{tol}"]
        print(f"  time to {tol}: " + ("not reached" if t is None else f"{t:g} s"))
    print(f"  broadcasts per agent (after t = 0): {summary['broadcasts']}")
    g = summary.get("graph")
    if g is not None:
        lam = "-" if g["min_lambda2"] is None else format(g["min_lambda2"], ".4g")
        print(f"  graph {g['kind']}: {g['graph_changes']} changes, disconnected {g['disconnected_s']:g} s "
              f"(up to {g['max_components']} components), min lambda2 {lam}, handshake broadcasts "
              f"{g['handshake_broadcasts']}")
    if setup.theory_note:
        print(f"  note: {setup.theory_note}")
    print(f"  outputs: {out}/", flush=True)


def _print_videos(videos: list[Path], skipped: str, removed: Sequence[str] = ()) -> None:
    """The video lines of ``run``'s summary, once the outputs are committed."""
    for video in videos:
        print(f"  {'still' if video.suffix == '.png' else 'video'}: {video}")
    if skipped:
        print(f"  video skipped: {skipped}")
    if removed:
        print(f"  removed the earlier run's {', '.join(removed)} (written by robots_nash, not part of this run)")


def cmd_check(args) -> int:
    setup = _load(args)
    s = setup.scenario
    if s.simulation.plant == "mujoco":
        setup.make_plant()  # the MuJoCo scene must compile, as `run` would need it
    relevant = setup.theorem_for() or ("none (static baseline, no theorem)"
                                       if s.communication.scheme == "static" else "none")
    if setup.graph.directed:
        relevant = f"{relevant}; Corollary 1 covers continuous communication only"
    print(f"{s.name or Path(setup.source).stem}: {setup.game.name} game, N = {setup.game.n_agents}, "
          f"n = {setup.game.dim}; scheme {s.communication.scheme} (theorem: {relevant}); "
          f"period_s = {s.communication.period_s}")
    print("== theory with estimated constants ==")
    if setup.theory_note:
        print(f"note: {setup.theory_note}")
    report = setup.theory()
    print(report.to_text())
    _warn(setup, report)
    if setup.is_paper_game:
        print("== theory with the paper's stated constants (w = 0.601, theta = 1.001) ==")
        print(setup.theory(PAPER_CONSTANTS).to_text())
    _print_ne(setup)
    return EXIT_OK


def _write_compare(args, setup: Setup, records: dict, out: Path) -> str:
    """Commit ``compare.md``, ``compare.png`` and ``compare.json``; returns the table. A library's
    warning raised while writing becomes one ``warning:`` line of ours, never a raw one."""
    from . import plots, tables
    from .outputs import json_safe, output_batch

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
        batch.save_figure("compare.png", plots.compare(records, title))
        batch.write_summary("compare.json", json_safe(
            {"scenario": setup.scenario.to_dict(), "nash_equilibrium": setup.nash.x,
             "schemes": {n: {**tables.convergence_facts(r), "broadcasts": r.events.counts(),
                             **({} if r.topology is None else {"graph": r.topology.summary(setup.union_window_s)})}
                         for n, r in records.items()}}))
    for w in dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught):
        print(f"warning: {w}", file=sys.stderr)
    return table


def cmd_compare(args) -> int:
    schemes = list(dict.fromkeys(p.strip() for p in args.schemes.split(",") if p.strip()))
    bad = [p for p in schemes if p not in SCHEMES]
    if bad or not schemes:
        raise InputError(f"--schemes: expected a comma-separated list of {', '.join(SCHEMES)}, "
                         f"got {args.schemes!r}")
    setup = _load(args)
    if "periodic" in schemes and setup.scenario.communication.period_s is None:
        raise ScenarioError(setup.source, ["communication.period_s: expected a period (s) for "
                                           "'periodic' in --schemes, got nothing"])
    out = _out_dir(args, setup, "-compare")
    _claim(out, COMMAND_FILES["compare"], args.overwrite)
    plants = {name: setup.make_plant() for name in schemes}
    theory = setup.theory().to_dict()
    for name in schemes:
        _warn(setup, theory, name, tail="; the comparison goes ahead")

    records = {}
    for name in schemes:
        records[name] = _simulate(setup, name, scheme=name, plant=plants[name],
                                  raise_on_divergence=False)
        for text in dict.fromkeys(getattr(plants[name], "warnings", ())):  # MuJoCo's, as `run` says them
            print(f"warning: {setup.source}: scheme {name}: MuJoCo: {text}", file=sys.stderr)
    table = _write_compare(args, setup, records, out)
    print(table, end="")
    print(f"outputs: {out}/compare.md, compare.png, compare.json")
    diverged = [name for name, rec in records.items() if rec.diverged]
    for name in diverged:  # the table's note is this message (tables.divergence_note)
        print(f"error: {setup.source}: scheme {name}: {records[name].message}", file=sys.stderr)
    return EXIT_DIVERGED if diverged else EXIT_OK


def _int_list(flag: str, text: str | None, bounds: tuple[int, int | None] = (0, None)) -> list[int] | None:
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
    from . import sweep
    from .outputs import json_safe, output_batch
    seeds = _int_list("--seeds", args.seeds)
    try:
        periods = [float(v) for v in args.periodic.split(",") if v.strip()] if args.periodic else []
    except ValueError:
        raise InputError(f"--periodic: expected comma-separated periods in seconds, got {args.periodic!r}") from None
    out = _out_path(args.out, Path("runs") / (Path(args.scenario).stem + "-sweep"))  # before any run
    _claim(out, COMMAND_FILES["sweep"], args.overwrite)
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
    from . import bench
    sizes = _int_list("--sizes", args.sizes, BENCH_SIZES) or ([5, 20] if args.quick else [5, 20, 100, 500])
    out = _out_path(args.out, Path("runs") / "bench")
    _claim(out, COMMAND_FILES["bench"], args.overwrite)
    prox = _int_list("--proximity", args.proximity, BENCH_SIZES) if args.proximity else []
    res = bench.run_bench(sizes=tuple(sizes), quick=args.quick, render=not args.no_render, proximity=tuple(prox))
    from .outputs import output_batch
    with output_batch(out, command="bench", overwrite=args.overwrite) as batch:
        batch.write_text("bench.md", bench.to_markdown(res) + "\n")
        batch.write_summary("bench.json", res)  # strict JSON: a rate that could not be measured is null
    print(bench.to_markdown(res))
    print(f"outputs: {out}/bench.md, bench.json")
    return EXIT_OK


def cmd_watch(args) -> int:
    """``watch``: the scenario live in MuJoCo's passive viewer (:mod:`robots_nash.app.watch`)."""
    from . import watch
    setup = _load(args)
    speed, lo_hi = args.speed, watch.SPEED_RANGE
    if not (np.isfinite(speed) and lo_hi[0] <= speed <= lo_hi[1]):
        raise InputError(f"--speed: expected a number in {lo_hi[0]:g}..{lo_hi[1]:g}, got {speed:g}")
    if args.for_s is not None and not (np.isfinite(args.for_s) and args.for_s > 0):
        raise InputError(f"--for: expected seconds > 0, got {args.for_s:g}")
    if any(not (np.isfinite(t) and t >= 0) for t in args.kick_at):
        raise InputError(f"--kick-at: expected simulated times >= 0 (s), got {args.kick_at}")
    N = setup.game.n_agents
    if args.kick_agent is not None and not 0 <= args.kick_agent < N:
        raise InputError(f"--kick-agent: expected a robot index in 0..{N - 1}, got {args.kick_agent}")
    if args.kick_size is not None and not (np.isfinite(args.kick_size) and args.kick_size > 0):
        raise InputError(f"--kick-size: expected a distance > 0 (strategy units), got {args.kick_size:g}")
    problem = None if args.trace is None else watch.trace_problem(args.trace)
    if problem is not None:  # before the viewer opens: a trace that cannot be written is known now
        raise InputError(f"--trace {args.trace}: {problem}")
    options = watch.WatchOptions(speed=speed, for_s=args.for_s, kick_at=tuple(args.kick_at),
                                 kick_agent=args.kick_agent, kick_size=args.kick_size,
                                 trace=None if args.trace is None else Path(args.trace), ui=args.ui)
    try:
        return watch.run_watch(setup, options)
    except watch.NoDisplay as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INVALID


def cmd_show(args) -> int:
    setup = _load(args)
    print(setup.scenario.to_toml(), end="")
    return EXIT_OK


# ---- entry point ---------------------------------------------------------------------------
EPILOG = """\
exit codes:
  0    success (warnings about failing theorem conditions do not change it)
  1    any other error of robots_nash
  2    invalid input: scenario file, --set override or option (nothing written)
  3    the run diverged (outputs up to the divergence written, "diverged": true)
  4    --require-video and the video could not be written (other outputs kept)
  130  interrupted by SIGINT (Ctrl-C); 143 by SIGTERM; 129 by SIGHUP; the output directory as it was
  a closed stdout (e.g. `| head -1`) is not an error: the exit code is the command's own

files: robots_nash replaces or removes only files it wrote (listed in DIR/.robots_nash-manifest.json);
a file of yours in the way of an output is refused (exit 2) unless --overwrite.

scenario files: TOML with [simulation] [rule] [communication] [graph] [game] and optional
[plant] [output] [faults]; `robots-nash show FILE` prints every field resolved. Long runs:
[simulation] record_every = K records positions / velocities every K-th step (memory and
trajectory.npz size 16 N n bytes per record, at most 1 GiB) and estimate_frames bounds the
estimate snapshots.
"""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="robots-nash", description=(
        "Distributed NE seeking with discrete-time communication (Cai, Xiao, Wei, Fang)."),
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)

    def common(q, out: bool = True):
        q.add_argument("scenario", help="scenario TOML file")
        q.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scenario value, e.g. --set simulation.duration_s=5 (repeatable)")
        if out:
            q.add_argument("--out", metavar="DIR", help="output directory")
            q.add_argument("--overwrite", action="store_true", help="replace files in DIR that robots_nash did "
                           "not write (by default such a name in the way is refused before anything runs)")

    q = sub.add_parser("run", help="simulate a scenario and write its outputs",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Simulate SCENARIO and write summary.json, trajectory.npz, "
                                   "events.csv, table.md, the figures and (unless --no-video or "
                                   "output.video = false) video.mp4 into DIR (default "
                                   "runs/<scenario stem>).",
                       epilog="long runs: --set simulation.record_every=100 keeps positions and "
                              "velocities\nof every 100th step only (and the last).\n\n" + EPILOG)
    common(q)
    q.add_argument("--no-video", action="store_true", help="do not render a video")
    q.add_argument("--require-video", action="store_true", help="fail if the video cannot be made")
    q.set_defaults(func=cmd_run)
    q = sub.add_parser("check", help="theorem conditions and the NE; runs no simulation")
    common(q, out=False)
    q.set_defaults(func=cmd_check)
    q = sub.add_parser("compare", help="the scenario under several communication schemes")
    common(q)
    q.add_argument("--schemes", default="continuous,periodic,event",
                   help="comma-separated subset of continuous,periodic,event,static")
    q.set_defaults(func=cmd_compare)
    q = sub.add_parser("sweep", help="run a grid of scenario variants on a parallel engine")
    common(q)
    q.add_argument("--grid", action="append", default=[], required=True, metavar="FIELD=V1,V2,...",
                   help="a dotted field and its values (repeatable; the product is swept)")
    q.add_argument("--seeds", metavar="S1,S2", help="run every point once per simulation.seed")
    q.add_argument("--engine", default="local", choices=["local", "dask", "ray"],
                   help="local processes (default), a Dask cluster, or Ray")
    q.add_argument("--address", help="cluster address for dask/ray (default 'local': a private local cluster, "
                   "shut down afterwards)")
    q.add_argument("--workers", type=int, help="worker processes (local engine; local Dask cluster / local Ray "
                   "CPUs, default 2)")
    q.add_argument("--periodic", default="0.1", metavar="D1,D2",
                   help="periods (s) of the periodic reference runs (default 0.1; '' for none)")
    q.set_defaults(func=cmd_sweep)
    q = sub.add_parser("bench", help="benchmark the loop against raw mj_step, and video export")
    q.add_argument("--quick", action="store_true", help="tiny step counts (smoke test)")
    q.add_argument("--sizes", metavar="N1,N2", help=f"robot counts in {BENCH_SIZES[0]}..{BENCH_SIZES[1]} "
                   "(default 5,20,100,500)")
    q.add_argument("--no-render", action="store_true", help="skip the rendering benchmark")
    q.add_argument("--proximity", metavar="N1,N2", help="also time a proximity (radio range) graph against the "
                   "fixed t = 0 graph at these robot counts")
    q.add_argument("--out", metavar="DIR", help="output directory (default runs/bench)")
    q.add_argument("--overwrite", action="store_true", help="replace files in DIR that robots_nash did not write")
    q.set_defaults(func=cmd_bench)
    q = sub.add_parser("watch", help="watch the scenario live in MuJoCo's viewer (needs a display)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Open MuJoCo's passive viewer on SCENARIO's scene and simulate it in real "
                                   "time x --speed, with the video's overlays, a HUD and live plots. Runs on the "
                                   "MuJoCo plant (also for plant = \"ideal\"); closing the window exits 0.",
                       epilog="keys (in the window):\n" + "".join(f"  {k:<16} {v}\n" for k, v in _watch_keys())
                              + "\nno display (no DISPLAY, or no OpenGL window possible): one line on stderr, "
                                "exit 2;\n`robots-nash run SCENARIO` renders a video without one.\n\n" + EPILOG)
    common(q, out=False)
    q.add_argument("--speed", type=float, default=1.0, help="simulated seconds per wall second (default 1)")
    q.add_argument("--for", dest="for_s", type=float, metavar="SECONDS",
                   help="close the window after SECONDS of wall time (scripts, tests)")
    q.add_argument("--kick-at", type=float, action="append", default=[], metavar="T",
                   help="kick a robot at simulated time T s, as the K key (repeatable)")
    q.add_argument("--kick-agent", type=int, metavar="I", help="the robot kicks displace (default: a random one)")
    q.add_argument("--kick-size", type=float, metavar="D",
                   help="kick distance in strategy units (default: a quarter of the visible half-height)")
    q.add_argument("--trace", metavar="FILE", help="write a JSON trace of the session (time, error, broadcasts "
                   "per frame) to FILE at the end")
    q.add_argument("--ui", action="store_true", help="show the viewer's own side panels")
    q.set_defaults(func=cmd_watch)
    q = sub.add_parser("show", help="print the fully resolved scenario as TOML")
    common(q, out=False)
    q.set_defaults(func=cmd_show)
    return p


def _watch_keys():
    from .watch import KEYS
    return KEYS


class Interrupted(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP arrived; ``signum`` says which (exit code 128 + signum)."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(signal.Signals(signum).name)

    __reduce__ = RobotsNashError.__reduce__  # pickles like the package's errors (its init takes signum)


#: The signals that stop a command cleanly (SIGHUP: the terminal went away; handled like SIGTERM).
STOP_SIGNALS = tuple(s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)) if s is not None)


def _raise_interrupted(signum, frame):
    # ignore further signals so that the clean-up that follows cannot itself be interrupted
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
    raise Interrupted(signum)


@contextlib.contextmanager
def _interrupt_handlers():
    """SIGINT / SIGTERM / SIGHUP raise :class:`Interrupted` (main thread only; handlers restored).

    A signal the process was started ignoring stays ignored: under ``nohup`` a hang-up must not
    stop the command, nor a Ctrl-C a job the shell put in the background.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {sig: signal.getsignal(sig) for sig in STOP_SIGNALS}
    for sig, handler in old.items():
        if handler is not signal.SIG_IGN:
            signal.signal(sig, _raise_interrupted)
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


class _QuietPipe(io.TextIOBase):
    """A text stream that survives its reader going away (EPIPE): later writes go nowhere.

    stdout and stderr carry messages, never the data, so ``robots-nash run ... | head -1``
    still commits every output and exits as the run did.
    """

    def __init__(self, stream):
        self._stream, self.closed_by_reader = stream, False

    def _gone(self) -> None:
        self.closed_by_reader = True
        with contextlib.suppress(OSError, ValueError):  # the interpreter's last flush must not fail either
            os.dup2(os.open(os.devnull, os.O_WRONLY), self._stream.fileno())

    def write(self, text: str) -> int:
        if not self.closed_by_reader:
            try:
                self._stream.write(text)
            except BrokenPipeError:
                self._gone()
        return len(text)

    def flush(self) -> None:
        if not self.closed_by_reader:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._gone()

    def isatty(self) -> bool:
        try:
            return self._stream.isatty()
        except (OSError, ValueError):  # closed underneath (e.g. read at interpreter exit)
            return False

    def fileno(self) -> int:
        return self._stream.fileno()

    @property
    def encoding(self) -> str:
        return getattr(self._stream, "encoding", "utf-8")


@contextlib.contextmanager
def _quiet_pipes():
    """``sys.stdout`` / ``sys.stderr`` as :class:`_QuietPipe` for the block (restored after)."""
    old = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _QuietPipe(old[0]), _QuietPipe(old[1])
    try:
        yield
    finally:
        with contextlib.suppress(BrokenPipeError):
            sys.stdout.flush()
        sys.stdout, sys.stderr = old


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    from .rundir import ForeignFileError

    args = build_parser().parse_args(argv)
    with _interrupt_handlers(), _quiet_pipes():
        try:
            return args.func(args)
        except (ScenarioError, InputError, ForeignFileError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return EXIT_INVALID
        except RobotsNashError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return EXIT_ERROR
        except KeyboardInterrupt as exc:
            signum = getattr(exc, "signum", signal.SIGINT)
            done = getattr(exc, "committed_to", None)
            if done is not None:  # it came during the final moves, which finish first
                print(f"interrupted ({signal.Signals(signum).name}) after the outputs were complete: "
                      f"every file of this run is in {done}/", file=sys.stderr)
            else:
                print(f"interrupted ({signal.Signals(signum).name}): stopped; nothing of this run was "
                      f"written (the output directory is as it was: no new, partial or temporary file)",
                      file=sys.stderr)
            return 128 + signum


if __name__ == "__main__":
    sys.exit(main())

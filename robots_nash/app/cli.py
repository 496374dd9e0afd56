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
import gc
import os
import platform
import signal
import sys
from collections.abc import Sequence
from importlib import metadata

from threadpoolctl import threadpool_limits

from ..errors import RobotsNashError
from ..model.registry import SCHEMES as _SCHEMES
from .commands import cmd_bench, cmd_check, cmd_compare, cmd_run, cmd_show, cmd_sweep, cmd_watch
from .commands.common import (
    BENCH_SIZES,
    COMMAND_FILES,
    EXIT_DIVERGED,
    EXIT_ERROR,
    EXIT_INVALID,
    EXIT_OK,
    EXIT_VIDEO,
    LONG_RUN_STEPS,
    InputError,
)
from .commands.compare import default_schemes
from .commands.live import watch_keys
from .config import ScenarioError
from .interrupts import STOP_SIGNALS, Interrupted, interrupt_handlers, quiet_pipes
from .plugins import FLAG as PLUGIN_FLAG
from .plugins import import_plugins, requested

__all__ = ["BENCH_SIZES", "COMMAND_FILES", "EPILOG", "EXIT_DIVERGED", "EXIT_ERROR", "EXIT_INVALID", "EXIT_OK",
           "EXIT_VIDEO", "InputError", "Interrupted", "LONG_RUN_STEPS", "SCHEMES", "STOP_SIGNALS", "build_parser",
           "cmd_bench", "cmd_check", "cmd_compare", "cmd_run", "cmd_show", "cmd_sweep", "cmd_watch", "main",
           "version_text"]

#: The registered communication schemes (:data:`robots_nash.model.registry.SCHEMES`), as at import.
SCHEMES = _SCHEMES.names()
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

_RAW = argparse.RawDescriptionHelpFormatter
_IMPORT_HELP = ("import a module of yours first (a name importable from the current directory, or a .py "
                "file), so that the games, schemes, graphs or plants it registers are scenario choices "
                "(repeatable)")


def _parsers() -> dict[str, tuple[object, str | None, dict]]:
    """Sub-command -> (function, common arguments, ``add_parser`` keywords), in the order of the help.

    Common arguments: ``"out"`` SCENARIO, ``--set``, ``--out`` and ``--overwrite``; ``"in"`` SCENARIO
    and ``--set``; None: none.
    """
    keys = "".join(f"  {k:<16} {v}\n" for k, v in watch_keys())
    return {
        "run": (cmd_run, "out", dict(
            help="simulate a scenario and write its outputs", formatter_class=_RAW,
            description="Simulate SCENARIO and write summary.json, trajectory.npz, events.csv, table.md, the\n"
                        "figures and (unless --no-video or output.video = false) video.mp4 into DIR (default\n"
                        "runs/<scenario stem>).",
            epilog="long runs: --set simulation.record_every=100 keeps positions and velocities\nof every 100th "
                   "step only (and the last).\n\n" + EPILOG)),
        "check": (cmd_check, "in", dict(help="theorem conditions and the NE; runs no simulation")),
        "compare": (cmd_compare, "out", dict(help="the scenario under several communication schemes")),
        "sweep": (cmd_sweep, "out", dict(help="run a grid of scenario variants on a parallel engine")),
        "bench": (cmd_bench, None, dict(help="benchmark the loop against raw mj_step, and video export")),
        "watch": (cmd_watch, "in", dict(
            help="watch the scenario live in MuJoCo's viewer (needs a display)", formatter_class=_RAW,
            description="Open MuJoCo's passive viewer on SCENARIO's scene and simulate it in real time x --speed,\n"
                        "with the video's overlays, a HUD and live plots. Runs on the MuJoCo plant (also for\n"
                        "plant = \"ideal\"); closing the window exits 0.",
            epilog="keys (in the window):\n" + keys + "\nno display (no DISPLAY, or no OpenGL window possible): "
                   "one line on stderr, exit 2;\n`robots-nash run SCENARIO` renders a video without one.\n\n"
                   + EPILOG)),
        "show": (cmd_show, "in", dict(help="print the fully resolved scenario as TOML")),
    }


def _options() -> dict[str, tuple[tuple[str, dict], ...]]:
    """Sub-command -> its own options, ``(flag, add_argument keywords)`` in the order of the help."""
    on = {"action": "store_true"}
    return {
        "run": (("--no-video", dict(on, help="do not render a video")),
                ("--require-video", dict(on, help="fail if the video cannot be made"))),
        "compare": (("--schemes", dict(default=",".join(default_schemes()),
                                       help=f"comma-separated subset of {','.join(_SCHEMES.names())}")),),
        "sweep": (
            ("--grid", dict(action="append", default=[], required=True, metavar="FIELD=V1,V2,...",
                            help="a dotted field and its values (repeatable; the product is swept)")),
            ("--seeds", dict(metavar="S1,S2", help="run every point once per simulation.seed")),
            ("--engine", dict(default="local", choices=["local", "dask", "ray"],
                              help="local processes (default), a Dask cluster, or Ray")),
            ("--address", dict(help="cluster address for dask/ray (default 'local': a private local cluster, "
                                    "shut down afterwards)")),
            ("--workers", dict(type=int, help="worker processes (local engine; local Dask cluster / local Ray "
                                              "CPUs, default 2)")),
            ("--periodic", dict(default="0.1", metavar="D1,D2",
                                help="periods (s) of the periodic reference runs (default 0.1; '' for none)"))),
        "bench": (
            ("--quick", dict(on, help="tiny step counts (smoke test)")),
            ("--sizes", dict(metavar="N1,N2", help=f"robot counts in {BENCH_SIZES[0]}..{BENCH_SIZES[1]} "
                                                   "(default 5,20,100,500)")),
            ("--no-render", dict(on, help="skip the rendering benchmark")),
            ("--proximity", dict(metavar="N1,N2", help="also time a proximity (radio range) graph against the "
                                                       "fixed t = 0 graph at these robot counts")),
            ("--out", dict(metavar="DIR", help="output directory (default runs/bench)")),
            ("--overwrite", dict(on, help="replace files in DIR that robots_nash did not write"))),
        "watch": (
            ("--speed", dict(type=float, default=1.0, help="simulated seconds per wall second (default 1)")),
            ("--for", dict(dest="for_s", type=float, metavar="SECONDS",
                           help="close the window after SECONDS of wall time (scripts, tests)")),
            ("--kick-at", dict(type=float, action="append", default=[], metavar="T",
                               help="kick a robot at simulated time T s, as the K key (repeatable)")),
            ("--kick-agent", dict(type=int, metavar="I", help="the robot kicks displace (default: a random one)")),
            ("--kick-size", dict(type=float, metavar="D",
                                 help="kick distance in strategy units (default: a quarter of the visible "
                                      "half-height)")),
            ("--trace", dict(metavar="FILE", help="write a JSON trace of the session (time, error, broadcasts "
                                                  "per frame) to FILE at the end")),
            ("--ui", dict(on, help="show the viewer's own side panels")),
            ("--out", dict(metavar="DIR", help="directory of the P key's screenshots watch-0001.png, ... (default: "
                                               "the current directory; existing files are never replaced)"))),
    }


def _common(q: argparse.ArgumentParser, which: str | None) -> None:
    """The arguments sub-commands share (see :func:`_parsers`)."""
    if which is None:
        return
    q.add_argument("scenario", help="scenario TOML file")
    q.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario value, e.g. --set simulation.duration_s=5 (repeatable)")
    if which == "out":
        q.add_argument("--out", metavar="DIR", help="output directory")
        q.add_argument("--overwrite", action="store_true", help="replace files in DIR that robots_nash did "
                       "not write (by default such a name in the way is refused before anything runs)")


def version_text() -> str:
    """``robots-nash 0.1.0 (numba 0.68.1, mujoco 4.2.0, numpy 2.4.6; Python 3.11.7)``: what ``--version``
    prints, from the installed distributions' metadata (nothing is imported; a source tree that is not
    installed reports ``robots_nash.__version__``)."""
    def version(dist: str) -> str | None:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return None

    from .. import __version__
    deps = ", ".join(f"{dist} {v}" for dist in ("numba", "mujoco", "numpy") if (v := version(dist)))
    return f"robots-nash {version('robots_nash') or __version__} ({deps}; Python {platform.python_version()})"


def build_parser() -> argparse.ArgumentParser:
    """The ``robots-nash`` parser: one sub-parser per entry of :func:`_parsers`, with its :func:`_options`."""
    p = argparse.ArgumentParser(prog="robots-nash", description=(
        "Distributed NE seeking with discrete-time communication (Cai, Xiao, Wei, Fang)."),
        epilog=EPILOG, formatter_class=_RAW)
    p.add_argument("--version", action="version", version=version_text(),
                   help="print the versions of robots-nash, numba, mujoco and numpy, and exit")
    p.add_argument(PLUGIN_FLAG, dest="imports", action="append", default=[], metavar="MODULE", help=_IMPORT_HELP)
    sub = p.add_subparsers(dest="command", required=True)
    options = _options()
    for name, (func, common, keywords) in _parsers().items():
        q = sub.add_parser(name, **keywords)
        _common(q, common)
        q.add_argument(PLUGIN_FLAG, dest="imports", action="append", default=argparse.SUPPRESS, metavar="MODULE",
                       help=_IMPORT_HELP)
        for flag, kw in options.get(name, ()):
            q.add_argument(flag, **kw)
        q.set_defaults(func=func)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line (``argv``, or this process's own arguments); returns the exit code."""
    code = _command(sys.argv[1:] if argv is None else list(argv))
    if argv is None:
        # The process ends next. Its last garbage collections would walk every object numba, llvmlite
        # and matplotlib made (0.3-0.6 s of a warm run) to free memory the OS takes back anyway; frozen
        # objects are skipped. Files are closed and atexit handlers still run.
        gc.freeze()
    return code


def _command(argv: list[str]) -> int:
    """:func:`main` on ``argv``: the command's exit code, and every error it reports as one."""
    from .rundir import ForeignFileError

    # One BLAS thread for the whole command unless the user chose a number: its matrices are small, and
    # OpenBLAS's spinning threads made them 10-100x slower on cores that other processes share
    # (docs/benchmarks/2026-12-24-blas-threads.md). The variable reaches the BLAS libraries loaded later
    # (scipy's own OpenBLAS) and the processes a sweep starts; threadpoolctl the one loaded already.
    if "OPENBLAS_NUM_THREADS" not in os.environ:
        os.environ["OPENBLAS_NUM_THREADS"] = "1"
        threadpool_limits(limits=1, user_api="blas")
    try:  # before the parser is built: its choices include what the modules register
        import_plugins(requested(argv))
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    args = build_parser().parse_args(argv)
    with interrupt_handlers(), quiet_pipes():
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

"""What every command of the ``robots-nash`` command line shares: exit codes, input errors,
the output directory, the scenario load, progress bars and the theory warnings."""
from __future__ import annotations

import contextlib
import re
import sys
import textwrap
from pathlib import Path

import numpy as np

from ...errors import RobotsNashError
from ...model.registry import PLANTS
from ..config import ScenarioError, Setup, build_setup, load_scenario
from ..config.loading import tag_overrides

__all__ = ["BENCH_SIZES", "COMMAND_FILES", "EXIT_DIVERGED", "EXIT_ERROR", "EXIT_INVALID", "EXIT_OK", "EXIT_VIDEO",
           "InputError", "LONG_RUN_STEPS", "WARN_WIDTH", "claim", "fmt_vec", "load", "on_terminal", "out_dir",
           "out_path", "progress", "simulate", "warn"]

EXIT_OK, EXIT_ERROR, EXIT_INVALID, EXIT_DIVERGED, EXIT_VIDEO = 0, 1, 2, 3, 4
#: After SIGINT / SIGTERM / SIGHUP the exit code is 128 + the signal number: 130 / 143 / 129.
#: Runs with at least this many steps (or on MuJoCo) show a progress bar on a terminal.
LONG_RUN_STEPS = 2000
#: Robot counts ``bench --sizes`` accepts (its graphs include a ring: n >= 3).
BENCH_SIZES = (3, 2000)
#: Characters per stderr line of the full theory warnings ``check`` prints (wrapped, indented).
WARN_WIDTH = 120
#: The files each command writes besides ``run`` (checked against the user's files up front).
COMMAND_FILES = {"compare": ("compare.md", "compare.png", "compare.json"),
                 "sweep": ("sweep.md", "sweep.json", "pareto.png"),
                 "bench": ("bench.md", "bench.json")}


class InputError(RobotsNashError):
    """Invalid command-line input that is not part of a scenario file (exit code 2)."""


def out_path(out: str | None, default: Path) -> Path:
    """``--out`` (``default`` when not given): an empty or blank DIR is refused, not defaulted;
    the directory must take files (:func:`~robots_nash.app.outputs.probe_directory`)."""
    if out is not None and not out.strip():
        raise InputError(f"--out: expected a directory name, got {out!r} (leave --out out for the "
                         f"default {default}/)")
    path = default if out is None else Path(out)
    if path.exists() and not path.is_dir():
        raise InputError(f"--out {path}: expected a directory, got an existing file")
    from ..outputs import probe_directory
    try:
        probe_directory(path)
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename and Path(exc.filename) != path else ""
        raise InputError(f"--out {path}: expected a directory where files can be written, got: "
                         f"{exc.strerror or exc}{where}") from None
    return path


def load(args) -> Setup:
    """:func:`~robots_nash.app.config.load_setup` of ``args.scenario`` with ``args.set``; the
    problems found while building the core objects (graph, game, NE) are tagged ``(from --set)``
    like the schema's and cross-field ones when they involve an overridden field."""
    scenario = load_scenario(args.scenario, args.set)
    try:
        return build_setup(scenario, str(args.scenario))
    except ScenarioError as exc:
        raise ScenarioError(exc.source, tag_overrides(exc.problems, args.set)) from None


def out_dir(args, setup: Setup, suffix: str = "") -> Path:
    """``--out``, by default ``runs/<scenario stem><suffix>``."""
    return out_path(args.out, Path("runs") / (Path(setup.source).stem + suffix))


def claim(out: Path, names, overwrite: bool) -> None:
    """Refuse, before any work, names in ``out`` that hold files the program did not write
    (:func:`~robots_nash.app.rundir.check_targets`; exit 2 unless ``--overwrite``)."""
    from ..rundir import check_targets
    check_targets(out, names, overwrite=overwrite)


def on_terminal() -> bool:
    """Progress bars only when both stdout and stderr are terminals (never in logs or pipes)."""
    return sys.stdout.isatty() and sys.stderr.isatty()


def progress(setup: Setup, label: str):
    """A ``(callback, context manager)`` pair: a rich bar on a terminal for long runs.

    Without a terminal a long run prints one line, ``"<label>: <steps> steps ..."``.
    """
    sim = setup.scenario.simulation
    steps = round(sim.duration_s / sim.dt_s)
    if steps < LONG_RUN_STEPS and not PLANTS[sim.plant].fact("scene", False):  # a physics scene steps slowly
        return None, contextlib.nullcontext()
    if not on_terminal():  # a log: one line instead of a bar
        print(f"{label}: {steps} steps of dt = {sim.dt_s:g} s on the {sim.plant} plant ...",
              file=sys.stderr, flush=True)
        return None, contextlib.nullcontext()
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    # the elapsed time runs on while a first run compiles the loop at 0 % (its note prints above the bar)
    bar = Progress(TextColumn(label), BarColumn(), TextColumn("{task.percentage:>3.0f}%"), TimeElapsedColumn(),
                   TimeRemainingColumn(), console=Console(stderr=True), transient=True)
    task = bar.add_task(label, total=steps)
    return (lambda s, n: bar.update(task, completed=s)), bar


def simulate(setup: Setup, label: str, **kwargs):
    """``setup.run(**kwargs)`` under :func:`progress`."""
    callback, bar = progress(setup, label)
    with bar:
        return setup.run(progress=callback, **kwargs)


def warn(setup: Setup, theory, scheme: str | None = None, tail: str = "", *, full: bool = False) -> None:
    """Print :meth:`Setup.theory_warnings` on stderr, one ``warning: FILE: ...`` line each: the short
    form (the failing conditions by label, pointing to ``robots-nash check``), or with ``full`` the
    whole message, wrapped at :data:`WARN_WIDTH` characters with its continuation lines indented."""
    for text in setup.theory_warnings(theory, scheme, short=not full):
        line = f"warning: {setup.source}: {text}{tail}"
        if full:
            line = "\n".join(textwrap.fill(part, width=WARN_WIDTH, subsequent_indent="  ", break_long_words=False,
                                            break_on_hyphens=False) for part in _condition_lines(line))
        print(line, file=sys.stderr)


def _condition_lines(text: str) -> list[str]:
    """A theorem's message ``"...: (4b) ...: 4 vs 6.5; (4d) ..."`` as its head and one indented line per
    condition; any other message as it is."""
    head, sep, rest = text.partition(": (")
    if not sep:
        return [text]
    return [head + ":", *("  (" + part for part in re.split(r"; \(", rest))]


def fmt_vec(a: np.ndarray) -> str:
    """``[v, ...]`` for a vector, ``[(x, y), ...]`` for (N, n > 1); float noise shown as 0."""
    a = np.asarray(a, dtype=float)
    a = np.where(np.abs(a) < 1e-12 * max(1.0, float(np.abs(a).max(initial=0.0))), 0.0, a)
    if a.ndim == 2 and a.shape[1] > 1:
        return "[" + ", ".join("(" + ", ".join(f"{v:.6g}" for v in row) + ")" for row in a) + "]"
    return "[" + ", ".join(f"{v:.6g}" for v in a.ravel()) + "]"

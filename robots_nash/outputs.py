"""Files a run writes: summary.json, trajectory.npz, events.csv, table.md and the figures.

Every file is written atomically: to a temporary name in the destination directory,
then :func:`os.replace`\\ d over the final name, so a reader never sees half a file.
Numbers are deterministic: the same scenario and seed give the same ``summary.json``
except ``wall_time_s``.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import os
import platform
import tempfile
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path

import numpy as np

from . import plots, tables
from .record import RunRecord

#: The file names ``run`` writes (besides the optional video).
RUN_FILES = ("summary.json", "trajectory.npz", "events.csv", "table.md",
             *(f"{stem}.png" for stem in plots.RUN_FIGURES))


_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success move it over ``path``."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual permissions
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Atomically write ``data`` to ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | Path, text: str) -> Path:
    """Atomically write UTF-8 ``text`` to ``path``."""
    return write_bytes(path, text.encode("utf-8"))


def save_figure(fig, path: str | Path, dpi: int = 120) -> Path:
    """Atomically save a matplotlib figure as PNG."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return write_bytes(path, buf.getvalue())


def json_safe(obj):
    """``obj`` with numpy types made plain and non-finite floats replaced by None."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if obj is None or isinstance(obj, str):
        return obj
    return repr(obj)  # an object a core module left in meta: keep the summary writable


def versions() -> dict:
    """Versions of Python and the numerical packages (None when not installed)."""
    out = {"python": platform.python_version()}
    for name in ("numpy", "scipy", "mujoco", "robots_nash"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def run_summary(setup, record: RunRecord, *, theory: dict, wall_time_s: float,
                theory_paper_constants: dict | None = None) -> dict:
    """The ``summary.json`` content of a run.

    Parameters
    ----------
    setup : robots_nash.config.Setup
        The scenario and its core objects.
    record : RunRecord
        The (possibly partial, when diverged) run.
    theory : dict
        ``theory_report(...).to_dict()``.
    wall_time_s : float
        Wall-clock duration of the simulation (the only non-deterministic field).
    theory_paper_constants : dict, optional
        The report evaluated with the paper's stated ``w``, ``theta``.
    """
    facts = tables.convergence_facts(record)
    out = {
        "scenario": setup.scenario.to_dict(),
        "scenario_file": Path(setup.source).name,
        "nash_equilibrium": setup.nash.x,
        "ne_residual": setup.nash.residual,
        "final_time_s": facts["final_time_s"],
        "final_positions": record.final_positions,
        "final_error": record.final_error,
        "time_to_1e-2": facts["time_to_0.01"],
        "time_to_1e-3": facts["time_to_0.001"],
        "broadcasts": record.events.counts(),
        "broadcasts_total": facts["broadcasts_total"],
        "broadcasts_to_1e-2": facts["broadcasts_to_0.01"],
        "broadcasts_to_1e-3": facts["broadcasts_to_0.001"],
        "inter_event_s": record.events.intervals(),
        "diverged": bool(record.diverged),
        "message": record.message,
        "meta": record.meta,
        "theory": theory,
    }
    if theory_paper_constants is not None:
        out["theory_paper_constants"] = theory_paper_constants
    out["wall_time_s"] = float(wall_time_s)
    out["versions"] = versions()
    return json_safe(out)


def write_summary(path: str | Path, summary: dict) -> Path:
    """Atomically write ``summary`` as indented JSON (strict: no NaN / Infinity)."""
    return write_text(path, json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n")


def write_trajectory(path: str | Path, record: RunRecord) -> Path:
    """``trajectory.npz``: times, positions, velocities, errors, estimates, estimate_times, events."""
    ne = record.nash_equilibrium
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(
            fh, times=record.times_s, positions=record.positions, velocities=record.velocities,
            errors=record.errors, estimates=record.estimates, estimate_times=record.estimate_times_s,
            event_agents=record.events.agents, event_times=record.events.times_s,
            nash_equilibrium=np.full(record.positions.shape[1:], np.nan) if ne is None else ne,
            dt_s=np.float64(record.dt_s))
    return Path(path)


def events_csv(record: RunRecord) -> str:
    """``agent,time_s`` rows (0-based agent index), time order, t = 0 not included.

    For the continuous scheme every agent broadcasts at every step; the rows are expanded.
    """
    ev = record.events
    if ev.every_step:
        t = ev.dt_s * np.arange(1, ev.n_steps + 1)
        agents = np.tile(np.arange(ev.n_agents), t.size)
        times = np.repeat(t, ev.n_agents)
    else:
        agents, times = ev.agents, ev.times_s
    lines = ["agent,time_s"] + [f"{int(a)},{t:.10g}" for a, t in zip(agents, times)]
    return "\n".join(lines) + "\n"


def table_md(setup, record: RunRecord) -> str:
    """``table.md``: the Table 2 analogue with a short header."""
    s = setup.scenario
    head = (f"# {s.name or Path(setup.source).stem}: broadcasts per agent (Table 2 analogue)\n\n"
            f"Scheme `{s.communication.scheme}`, graph {setup.graph.name}, step dt = "
            f"{s.simulation.dt_s:g} s, horizon {float(record.times_s[-1]):g} s. Events are "
            f"broadcasts after t = 0 (the initial broadcast at t = 0 is not counted); intervals "
            f"in seconds, measured from t = 0. Agents numbered 1..N as in the paper.\n\n")
    note = f"\n**Diverged:** {record.message}\n" if record.diverged else ""
    return head + tables.table2(record) + note


def write_run_outputs(out_dir: str | Path, setup, record: RunRecord, summary: dict) -> dict[str, Path]:
    """Write every file of a run into ``out_dir`` (created if needed); return name -> path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = {"summary.json": write_summary(out / "summary.json", summary),
               "trajectory.npz": write_trajectory(out / "trajectory.npz", record),
               "events.csv": write_text(out / "events.csv", events_csv(record)),
               "table.md": write_text(out / "table.md", table_md(setup, record))}
    title = setup.scenario.name or Path(setup.source).stem
    for stem, make in plots.RUN_FIGURES.items():
        fig = make(record)
        fig.suptitle(title, fontsize="small")
        written[f"{stem}.png"] = save_figure(fig, out / f"{stem}.png")
    return written

"""The JSON trace of ``robots-nash watch --trace FILE``: what it holds, where it may be written,
and how it is written (atomically, never over a file robots_nash did not write)."""
from __future__ import annotations

import contextlib
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["TRACE_FORMAT", "TRACE_MARKER", "TRACE_READ_MAX_BYTES", "is_trace", "trace_problem", "write_trace"]

#: The key and value that mark a JSON file as a trace of ``watch --trace`` (only such a file is replaced).
TRACE_MARKER, TRACE_FORMAT = "robots_nash_trace", 1
#: Every key of a trace written before the marker existed (such a file is ours too).
_LEGACY_TRACE_KEYS = frozenset({"scenario", "n_agents", "camera", "arena_center_m", "final_world", "kicks",
                                "frames_log"})
#: An existing file larger than this is not read to see whether it is a trace (and so is not replaced).
TRACE_READ_MAX_BYTES = 256 * 2**20


def write_trace(path: Path, run, **facts) -> Path:
    """Write the trace of ``run`` (a :class:`~robots_nash.app.watch.LiveRun`) atomically (a temporary
    file in the same directory renamed over ``path``); returns the path written. Should ``path``
    have become something :func:`trace_problem` refuses while the viewer ran, the trace is kept
    beside it under a new name (said on stderr), never lost or written over someone's file."""
    scene = run.scene
    doc = {TRACE_MARKER: TRACE_FORMAT, "scenario": run.setup.source, "n_agents": scene.n_agents, **facts,
           "camera": "top", "arena_center_m": scene.arena_center_m.tolist(),
           "arena_half_size_m": scene.arena_half_size_m, "robot_radius_m": scene.robot_radius_m,
           "colors": np.asarray(scene.colors).tolist(), "final_world": run.world().tolist(),
           "kicks": run.kicks, "frames_log": run.trace}
    from .summary import json_safe
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(json.dumps(json_safe(doc), indent=1, allow_nan=False) + "\n")  # strict: non-finite -> null
            f.flush()
            os.fsync(f.fileno())
        problem = trace_problem(path)
        target = path
        if problem is not None:
            target = Path(tempfile.mkstemp(prefix=f"{path.stem}.", suffix=".trace.json", dir=path.parent)[1])
            print(f"warning: --trace {path}: {problem} now; the trace is written to {target} instead",
                  file=sys.stderr)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return target


def is_trace(path: Path) -> bool:
    """Whether ``path`` holds a trace robots_nash wrote: a JSON object with the marker (or, from
    releases before the marker, every key a trace has)."""
    try:
        if path.stat().st_size > TRACE_READ_MAX_BYTES:
            return False
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return False
    return isinstance(doc, dict) and (doc.get(TRACE_MARKER) == TRACE_FORMAT or _LEGACY_TRACE_KEYS <= doc.keys())


def trace_problem(path: str | Path) -> str | None:
    """Why ``watch --trace path`` cannot write its trace there, in one line, or None if it can.

    Accepted: a new file in an existing directory where files can be written, or a trace an
    earlier ``watch`` wrote (replaced). Refused: a directory, a missing parent, a symbolic link,
    a special file, and any other existing file (robots_nash did not write it, so it is not ours
    to overwrite). Checked before the viewer opens, and again before the trace is renamed into place.
    """
    p = Path(path)
    if not str(path).strip():
        return "expected a file name, got an empty one"
    if p.is_symlink():
        return "expected a new file (or an earlier trace), got a symbolic link (not replaced: name the file itself)"
    if p.is_dir():
        return "expected a file path, got a directory (name a file in it, e.g. DIR/trace.json)"
    if p.exists() and not p.is_file():
        return "expected a new file (or an earlier trace), got a special file (a FIFO, socket or device)"
    if p.exists() and not is_trace(p):
        return ("expected a new file or a trace an earlier `watch --trace` wrote, got an existing file that is not "
                "one (not overwritten: choose another name, or move the file away)")
    parent = p.parent
    if not parent.is_dir():
        return f"expected a file in an existing directory, got a path whose directory {parent} does not exist"
    try:
        fd, probe = tempfile.mkstemp(prefix=".robots_nash-probe.", suffix=".tmp", dir=parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return f"expected a directory where files can be written, got {parent}: {exc.strerror or exc}"
    return None

"""``robots-nash watch``: the scenario live in MuJoCo's passive viewer (:mod:`robots_nash.app.watch`)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .common import EXIT_INVALID, InputError, load

__all__ = ["cmd_watch", "watch_keys"]


def watch_keys():
    """The viewer's keys and what they do (``(key, action)`` pairs), for the help text."""
    from ..watch import key_help
    return key_help()


def _check_options(args, n_agents: int, speed_range: tuple[float, float]) -> None:
    """Refuse a ``--speed``, ``--for``, ``--kick-*`` value out of its range, or an ``--out`` that is a
    file, naming the flag."""
    speed, (lo, hi) = args.speed, speed_range
    if not (np.isfinite(speed) and lo <= speed <= hi):
        raise InputError(f"--speed: expected a number in {lo:g}..{hi:g}, got {speed:g}")
    if args.for_s is not None and not (np.isfinite(args.for_s) and args.for_s > 0):
        raise InputError(f"--for: expected seconds > 0, got {args.for_s:g}")
    if any(not (np.isfinite(t) and t >= 0) for t in args.kick_at):
        raise InputError(f"--kick-at: expected simulated times >= 0 (s), got {args.kick_at}")
    if args.kick_agent is not None and not 0 <= args.kick_agent < n_agents:
        raise InputError(f"--kick-agent: expected a robot index in 0..{n_agents - 1}, got {args.kick_agent}")
    if args.kick_size is not None and not (np.isfinite(args.kick_size) and args.kick_size > 0):
        raise InputError(f"--kick-size: expected a distance > 0 (strategy units), got {args.kick_size:g}")
    _check_out(getattr(args, "out", None))


def _check_out(out) -> None:
    """Refuse an ``--out`` (the P key's screenshot directory) that is empty or an existing non-directory."""
    if out is not None and (not str(out).strip() or (Path(out).exists() and not Path(out).is_dir())):
        raise InputError(f"--out: expected a directory for the screenshots (made if missing), got {out!r}"
                         + (" (a file)" if str(out).strip() else ""))


def cmd_watch(args) -> int:
    """``watch``: the scenario live in MuJoCo's passive viewer (:mod:`robots_nash.app.watch`)."""
    from .. import watch
    setup = load(args)
    _check_options(args, setup.game.n_agents, watch.SPEED_RANGE)
    problem = None if args.trace is None else watch.trace_problem(args.trace)
    if problem is not None:  # before the viewer opens: a trace that cannot be written is known now
        raise InputError(f"--trace {args.trace}: {problem}")
    options = watch.WatchOptions(speed=args.speed, for_s=args.for_s, kick_at=tuple(args.kick_at),
                                 kick_agent=args.kick_agent, kick_size=args.kick_size,
                                 trace=None if args.trace is None else Path(args.trace), ui=args.ui,
                                 shots=None if getattr(args, "out", None) is None else Path(args.out))
    try:
        return watch.run_watch(setup, options)
    except watch.NoDisplay as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INVALID

"""What the compiled loop costs to compile, cold: per piece, and the wall of the cold first run.

Usage::

    python scripts/compile_cost.py                 # the pieces of a cold coverage run, then cold and warm wall
    python scripts/compile_cost.py --pieces-only   # the per-piece table only
    python scripts/compile_cost.py --wall-only     # cold and warm wall (and CPU user time) only
    python scripts/compile_cost.py -- --set simulation.plant=ideal   # another run (arguments after --)
    python scripts/compile_cost.py --tree /work/wt/base              # another checkout's package
    NUMBA_OPT=2 python scripts/compile_cost.py                       # another LLVM level

Every measurement runs in a child process whose ``NUMBA_CACHE_DIR`` is a fresh empty
directory, so nothing is loaded from a cache (cold); the warm run reuses the directory of the
cold one. The pieces come from numba's event API (``numba.core.event``): each
``numba:compile`` event (one specialisation of one dispatcher) and, inside it, each compiler
pass (``numba:run_pass``). A callee compiles inside its caller's type inference, so the times
shown are *self* times: a piece's own passes, without the callees compiled meanwhile. They
are CPU seconds of the process (compiling is single-threaded), which a busy machine inflates
less than wall seconds. The columns:

- ``n``: specialisations compiled (argument types);
- ``typing``: numba's type inference (``nopython_type_inference``), which grows with what was
  inlined into the function on numba's IR (``inline="always"``);
- ``inline``: numba's IR inlining passes (``inline_inlinables``, ``inline_overloads``; the
  callee's own untyped passes run inside them and count as the callee's);
- ``lower``: lowering to LLVM IR and LLVM's optimisation and machine code of the function's
  final module, which holds every callee linked in (``native_lowering``);
- ``other``: the other passes; ``total``: the sum.

No timing is asserted anywhere; the numbers are for reading.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings
from collections import defaultdict
from pathlib import Path

__all__ = ["main", "measure_pieces", "measure_wall"]

ROOT = Path(__file__).resolve().parents[1]
#: The run of the brief: the default demo, 2 s, no video.
RUN = ["scenarios/coverage.toml", "--no-video", "--set", "simulation.duration_s=2"]
_TYPING = ("nopython_type_inference",)
_INLINE = ("inline_inlinables", "inline_overloads")
_LOWER = ("native_lowering",)


#: The tree whose package is measured (``--tree``; this one by default).
TREE = [ROOT]


def _child_env(cache: str) -> dict[str, str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    env["PYTHONPATH"] = str(TREE[0])  # and the children run in TREE[0] (``python -c`` imports from there)
    return env


def _timed(cmd: list[str], env: dict[str, str]) -> tuple[float, float, float, int]:
    """Wall, CPU user and CPU system seconds of a child, and its exit code."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, cwd=TREE[0], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    if proc.returncode:
        print(err[-2000:], file=sys.stderr)
    return wall, usage.ru_utime, usage.ru_stime, proc.returncode


def measure_wall(run: list[str]) -> dict[str, float]:
    """Cold (empty cache) and warm wall / CPU user seconds of ``python -m robots_nash run ...``."""
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as rundir:
        env = _child_env(cache)
        for label in ("cold", "warm"):
            cmd = [sys.executable, "-m", "robots_nash", "run", *run, "--out", f"{rundir}/{label}"]
            wall, user, sys_, rc = _timed(cmd, env)
            if rc:
                raise SystemExit(f"the {label} run failed (exit {rc})")
            out[f"{label}_wall_s"], out[f"{label}_user_s"], out[f"{label}_sys_s"] = wall, user, sys_
    return out


def _record(run: list[str], out: str) -> list[tuple[float, str, str, str, str]]:
    """Run the CLI in this process with numba's events recorded (the child's job)."""
    from numba.core import event

    from robots_nash.app.cli import main as cli

    log: list[tuple[float, str, str, str, str]] = []

    class Listener(event.Listener):
        def _add(self, ev, status):
            if ev.kind == "numba:compile":
                disp = ev.data["dispatcher"]
                key = (f"{disp.py_func.__module__}.{disp.py_func.__qualname__}", "", str(ev.data["args"]))
            else:
                name = ev.data["name"].split(" [")[0]
                key = (f"{ev.data['module']}.{ev.data['qualname']}", name, ev.data["args"])
            log.append((time.process_time(), status, ev.kind, *key))

        def on_start(self, ev):
            self._add(ev, "start")

        def on_end(self, ev):
            self._add(ev, "end")

    listener = Listener()
    event.register("numba:compile", listener)
    event.register("numba:run_pass", listener)
    t0 = time.process_time()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rc = cli(["run", *run, "--out", out])
    log.append((time.process_time() - t0, "total", "", "", "", ""))
    uncached = sorted({str(w.message).split('"')[1] for w in caught if "Cannot cache" in str(w.message)})
    log.append((len(list(Path(os.environ["NUMBA_CACHE_DIR"]).rglob("*.nbi"))), "cached", "", "", "", ""))
    log.extend((0.0, "uncached", "", name, "", "") for name in uncached)
    if rc:
        raise SystemExit(f"the run failed (exit {rc})")
    return log


def _self_times(log: list) -> tuple[dict, dict, float]:
    """Per function: specialisations and self seconds per column, from the nested events."""
    table: dict[str, dict[str, float]] = defaultdict(lambda: defaultdict(float))
    sigs: dict[str, set] = defaultdict(set)
    stack: list[list] = []  # [start, kind, function, pass, args, seconds of children]
    total = 0.0
    for t, status, kind, func, pss, args in log:
        if status == "total":
            total = t
        elif status == "cached":
            table["(cache index files written)"]["n"] = t
        elif status == "uncached":
            sigs["(not cacheable)"].add(func)
        elif status == "start":
            stack.append([t, kind, func, pss, args, 0.0])
        else:
            t0, kind0, func0, pss0, args0, children = stack.pop()
            spent = t - t0
            if stack:
                stack[-1][5] += spent
            if kind0 == "numba:compile":
                sigs[func0].add(args0)
                continue
            own = spent - children
            col = ("typing" if pss0 in _TYPING else "inline" if pss0 in _INLINE
                   else "lower" if pss0 in _LOWER else "other")
            table[func0][col] += own
            table[func0]["total"] += own
    for func, row in table.items():
        row["n"] = row["n"] or len(sigs[func])
    return table, sigs, total


def measure_pieces(run: list[str]) -> tuple[dict, dict, float, float]:
    """Per-piece self seconds of a cold run (in a child with a fresh cache), and its walls."""
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as rundir:
        env = _child_env(cache)
        code = (f"import json, sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import compile_cost as c; "
                "json.dump(c._record(json.loads(sys.argv[1]), sys.argv[2]), sys.stdout)")
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, "-c", code, json.dumps(run), f"{rundir}/out"],
                             env=env, cwd=TREE[0], capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if res.returncode:
            raise SystemExit(f"the recorded run failed:\n{res.stderr[-3000:]}")
        log = json.loads(res.stdout.strip().splitlines()[-1])
    table, sigs, in_cli = _self_times(log)
    return table, sigs, in_cli, wall


def _print_pieces(table: dict, sigs: dict, in_cli: float, wall: float, top: int, show_sigs: bool) -> None:
    table = dict(table)
    cached = table.pop("(cache index files written)", {}).get("n", 0)
    cols = ("n", "typing", "inline", "lower", "other", "total")
    print(f"{'piece (self CPU seconds, cold)':58s}" + "".join(f"{c:>8s}" for c in cols))
    rows = sorted(table.items(), key=lambda kv: -kv[1]["total"])
    for func, row in rows[:top]:
        name = func.replace("robots_nash.", "")
        print(f"{name:58s}{int(row['n']):8d}" + "".join(f"{row[c]:8.2f}" for c in cols[1:]))
        if show_sigs and row["n"] > 1:
            for s in sorted(sigs[func]):
                print(f"    {s[:150]}")
    rest = rows[top:]
    if rest:
        print(f"{f'({len(rest)} more)':58s}{int(sum(r['n'] for _, r in rest)):8d}"
              + "".join(f"{sum(r[c] for _, r in rest):8.2f}" for c in cols[1:]))
    print(f"{'all compiled pieces':58s}{int(sum(r['n'] for r in table.values())):8d}"
          + "".join(f"{sum(r[c] for r in table.values()):8.2f}" for c in cols[1:]))
    print(f"the run in the CLI: {in_cli:.1f} s CPU; the child process: {wall:.1f} s wall")
    print(f"numba cache index files written: {int(cached)}")
    if sigs.get("(not cacheable)"):
        print("numba could not cache: " + ", ".join(sorted(sigs["(not cacheable)"])))


def main(argv: list[str] | None = None) -> int:
    """Print the per-piece table and the cold / warm walls."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--pieces-only", action="store_true")
    parser.add_argument("--wall-only", action="store_true")
    parser.add_argument("--top", type=int, default=25, help="rows of the table (the rest summed)")
    parser.add_argument("--signatures", action="store_true", help="list the argument types of each specialisation")
    parser.add_argument("--json", help="also write the numbers to this file")
    parser.add_argument("--tree", type=Path, default=ROOT, help="measure the package of this tree (another checkout)")
    parser.add_argument("--scenario", default=RUN[0],
                        help=f"the scenario file to run (relative to the tree; default {RUN[0]})")
    parser.add_argument("extra", nargs="*", help="after --: more arguments of `robots_nash run`")
    args = parser.parse_args(argv)
    TREE[0] = args.tree.resolve()
    run = [args.scenario, *RUN[1:], *args.extra]
    print(f"NUMBA_OPT: {os.environ.get('NUMBA_OPT', 'default')}; tree: {TREE[0]}; run: robots_nash run "
          + " ".join(Path(a).name if a.endswith('.toml') else a for a in run))
    result: dict = {}
    if not args.wall_only:
        table, sigs, in_cli, wall = measure_pieces(run)
        _print_pieces(table, sigs, in_cli, wall, args.top, args.signatures)
        result["pieces"] = {k: dict(v) for k, v in table.items()}
    if not args.pieces_only:
        walls = measure_wall(run)
        load = os.getloadavg()[0]
        print(f"cold first run: {walls['cold_wall_s']:.1f} s wall, {walls['cold_user_s']:.1f} s CPU user; "
              f"warm: {walls['warm_wall_s']:.1f} s wall, {walls['warm_user_s']:.1f} s CPU user "
              f"(load average {load:.1f} on {os.cpu_count()} cores)")
        result["wall"] = walls
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

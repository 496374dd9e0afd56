"""``robots-nash --import MODULE``: the user's own kinds, registered before the command line is built.

A module of the user's registers its game, scheme, graph or plant when imported
(:mod:`robots_nash.model.registry`); the command line imports it first, so that its names are
choices of the scenario schema, of ``compare --schemes`` and of the viewer's scheme cycle.
``MODULE`` is a module name importable from the current directory (``mygame``,
``mylab.games``) or the path of a Python file (``mygame.py``, ``../lab/mygame.py``).
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path

from .commands.common import InputError

__all__ = ["FLAG", "import_plugins", "requested"]

#: The option, on the command and on every sub-command (repeatable).
FLAG = "--import"


def requested(argv: Sequence[str]) -> list[str]:
    """The modules ``argv`` asks for with :data:`FLAG` (before or after the sub-command), in order."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument(FLAG, dest="imports", action="append", default=[])
    known, _ = pre.parse_known_args(list(argv))
    return known.imports


def import_plugins(specs: Sequence[str]) -> list[str]:
    """Import each module or file of ``specs``; returns the names they were imported under.

    Raises
    ------
    InputError
        A module that cannot be found, a path that is not a Python file, or a module that raised
        while it was imported (named with the exception and the line of the user's file it came from).
    """
    return [_import_one(spec) for spec in specs]


def _import_one(spec: str) -> str:
    if spec.endswith(".py") or os.sep in spec or "/" in spec:
        return _import_file(Path(spec), spec)
    if os.getcwd() not in sys.path and "" not in sys.path:  # as `python -m` does: the current directory first
        sys.path.insert(0, os.getcwd())
    try:
        importlib.import_module(spec)
    except ModuleNotFoundError as exc:
        if exc.name is not None and spec.split(".")[0] == exc.name.split(".")[0]:
            raise InputError(f"{FLAG}: expected a module importable from {os.getcwd()} or a .py file, got {spec!r} "
                             f"(no module named {exc.name!r})") from None
        raise InputError(_raised(spec, exc)) from None
    except Exception as exc:
        raise InputError(_raised(spec, exc)) from None
    return spec


def _import_file(path: Path, spec: str) -> str:
    if not path.is_file() or path.suffix != ".py":
        raise InputError(f"{FLAG}: expected a Python file (.py) or a module name, got {spec!r} "
                         f"({'no such file' if not path.exists() else 'not a .py file'})")
    name = path.stem
    module_spec = importlib.util.spec_from_file_location(name, path.resolve())
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[name] = module  # importable by its name afterwards (pickled by the sweep's workers)
    try:
        module_spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise InputError(_raised(spec, exc)) from None
    return name


def _raised(spec: str, exc: BaseException) -> str:
    """``--import mygame: importing it raised ValueError: ... (mygame.py:12)``: the last line of the
    traceback that is the user's, not this package's or Python's."""
    frames = traceback.extract_tb(exc.__traceback__)
    here = Path(__file__).resolve().parents[1]
    own = [f for f in frames if not Path(f.filename).resolve().is_relative_to(here) and "<frozen" not in f.filename]
    where = f" ({own[-1].filename}:{own[-1].lineno})" if own else ""
    return f"{FLAG} {spec}: importing it raised {type(exc).__name__}: {exc}{where}"

"""What every compiled form shares: the numba decorator and the override check.

Games, schemes and plants carry their own compiled form (``compiled_form()``, a NamedTuple
of arrays and numbers the one loop in :mod:`robots_nash.sim` reads). A subclass that
overrides the Python method a form replaces must not inherit the form silently:
:func:`overridden` finds such overrides, and the class then returns no form, so the loop
calls the Python method through its hook instead.
"""
from __future__ import annotations

import functools
import hashlib
import re
from collections.abc import Callable, Iterable
from pathlib import Path

try:  # numba is a dependency; without it nothing compiled can run (the error says why)
    import numba
    NUMBA_ERROR = ""
except Exception as exc:  # pragma: no cover - exercised only without numba
    numba = None
    NUMBA_ERROR = f"{type(exc).__name__}: {exc}"

__all__ = ["COMPILED_PACKAGES", "NUMBA_ERROR", "clear_stale_caches", "compiled_sources", "njit", "njit_callee",
           "njit_inline",
           "overridden", "sources_digest"]


#: The subpackages whose sources are compiled (njit functions, and what they inline or call).
COMPILED_PACKAGES = ("model", "sim", "env")
_STAMP = "robots_nash_sources.sha256"


_RELATIVE = re.compile(r"^\s*from\s+(\.+)([\w.]*)\s+import\s+(.+)$", re.M)


def compiled_sources(root: Path | None = None) -> list[Path]:
    """The source files compiled code depends on: those of :data:`COMPILED_PACKAGES` that use
    ``njit``, and the package's modules they import (the constants and forms compiled code reads).

    A module that no compiled code imports (the theory, the NE solver) can change without
    invalidating the machine code.
    """
    root = Path(__file__).resolve().parents[1] if root is None else Path(root)
    files = [p for sub in COMPILED_PACKAGES for p in sorted((root / sub).rglob("*.py"))]
    keep = {p for p in files if "njit" in p.read_text(encoding="utf-8", errors="replace")}
    for path in sorted(keep):
        for dots, module, names in _RELATIVE.findall(path.read_text(encoding="utf-8", errors="replace")):
            base = path.parent
            for _ in range(len(dots) - 1):
                base = base.parent
            target = base.joinpath(*module.split(".")) if module else base
            candidates = [target.with_suffix(".py"), target / "__init__.py"]
            if not module:  # ``from . import phases``
                candidates += [base / f"{n.strip()}.py" for n in names.strip("()").split(",")]
            keep.update(c for c in candidates if c.is_file() and c.resolve().is_relative_to(root.resolve()))
    return sorted(keep)


def sources_digest(root: Path | None = None) -> str:
    """SHA-256 of the files of :func:`compiled_sources` (paths and bytes, sorted)."""
    root = Path(__file__).resolve().parents[1] if root is None else Path(root)
    h = hashlib.sha256()
    for path in compiled_sources(root):
        h.update(f"{path.relative_to(root).as_posix()}\0".encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def clear_stale_caches(root: Path | None = None) -> bool:
    """Delete numba's cached machine code when any compiled source changed; True if it did.

    numba checks a cached function against its own file only, but the loop's driver
    (``sim/loop.py``) carries the machine code of every phase it calls (``sim/phases/``) and of
    the forms they read, so an edit or an upgrade of those would leave a stale ``advance`` in
    ``__pycache__`` (seen: wrong code, and a segfault). A digest of all compiled sources is kept
    beside the caches; when it differs, every ``*.nbi`` / ``*.nbc`` of :data:`COMPILED_PACKAGES`
    is removed and compiled anew. A read-only installation is left alone.
    """
    root = Path(__file__).resolve().parents[1] if root is None else Path(root)
    stamp = root / "sim" / "__pycache__" / _STAMP
    digest = sources_digest(root)
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    try:
        for sub in COMPILED_PACKAGES:
            for path in (root / sub).rglob("__pycache__/*.nb[ic]"):
                path.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:  # pragma: no cover - a read-only installation
        return False
    return True


def _jit(f: Callable, **options) -> Callable:
    """``numba.njit(**options)`` with IEEE float semantics (as numpy) and the machine code cached in
    ``__pycache__`` when a writable cache location exists (otherwise compiled once per process)."""
    if numba is None:  # pragma: no cover
        raise ImportError(f"robots_nash needs numba for its simulation loop ({NUMBA_ERROR})")
    options.update(nogil=True, fastmath=False, error_model="numpy")
    try:
        return numba.njit(cache=True, **options)(f)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return numba.njit(cache=False, **options)(f)


def njit(f: Callable) -> Callable:
    """``numba.njit`` with IEEE float semantics (as numpy) and the machine code cached in
    ``__pycache__`` when a writable cache location exists (otherwise compiled once per process)."""
    return _jit(f)


def njit_callee(f: Callable) -> Callable:
    """:func:`njit` for a function that only compiled code calls: numba builds no Python entry for it.

    numba compiles a CPython wrapper (and a C-callable one) for every njit function it compiles, to
    unbox each argument from Python objects. For a phase that takes the loop's NamedTuples of arrays
    that wrapper is most of what the function costs to compile cold (measured: 1.5 s of 3.7 s for a
    function of three 40-array NamedTuples), and the loop never calls it from Python. The machine
    code of the function itself is the same. Called from Python, it raises :class:`TypeError` (numba
    would enter code that has no Python entry).
    """
    dispatcher = _jit(f, no_cpython_wrapper=True, no_cfunc_wrapper=True)
    dispatcher.__class__ = _callee_only(type(dispatcher))
    return dispatcher


@functools.cache
def _callee_only(base: type) -> type:
    """A subclass of numba's dispatcher class whose Python call raises instead of entering machine code."""
    def __call__(self, *args, **kwargs):
        raise TypeError(f"{self.py_func.__module__}.{self.py_func.__qualname__} is compiled code "
                        "without a Python entry: call it from an njit function")
    return type("CalleeOnlyDispatcher", (base,), {"__call__": __call__})


def njit_inline(f: Callable) -> Callable:
    """:func:`njit`, inlined into every compiled caller (numba's ``inline="always"``).

    For the small per-agent and per-element helpers of the loop: a call that LLVM does not
    inline passes every array of its arguments and costs about as much as the helper's own
    work at small N (measured: the kink selection of 5 agents took 490 ns called, 43 ns inlined).
    Inlining happens on numba's IR and changes no floating-point operation.
    """
    return _jit(f, inline="always")


def overridden(obj: object, owner: type, names: Iterable[str]) -> str | None:
    """The first of ``names`` that ``type(obj)`` defines anew below ``owner``, or None.

    Parameters
    ----------
    obj : object
        An instance of ``owner`` or of a subclass.
    owner : type
        The class whose compiled form implements ``names``.
    names : iterable of str
        Methods the compiled form replaces.
    """
    for name in names:
        here = next((c for c in type(obj).__mro__ if name in vars(c)), None)
        if here is not None and here is not owner and issubclass(here, owner):
            return name
    return None


clear_stale_caches()

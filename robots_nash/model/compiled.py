"""What every compiled form shares: the numba decorator and the override check.

Games, schemes and plants carry their own compiled form (``compiled_form()``, a NamedTuple
of arrays and numbers the one loop in :mod:`robots_nash.sim` reads). A subclass that
overrides the Python method a form replaces must not inherit the form silently:
:func:`overridden` finds such overrides, and the class then returns no form, so the loop
calls the Python method through its hook instead.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable

try:  # numba is a dependency; without it nothing compiled can run (the error says why)
    import numba
    NUMBA_ERROR = ""
except Exception as exc:  # pragma: no cover - exercised only without numba
    numba = None
    NUMBA_ERROR = f"{type(exc).__name__}: {exc}"

__all__ = ["NUMBA_ERROR", "njit", "njit_inline", "overridden"]


def njit(f: Callable) -> Callable:
    """``numba.njit`` with IEEE float semantics (as numpy) and the machine code cached in
    ``__pycache__`` when a writable cache location exists (otherwise compiled once per process)."""
    if numba is None:  # pragma: no cover
        raise ImportError(f"robots_nash needs numba for its simulation loop ({NUMBA_ERROR})")
    try:
        return numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")(f)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return numba.njit(cache=False, nogil=True, fastmath=False, error_model="numpy")(f)


def njit_inline(f: Callable) -> Callable:
    """:func:`njit`, inlined into every compiled caller (numba's ``inline="always"``).

    For the small per-agent and per-element helpers of the loop: a call that LLVM does not
    inline passes every array of its arguments and costs about as much as the helper's own
    work at small N (measured: the kink selection of 5 agents took 490 ns called, 43 ns inlined).
    Inlining happens on numba's IR and changes no floating-point operation.
    """
    if numba is None:  # pragma: no cover
        raise ImportError(f"robots_nash needs numba for its simulation loop ({NUMBA_ERROR})")
    try:
        return numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy", inline="always")(f)
    except RuntimeError:
        return numba.njit(cache=False, nogil=True, fastmath=False, error_model="numpy", inline="always")(f)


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

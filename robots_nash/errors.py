"""Exceptions raised by robots_nash.

Every error names what was wrong, what was expected and what came in, so that a
scenario author can fix the input without reading a traceback.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["AssumptionError", "DivergenceError", "ParameterError", "PlantUnavailable", "RobotsNashError",
           "check_array", "check_int", "check_nonnegative", "check_positive"]


class RobotsNashError(Exception):
    """Base class of every error this package raises on purpose.

    Every subclass survives :mod:`pickle` (a process pool, Dask, Ray) whatever its
    ``__init__`` takes: same type, same ``args`` (hence the same ``str``) and the same
    attributes. The default pickling of an exception calls ``cls(*self.args)``, which fails
    or builds a different error for a class whose ``__init__`` takes other arguments than
    its message; :meth:`__reduce__` rebuilds the instance without calling ``__init__``.
    """

    def __reduce__(self):
        return _rebuild_error, (type(self), self.args, dict(self.__dict__))


def _rebuild_error(cls: type, args: tuple, state: dict) -> BaseException:
    """The inverse of :meth:`RobotsNashError.__reduce__` (top-level so that pickle finds it)."""
    exc = cls.__new__(cls, *args)
    # the built-in base's own __init__ sets args and its C-level fields (OSError's errno, strerror)
    builtin = next(c for c in cls.__mro__ if c.__module__ == "builtins")
    builtin.__init__(exc, *args)
    exc.__dict__.update(state)
    return exc


class ParameterError(RobotsNashError, ValueError):
    """A parameter is outside its accepted range or has the wrong shape.

    Parameters
    ----------
    name : str
        The parameter's name as the paper / the API spells it (``"k"``, ``"alpha"``...).
    expected : str
        What is accepted (``"> 0"``, ``"shape (5, 1)"``).
    got : object
        What came in.
    """

    def __init__(self, name: str, expected: str, got: object):
        self.name, self.expected, self.got = name, expected, got
        super().__init__(f"{name}: expected {expected}, got {got!r}")


class PlantUnavailable(RobotsNashError, RuntimeError):
    """A registered plant cannot be built here (its simulator does not import).

    Parameters
    ----------
    expected : str
        What the plant needs (``"a MuJoCo that imports"``).
    got : str
        What happened (``"import mujoco failed"``); ``__cause__`` is the original error.
    """

    def __init__(self, expected: str, got: str):
        self.expected, self.got = expected, got
        super().__init__(f"expected {expected}, got: {got}")


class AssumptionError(RobotsNashError, ValueError):
    """The input violates one of the paper's assumptions (e.g. Assumption 3: connected graph)."""


class DivergenceError(RobotsNashError, ArithmeticError):
    """The simulated state became non-finite or left the sane bound.

    Attributes
    ----------
    time_s : float
        Simulated time (s) at which the divergence was detected.
    step : int
        Index of the step that produced the bad state.
    last_state : dict[str, numpy.ndarray]
        The last finite state (``x`` (N, n), ``v`` (N, n), ``estimates`` (N, N, n)).
    record : object or None
        The partial run record up to ``time_s`` when the simulator could build one.
    """

    def __init__(self, message: str, time_s: float, step: int,
                 last_state: dict[str, np.ndarray], record: object | None = None):
        self.time_s, self.step, self.last_state, self.record = time_s, step, last_state, record
        super().__init__(message)


# ---- the one set of argument validators (every layer raises the same messages) ----------------------
def _number(name: str, value, what: str) -> float:
    if isinstance(value, (str, bytes, bool)):
        raise ParameterError(name, f"a number {what}", value)
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, f"a number {what}", value) from None


def check_positive(name: str, value, what: str = "> 0") -> float:
    """``value`` as a float if it is a finite number > 0, else :class:`ParameterError` naming ``name``."""
    f = _number(name, value, what)
    if not (math.isfinite(f) and f > 0):
        raise ParameterError(name, f"a finite number {what}", value)
    return f


def check_nonnegative(name: str, value) -> float:
    """``value`` as a float if it is a finite number >= 0, else :class:`ParameterError`."""
    f = _number(name, value, ">= 0")
    if not (math.isfinite(f) and f >= 0):
        raise ParameterError(name, "a finite number >= 0", value)
    return f


def check_int(name: str, value, lo: int) -> int:
    """``value`` as an int if it is an integer (not a bool) >= ``lo``, else :class:`ParameterError`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise ParameterError(name, f"an integer >= {lo}", value)
    return int(value)


def check_array(name: str, value, shape: tuple[int, ...] | None = None, *, finite: bool = True) -> np.ndarray:
    """``value`` as a float array if it holds real numbers (not strings, bools or complex numbers)
    of ``shape`` (any shape when None), all finite when ``finite``; else :class:`ParameterError`
    naming ``name`` and saying what came in."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):  # ragged nested sequences
        raise ParameterError(name, _array_text(shape, finite), value) from None
    if arr.dtype.kind not in "iuf":
        got = value if arr.ndim == 0 or arr.dtype.kind == "O" else f"an array of {arr.dtype.name}"
        raise ParameterError(name, _array_text(shape, finite), got)
    if shape is not None and arr.shape != tuple(shape):
        raise ParameterError(name, _array_text(shape, finite), f"an array of shape {arr.shape}")
    arr = arr.astype(float, copy=False)
    if finite and not np.all(np.isfinite(arr)):
        raise ParameterError(name, _array_text(shape, finite), "nan or inf entries")
    return arr


def _array_text(shape: tuple[int, ...] | None, finite: bool) -> str:
    what = "finite real numbers" if finite else "real numbers"
    return f"{what} of shape {tuple(shape)}" if shape is not None else what

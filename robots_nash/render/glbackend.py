"""Pick an OpenGL backend for MuJoCo's off-screen renderer, and explain when there is none.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported, so
:func:`choose_backend` must run before that import (the CLI calls it first thing). This
module never imports ``mujoco`` at import time; only :func:`gl_status` does, on request.

What happens with each setting (mujoco 4.0.1, PyOpenGL 4.0.0 on Linux; each row is built
and checked by a test, the hidden libraries by empty files of their names first on
``LD_LIBRARY_PATH``):

======================================  =================================================
``MUJOCO_GL``                            effect
======================================  =================================================
``egl``, libEGL + a Mesa/GPU driver      works (headless, software or GPU)
``egl``, libEGL missing / not loadable   import works; creating a context raises
                                         ImportError ("PyOpenGL found no EGL library")
``egl``, libEGL but no EGL driver        import works; creating a context raises
                                         ImportError ("Cannot initialize a EGL device
                                         display")
``osmesa``, libOSMesa                    works (headless, software)
``osmesa`` without libOSMesa             import works; creating a context raises
                                         NullFunctionError (``OSMesaCreateContextExt``)
unset / ``glfw`` without a display       import works; creating a renderer raises
                                         ``mujoco.FatalError`` ("an OpenGL platform
                                         library has not been loaded")
``disable`` (``off``, ``0``...)          import works; no renderer (AttributeError)
anything else                            ``import mujoco`` raises RuntimeError
                                         ("invalid value for environment variable")
``PYOPENGL_PLATFORM`` != ``MUJOCO_GL``   import works; the context raises ImportError
======================================  =================================================

So only an invalid ``MUJOCO_GL`` breaks *every* use of MuJoCo (physics too); every other
row only takes the off-screen renderer away. (With PyOpenGL < 4 a backend whose library
is missing also made ``import mujoco`` fail, with an AttributeError from PyOpenGL; nothing
here relies on either behaviour.) :func:`backend_problem` predicts these cases without
importing mujoco; :func:`gl_status` tries a real context.
"""
from __future__ import annotations

import os
import sys
import warnings
from collections.abc import MutableMapping

__all__ = ["FIX", "HEADLESS", "backend_problem", "choose_backend", "gl_status", "imported_backend",
           "library_loadable", "note_failure"]

#: Headless backends in order of preference, with the shared libraries each one loads.
HEADLESS = ("egl", "osmesa")
_LIBS = {"egl": ("EGL", ("libEGL.so.1", "libEGL.so")),
         "osmesa": ("OSMesa", ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"))}
_DISABLED = ("disable", "disabled", "off", "false", "0")
_VALID = ("", "enable", "enabled", "on", "true", "1", "glfw", "glx", "egl", "osmesa", "wgl",
          "cgl") + _DISABLED
FIX = ("install a headless OpenGL library (Debian/Ubuntu: `apt-get install libegl1 "
       "libegl-mesa0` for EGL, or `apt-get install libosmesa6` for OSMesa) or set MUJOCO_GL "
       "to a backend that works on this machine (egl, osmesa, or glfw with a display)")

_status: tuple[bool, str] | None = None  # final answer of gl_status for this process


def library_loadable(backend: str) -> bool:
    """True if the shared library ``backend`` ("egl" or "osmesa") needs can be loaded.

    Finding the file is not enough (the linker cache can list a library that no longer
    loads), so each soname is actually opened, with the dynamic loader that numba's llvmlite
    wraps (``dlopen`` with the usual search path: ``LD_LIBRARY_PATH``, the cache, the defaults).
    """
    if backend not in _LIBS:
        return False
    from llvmlite import binding  # numba's own dependency: dlopen without ctypes

    for name in _LIBS[backend][1]:
        try:
            binding.load_library_permanently(name)
            return True
        except RuntimeError:
            continue
    return False


def imported_backend() -> str | None:
    """The ``MUJOCO_GL`` value mujoco was imported with, if it already is (else None)."""
    gl_context = sys.modules.get("mujoco.rendering.classic.gl_context")
    if gl_context is not None:
        return getattr(gl_context, "_MUJOCO_GL", None) or None
    return None


def choose_backend(environ: MutableMapping[str, str] = os.environ) -> str | None:
    """Choose ``MUJOCO_GL`` before ``mujoco`` is imported; returns the backend (or None).

    * A non-empty ``MUJOCO_GL`` set by the user is respected and returned (lower-cased,
      stripped) unchanged, even if it cannot work; :func:`backend_problem` /
      :func:`gl_status` explain why it would not.
    * Else ``"egl"`` if libEGL can be loaded, else ``"osmesa"`` if libOSMesa can (when
      ``PYOPENGL_PLATFORM`` is set, only the backend it names is considered, since MuJoCo
      refuses a mismatch); the choice is written to ``environ["MUJOCO_GL"]``.
    * Else nothing is set and None is returned: MuJoCo then uses its default (GLFW), which
      works on a desktop with a display; headless, rendering is unavailable.

    If ``mujoco`` was already imported, changing the variable would have no effect: nothing
    is written and the value mujoco was imported with is returned (None for its default).
    """
    if "mujoco" in sys.modules and environ is os.environ:
        return imported_backend()
    current = environ.get("MUJOCO_GL", "").strip().lower()
    if current:
        return current
    pyopengl = environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    for backend in HEADLESS:
        if pyopengl and pyopengl != backend:
            continue
        if library_loadable(backend):
            environ["MUJOCO_GL"] = backend
            return backend
    return None


def backend_problem(environ: MutableMapping[str, str] = os.environ) -> str | None:
    """Why ``import mujoco`` or its renderer would fail with this environment, or None.

    Does not import mujoco. Detects an invalid ``MUJOCO_GL`` (the only case where
    ``import mujoco`` itself fails with PyOpenGL 4), a backend whose library does not load,
    ``MUJOCO_GL`` disabling GL, and a ``PYOPENGL_PLATFORM`` that contradicts ``MUJOCO_GL``.
    None does not guarantee a working context (e.g. no display for GLFW, no EGL driver):
    :func:`gl_status` tries one.
    """
    value = environ.get("MUJOCO_GL", "").strip().lower()
    if value not in _VALID:
        return (f"MUJOCO_GL={value!r} is not a valid value (expected egl, osmesa, glfw or "
                f"unset); `import mujoco` fails with it; unset it or {_fix()}")
    if value in _DISABLED:
        return f"MUJOCO_GL={value!r} disables OpenGL rendering; unset it or set MUJOCO_GL=egl"
    if value in _LIBS and not library_loadable(value):
        lib = "libEGL" if value == "egl" else "libOSMesa"
        return (f"MUJOCO_GL={value} but {lib} cannot be loaded, so no OpenGL context can be "
                f"made (with PyOpenGL < 4 `import mujoco` fails too); {_fix(value)}")
    pyopengl = environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    if value in _LIBS and pyopengl and pyopengl != value:
        return (f"MUJOCO_GL={value} contradicts PYOPENGL_PLATFORM={pyopengl}; unset "
                f"PYOPENGL_PLATFORM or make both the same")
    return None


def gl_status(refresh: bool = False) -> tuple[bool, str]:
    """Try to create a tiny MuJoCo renderer (an OpenGL context) in this thread.

    Imports mujoco if needed (call :func:`choose_backend` before the first import).

    Returns
    -------
    (ok, reason) : tuple[bool, str]
        ``ok`` True when off-screen rendering works; ``reason`` names the backend in use, or
        says why none works and how to fix it.

    Notes
    -----
    Once mujoco was imported or a context was tried, the answer is final for the process
    and cached: after a failed ``mjr_makeContext`` (e.g. GLFW without a display) a second
    attempt *aborts the process* (libc++abi "recursive initialization", mujoco 4.0.1), so a
    failure is never retried, even with ``refresh=True``; a success is re-checked on
    ``refresh=True``. Before that, a predicted problem (:func:`backend_problem`) is
    reported without touching mujoco and not cached.
    """
    global _status
    if _status is not None and (not refresh or not _status[0]):
        return _status
    ok, reason, final = _probe()
    if final:
        _status = (ok, reason)
    return ok, reason


def note_failure(reason: str) -> None:
    """Record that creating a context failed elsewhere: :func:`gl_status` will not retry."""
    global _status
    _status = (False, reason)


def _fix(current: str = "") -> str:
    """How to get a working backend: name one that loads here, else what to install."""
    usable = [b for b in HEADLESS if b != current and library_loadable(b)]
    if usable:
        return (f"set MUJOCO_GL={usable[0]} before mujoco is first imported (its library "
                f"loads on this machine; robots_nash.render.glbackend.choose_backend() does that)")
    return FIX


def _describe(backend: str) -> str:
    return {"egl": "EGL (headless)", "osmesa": "OSMesa (headless, software)",
            "": "GLFW (MuJoCo's default; needs a display)",
            "glfw": "GLFW (needs a display)"}.get(backend, backend)


def _probe() -> tuple[bool, str, bool]:
    """(ok, reason, final): final once mujoco was imported (or its import failed)."""
    imported = "mujoco" in sys.modules and "mujoco.rendering.classic.gl_context" in sys.modules
    backend = (imported_backend() if imported
               else os.environ.get("MUJOCO_GL", "").strip().lower()) or ""
    label = f"MUJOCO_GL={backend}" if backend else "MUJOCO_GL unset"
    if not imported:
        problem = backend_problem()
        if problem is not None:
            return False, f"no OpenGL context: {problem}", False
    try:
        import mujoco
    except Exception as exc:  # RuntimeError (invalid MUJOCO_GL), see the module doc
        return False, (f"no OpenGL context: `import mujoco` failed with {label} "
                       f"({type(exc).__name__}: {exc}); {_fix(backend)}"), True
    try:
        with warnings.catch_warnings():  # GLFW warns (DISPLAY missing) before it fails
            warnings.simplefilter("ignore")
            _tiny_render(mujoco)
    except Exception as exc:  # FatalError, ImportError, AttributeError...
        hint = _fix(backend)
        no_display = "DISPLAY" not in os.environ and "WAYLAND_DISPLAY" not in os.environ
        if backend in ("", "glfw") and no_display:
            hint = "no display for GLFW; " + hint
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return (False, f"no OpenGL context with {label} ({type(exc).__name__}: {msg}); {hint}",
                True)
    return True, f"OpenGL off-screen rendering works with {_describe(backend)}", True


def _tiny_render(mujoco) -> None:
    """Create a 16 x 16 renderer, render one frame, free it (raises if there is no GL)."""
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><visual><global offwidth='16' offheight='16'/></visual>"
        "<worldbody><geom size='1'/></worldbody></mujoco>")
    renderer = mujoco.Renderer(model, 16, 16)
    try:
        renderer.update_scene(mujoco.MjData(model))
        renderer.render()
    finally:
        renderer.close()

"""robots_nash: distributed Nash-equilibrium seeking robots with discrete-time communication.

Importing the package never imports MuJoCo or creates a GL context. On a machine without a
display it sets ``MUJOCO_GL`` to a working headless backend (EGL, else OSMesa) *unless the
user set it*, because MuJoCo reads that variable once, at its first import
(:func:`robots_nash.glbackend.choose_backend`).
"""
import os as _os

from .glbackend import choose_backend as _choose_backend

if not (_os.environ.get("DISPLAY") or _os.environ.get("WAYLAND_DISPLAY")):
    _choose_backend()

__version__ = "0.1.0"

"""The overlay geoms that both the video and the live viewer draw, through MuJoCo's public API.

What is drawn over the robot scene, per frame:

* a fading trail behind each robot (flat ribbons whose alpha decays with age);
* the graph's communication edges (thin grey ribbons between robots): a fixed graph's edges,
  or, for a graph that changes during the run, the edges current at the frame (a link that
  has just formed is drawn in ``LINK_NEW_RGB``, fading to grey over ``LINK_NEW_S`` s of video);
* a flash on each robot when it broadcasts (a flat disc around it that grows and fades), or, for
  schemes that broadcast at every step (the continuous scheme), a steady subtle glow.

The NE ghosts (``ne_i``, geom group 1) and the coverage targets (``target_j``, group 2) are
static geoms of the robot scene itself (:func:`robots_nash.physics.scene.build_scene`), so the
video and the viewer draw them with the robots; :class:`Overlay` draws everything that moves.

How it is drawn (public API only, no address arithmetic on MuJoCo structs): :class:`Overlay`
builds a small MuJoCo model of its own with :class:`mujoco.MjSpec`, one mocap body with one
named geom per overlay element (``edge_e``, ``trail_i_j``, ``flash_i``), never stepped. The
``edge_e`` geoms are *slots*: each frame may name its own edges (:attr:`OverlayFrame.edges`),
drawn in the first slots, the other slots hidden. Each
frame, :meth:`Overlay.geoms` turns an :class:`OverlayFrame` (a small per-frame state: time,
robot positions, recent trail points, flash intensities) into poses, sizes and colours for all
of them at once (numpy); :meth:`Overlay.draw` stores those in ``data.mocap_pos`` /
``data.mocap_quat`` / ``model.geom_size`` / ``model.geom_rgba``, runs ``mj_kinematics`` on the
overlay model and appends its visible geoms (alpha > 0) to *any* :class:`mujoco.MjvScene` with
one ``mujoco.mjv_addGeoms`` call: the off-screen renderer's scene after ``mjv_updateScene``
(the video) or the passive viewer's ``user_scn`` (``robots-nash watch``).

Where the per-frame state comes from:

* a finished :class:`~robots_nash.sim.record.RunRecord`: :class:`Plan` precomputes every frame
  of a video (poses, trail grid, flash intensities, counts, errors, and for a changing graph the
  record's :class:`~robots_nash.sim.record.TopologyLog` segment current at each frame) before
  the first frame;
* a live :class:`~robots_nash.sim.simulation.Simulation`: :class:`LiveTrail` keeps a ring buffer
  of recent positions on the same time grid and the start time of each robot's newest broadcast;
  the viewer reads ``sim.current_edges`` once per frame and :class:`LinkAges` dates the links
  that formed since the frame before.

Geoms are lit like the robots (the scene's headlight and sun); their colours are divided by
the light an upward face receives (:func:`top_light_gain`), so a ribbon seen from above shows
its robot's colour. Nothing here creates a GL context; ``mujoco`` is imported only when an
:class:`Overlay` is built.

This module gathers the overlay's names; they live in :mod:`robots_nash.render.shapes` (the
overlay model and its geoms), :mod:`robots_nash.render.plan` (from a record) and
:mod:`robots_nash.render.live` (from a live simulation).
"""
from __future__ import annotations

from .live import LinkAges, LiveTrail
from .plan import Plan
from .shapes import (
                     EDGE_RGBA,
                     EDGE_WIDTH,
                     FLASH_RGB,
                     GLOW_ALPHA,
                     LINK_NEW_RGB,
                     LINK_NEW_S,
                     MAX_TRAIL_GEOMS,
                     SAFETY_ACTIVE_RGBA,
                     SAFETY_IDLE_ALPHA,
                     TEXT_LABELS,
                     TRAIL_ALPHA,
                     TRAIL_SEGMENTS,
                     TRAIL_WIDTH,
                     Overlay,
                     OverlayFrame,
                     OverlayGeoms,
                     top_light_gain,
                     trail_segments,
)

__all__ = ["EDGE_RGBA", "EDGE_WIDTH", "FLASH_RGB", "GLOW_ALPHA", "LINK_NEW_RGB", "LINK_NEW_S", "LinkAges",
           "LiveTrail", "MAX_TRAIL_GEOMS", "Overlay",
           "OverlayFrame", "OverlayGeoms", "Plan", "SAFETY_ACTIVE_RGBA", "SAFETY_IDLE_ALPHA", "TEXT_LABELS",
           "TRAIL_ALPHA", "TRAIL_SEGMENTS", "TRAIL_WIDTH", "top_light_gain", "trail_segments"]

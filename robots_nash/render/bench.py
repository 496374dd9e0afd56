"""Pieces of the render benchmark (:func:`robots_nash.render.video.benchmark_render`): a synthetic
moving record and the frames/s of MuJoCo's bare ``Renderer`` on it."""
from __future__ import annotations

import time

import numpy as np

from ..sim.record import EventLog, RunRecord
from .errors import VideoUnavailable
from .frames import fixed_camera, pose, require_gl

__all__ = ["bare_fps", "synthetic_record"]


def synthetic_record(N: int, duration: float, dt: float = 0.01) -> RunRecord:
    """A record of ``N`` robots circling about a ring of points for ``duration`` s (steps of ``dt``
    s), with random broadcast events (seeded: the same record every call)."""
    rng = np.random.default_rng(1)
    T = int(round(duration / dt)) + 1
    t = np.arange(T) * dt
    centre = np.column_stack([np.cos(2 * np.pi * np.arange(N) / N),
                              np.sin(2 * np.pi * np.arange(N) / N)]) * 0.5
    phase = rng.uniform(0, 2 * np.pi, N)
    ang = 1.5 * t[:, None] + phase[None, :]
    pos = centre[None] + 0.25 * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    n_ev = max(1, int(3 * N * duration))
    times = np.sort(rng.uniform(0, duration, n_ev))
    agents = rng.integers(0, N, n_ev)
    events = EventLog(n_agents=N, agents=agents, times_s=times, dt_s=dt, n_steps=T - 1)
    errors = np.exp(-t)
    return RunRecord(times_s=t, positions=pos, velocities=np.zeros_like(pos), errors=errors,
                     estimates=np.zeros((1, N, N, 2)), estimate_times_s=np.zeros(1),
                     final_estimates=np.zeros((N, N, 2)), events=events,
                     nash_equilibrium=centre, dt_s=dt)


def bare_fps(mujoco, scene, qpos_frames: np.ndarray, width: int, height: int) -> float:
    """Frames/s of ``Renderer.update_scene`` + ``render(out=...)`` over ``qpos_frames`` (F, N n)."""
    from .glbackend import note_failure

    require_gl()
    model = scene.model
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:
        note_failure(f"no OpenGL context: mujoco.Renderer failed ({exc})")
        raise VideoUnavailable(f"no OpenGL context: mujoco.Renderer failed ({exc})") from exc
    try:
        flags = renderer.scene.flags
        for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_FOG",
                     "mjRND_HAZE"):
            if hasattr(mujoco.mjtRndFlag, flag):
                flags[getattr(mujoco.mjtRndFlag, flag)] = 0
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        cam = fixed_camera(mujoco, scene.camera_ids["top"])
        buf = np.empty((height, width, 3), np.uint8)
        adr = scene.qpos_adr.ravel()
        for k in range(-min(5, len(qpos_frames)), len(qpos_frames)):  # 5 warm-up frames
            if k == 0:
                t0 = time.perf_counter()
            data.qpos[adr] = qpos_frames[max(k, 0)]
            pose(mujoco, model, data)
            renderer.update_scene(data, cam)
            renderer.render(out=buf)
        return len(qpos_frames) / (time.perf_counter() - t0)
    finally:
        renderer.close()

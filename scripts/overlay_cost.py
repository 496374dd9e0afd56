"""CPU time per frame of the video's render loop, bare and with every overlay (README, Performance).

    python scripts/overlay_cost.py N WIDTH HEIGHT FRAMES          # e.g. 5 640 480 150

prints one JSON line: ms of process CPU time per frame (Mesa's render threads included; no
encoder, which a before/after comparison shares) for ``mjv_updateScene`` + ``mjr_render`` +
``mjr_overlay`` + ``mjr_readPixels`` alone ("bare") and with the trails, edges and flashes
("overlays"), three times each. Run it with ``PYTHONPATH`` on a ``git worktree`` of an older
tree to compare: it also drives the overlay writer of releases before the public-API overlays.
"""
import json
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from robots_nash.model import graphs  # noqa: E402
from robots_nash.physics.scene import build_scene  # noqa: E402
from robots_nash.render import overlay as O  # noqa: E402
from robots_nash.render import video as V  # noqa: E402

N, W, H, F = (int(a) for a in sys.argv[1:5])
fps = 30.0
rec = V._synthetic_record(N, duration=(F - 1) / fps)
graph = graphs.ring(N)
scene = build_scene(N, 2, ne_positions=rec.nash_equilibrium, targets=rec.nash_equilibrium + 0.1)
plan = O.Plan(scene, rec, rec.times_s, rec.positions, graph, fps=fps, speed=1.0, trail_s=3.0, flash_s=0.2)
new = hasattr(O, "Overlay")
if new:
    ov = plan.overlay(V._line_m(scene, W, H))
    cap = ov.capacity
else:
    cap = plan.max_overlay
off = V._make_offscreen(mujoco, scene.model, W, H, max_geom=scene.model.ngeom + cap + 64)
data = mujoco.MjData(scene.model)
mujoco.mj_forward(scene.model, data)
cam = V._fixed_camera(mujoco, scene.camera_ids["top"])
off.gl.make_current()
off.drop_invisible_skybox(data, cam)
if not new:
    writer = O.GeomWriter(mujoco, off.scene)
    scratch = O.make_scratch(plan, W)
buf = np.empty((H, W, 3), np.uint8)



def loop(overlays):
    c0, w0 = time.process_time(), time.perf_counter()
    for k in range(plan.n_frames):
        data.qpos[plan.qpos_adr] = plan.qpos[k]
        V._pose(mujoco, scene.model, data)
        off.update(data, cam)
        if overlays:
            if new:
                ov.draw(off.scene, plan.frame(k))
            else:
                O.draw_overlays(writer, plan, k, scratch)
        off.render(buf, plan.text(k))
    return (time.process_time() - c0) / plan.n_frames * 1e3, (time.perf_counter() - w0) / plan.n_frames * 1e3



loop(True)  # warm up
res = {"tree": "new" if new else "old", "N": N, "size": f"{W}x{H}", "geoms": off.scene.ngeom}
for _rep in range(3):
    for name, flag in (("bare", False), ("overlays", True)):
        cpu, wall = loop(flag)
        res.setdefault(name + "_cpu_ms", []).append(round(cpu, 3))
        res.setdefault(name + "_wall_ms", []).append(round(wall, 3))
off.close()
print(json.dumps(res), flush=True)

"""Export frames/s of a video whose graph changes, against the same record drawn with fixed graphs.

    python scripts/topology_draw_cost.py [REPEATS]

One coverage run per case on a proximity graph (ideal plant): N = 8 (the coverage demo,
``scenarios/coverage.toml``, 20 s, radius 0.9 m, drop 0.99 m) and N = 100 (random targets and
starts in a 10 m square, the swarm demo's costs and gains, 10 s, radius 2 m, drop 2.2 m).

Each record is exported with ``write_video`` (layout "view", 640 x 480, 30 fps, trails and
flashes on) three ways:

* *changing*: the record as it is (each frame draws the log's edges current at its time);
* *fixed_t0*: the same record with ``topology = None``, the t = 0 graph in every frame;
* *fixed_most*: the same with the frame edge set that has the most edges (as many ribbons as
  the busiest changing frame).

They alternate ``REPEATS`` times (default 2); the best ``render_fps`` of each is kept. Prints one
JSON line per case, with the bookkeeping alone for each way: ``Plan(...)`` (precompute, s) and
``Overlay.geoms(plan.frame(k))`` per frame (ms of wall time).
"""
import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
import numpy as np  # noqa: E402

from robots_nash.app.config import load_setup  # noqa: E402
from robots_nash.model.communication import make_scheme  # noqa: E402
from robots_nash.model.games import CoverageGame  # noqa: E402
from robots_nash.model.graphs import from_edges  # noqa: E402
from robots_nash.model.nash import solve_nash  # noqa: E402
from robots_nash.model.topology import Proximity  # noqa: E402
from robots_nash.physics.scene import build_scene  # noqa: E402
from robots_nash.render.overlay import Plan  # noqa: E402
from robots_nash.render.video import write_video  # noqa: E402
from robots_nash.sim.simulation import Simulation  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
REPEATS = int(sys.argv[1]) if len(sys.argv) > 1 else 2


def demo_record():
    s = load_setup(ROOT / "scenarios" / "coverage.toml", ["simulation.plant=ideal", "simulation.duration_s=20"])
    s = dataclasses.replace(s, graph=Proximity(s.game.n_agents, 0.9, 0.99))
    return s.run(), s.scene_extras()


def swarm_record(N=100):
    rng = np.random.default_rng(3)
    targets, x0 = rng.uniform(-5, 5, (N, 2)), rng.uniform(-5, 5, (N, 2))
    game = CoverageGame(targets, 2.0, 4.0, 0.05, x0=x0)  # the swarm demo's costs and gains
    ne = solve_nash(game).x
    sim = Simulation(game, Proximity(N, 2.0, 2.2), k=8.0, alpha=1.0, scheme=make_scheme("event", b=0.05, rho=3.0,
                     eta0=1.0), duration_s=10.0, dt_s=0.01, nash_equilibrium=ne, estimates0="true")
    sim.step(10**7)
    return sim.record(), {"ne_positions": ne, "targets": targets}


def measure(name, rec, extras):
    N = rec.n_agents
    scene = build_scene(N, 2, **extras, arena_half_size_m=float(np.abs(rec.positions).max()) + 0.5)
    fixed = dataclasses.replace(rec, topology=None)
    times = np.arange(int(rec.times_s[-1] * 30 + 1e-9) + 1) / 30
    e0 = rec.topology.edges_at(0.0)
    e_max = max((rec.topology.edges_at(t) for t in times), key=len)
    cases = (("changing", rec, None), ("fixed_t0", fixed, from_edges(N, [tuple(e) for e in e0], "t0", connected=False)),
             ("fixed_most", fixed, from_edges(N, [tuple(e) for e in e_max], "most", connected=False)))
    kw = dict(fps=30, speed=1.0, width=640, height=480, layout="view", trail_s=1.0, flash_s=0.2)
    best = dict.fromkeys((c for c, _, _ in cases), 0.0)
    plan_s, frame_ms = {}, {}
    for which, r, g in cases:  # the bookkeeping alone: the plan, then every frame's overlay state and geoms
        t0 = time.perf_counter()
        plan = Plan(scene, r, r.times_s, r.positions, g, fps=30, speed=1.0, trail_s=1.0, flash_s=0.2)
        plan_s[which] = time.perf_counter() - t0
        ov = plan.overlay(0.01)
        t0 = time.perf_counter()
        for k in range(plan.n_frames):
            ov.geoms(plan.frame(k))
        frame_ms[which] = 1e3 * (time.perf_counter() - t0) / plan.n_frames
    frames = 0
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(REPEATS):
            for which, r, g in cases:
                res = write_video(r, Path(tmp) / f"{which}.mp4", graph=g, scene=scene, **kw)
                best[which] = max(best[which], res["render_fps"])
                frames = res["frames"]
    summ = rec.topology.summary()
    print(json.dumps({"case": name, "n_agents": N, "frames": frames, "graph_changes": summ["graph_changes"],
                      "edges_min_max": [summ["min_edges"], summ["max_edges"]], "edges_t0": len(e0),
                      "edges_most": len(e_max),
                      **{f"export_fps_{c}": round(v, 1) for c, v in best.items()},
                      "ratio_changing_over_fixed_t0": round(best["changing"] / best["fixed_t0"], 3),
                      "ratio_changing_over_fixed_most": round(best["changing"] / best["fixed_most"], 3),
                      **{f"plan_s_{c}": round(v, 4) for c, v in plan_s.items()},
                      **{f"overlay_ms_per_frame_{c}": round(v, 3) for c, v in frame_ms.items()}}), flush=True)


if __name__ == "__main__":
    measure("coverage demo, proximity 0.9 m", *demo_record())
    measure("N = 100 coverage, proximity 2 m", *swarm_record())

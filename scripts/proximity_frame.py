"""Make docs/proximity_frame.png: the last frame of the coverage demo on a radio-range graph.

    python scripts/proximity_frame.py [RADIUS_M]      # default 0.8 (drop radius 1.1 x RADIUS_M)

The scenario is ``scenarios/coverage.toml`` on the ideal plant with its ring replaced by a
:class:`~robots_nash.model.topology.Proximity` graph (built in Python: no scenario field needed);
the video is rendered as ``robots-nash run`` does (layout "panel", 1280 x 720) into a temporary
directory and its last frame written to ``docs/proximity_frame.png``.
"""
import dataclasses
import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
import imageio.v3 as iio  # noqa: E402

from robots_nash.app.config import load_setup  # noqa: E402
from robots_nash.model.topology import Proximity  # noqa: E402
from robots_nash.render.video import write_video  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
r = float(sys.argv[1]) if len(sys.argv) > 1 else 0.8
s = load_setup(ROOT / "scenarios" / "coverage.toml", ["simulation.plant=ideal"])
s = dataclasses.replace(s, graph=Proximity(s.game.n_agents, r, 1.1 * r))
rec = s.run()
o = s.scenario.output
caption = (f"coverage on a radio-range graph\nproximity radius {r:g} m, drop {1.1 * r:g} m: links form within "
           f"{r:g} m, break beyond {1.1 * r:g} m")
with tempfile.TemporaryDirectory() as tmp:
    res = write_video(rec, Path(tmp) / "v.mp4", graph=s.graph, plant_options=s.scenario.plant, **s.scene_extras(),
                      fps=o.fps, speed=o.speed, width=o.width, height=o.height, layout="panel", caption=caption,
                      stills=True)
iio.imwrite(ROOT / "docs" / "proximity_frame.png", res["final_frame"])
summary = rec.topology.summary()
print(f"t = 40 s: {len(rec.topology.edges_at(rec.times_s[-1]))} links, error {rec.errors[-1]:.3g}, "
      f"components max {summary['max_components']}, disconnected {summary['disconnected_s']:.2f} s")

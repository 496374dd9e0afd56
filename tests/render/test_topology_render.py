"""A graph that changes during a run is drawn as it is at each frame: the video, the viewer, the env.

Independent checks: the pixels of rendered frames along the segment between two robots' projected
positions (camera ``top``'s own pose, :class:`robots_nash.render.panel.Projector`), a link that the
switching schedule has and then has not; the viewer's edge geoms against ``sim.current_edges`` and
the robots' world positions; the environment's neighbours, link mask and ``received`` rows against
``sim.current_edges`` and the loop's own consensus term.
"""
from robots_nash.render.glbackend import choose_backend, gl_status

choose_backend()  # before anything imports mujoco

import dataclasses  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from robots_nash.app.config import load_setup  # noqa: E402
from robots_nash.model import graphs  # noqa: E402
from robots_nash.model.communication import make_scheme  # noqa: E402
from robots_nash.model.games import CoverageGame  # noqa: E402
from robots_nash.model.topology import Proximity, Switching  # noqa: E402
from robots_nash.render.overlay import EDGE_RGBA, LINK_NEW_RGB, Plan  # noqa: E402
from robots_nash.sim.simulation import Simulation  # noqa: E402

GL_OK, GL_REASON = gl_status()
needs_gl = pytest.mark.skipif(not GL_OK, reason=f"no OpenGL context: {GL_REASON}")
COVERAGE = Path(__file__).resolve().parents[2] / "scenarios" / "coverage.toml"
N = 6


def switching_sim(duration_s=1.3):
    """Six robots parked on their targets on a circle; the graph is a ring for 0.5 s, then a path
    (no link 0-5) for 0.5 s, then the ring again."""
    ang = 2 * np.pi * np.arange(N) / N
    targets = 1.2 * np.column_stack([np.cos(ang), np.sin(ang)])
    game = CoverageGame(targets, 1.0, 1.0, 0.3, x0=targets)
    topo = Switching([graphs.ring(N), graphs.path(N)], [0.5, 0.5])
    return Simulation(game, topo, k=3.0, alpha=3.0, scheme=make_scheme("event"), duration_s=duration_s, dt_s=0.01)


def test_plan_picks_the_segment_of_each_frame_and_dates_new_links():
    sim = switching_sim()
    sim.step(10**6)
    rec = sim.record()
    from robots_nash.physics.scene import build_scene

    scene = build_scene(N, 2)
    plan = Plan(scene, rec, rec.times_s, rec.positions, graphs.complete(N), fps=10, speed=1.0, trail_s=0.0,
                flash_s=0.0, link_s=0.3)
    assert plan.edges.size == 0 and plan.edge_slots == N  # the complete graph given is ignored: the log rules
    for k, t in enumerate(plan.t):
        edges, new = plan.frame_edges(k)
        np.testing.assert_array_equal(edges, rec.topology.edges_at(t))
        assert len(edges) == (N - 1 if 0.5 <= t < 1.0 else N)
        if 1.0 <= t < 1.3:  # link 0-5 formed again at t = 1.0: new, fading over 0.3 s
            q = [tuple(e) for e in edges].index((0, N - 1))
            assert new[q] == pytest.approx(1 - (t - 1.0) / 0.3, abs=1e-9)
            assert np.count_nonzero(new) == 1
        else:
            assert new is None or not np.any(new)
    frame = plan.frame(3)
    np.testing.assert_array_equal(frame.edges, rec.topology.edges_at(plan.t[3]))


def test_plan_edges_match_the_log_of_a_proximity_run(proximity_setup):
    rec = proximity_setup.run(plant="ideal")
    assert rec.topology.graph_changes > 5
    from robots_nash.physics.scene import build_scene

    plan = Plan(build_scene(rec.n_agents, 2), rec, rec.times_s, rec.positions, None, fps=30, speed=0.5,
                trail_s=0.0, flash_s=0.0)
    for k, t in enumerate(plan.t):
        np.testing.assert_array_equal(plan.frame_edges(k)[0], rec.topology.edges_at(t))
    assert plan.edge_slots == max(len(rec.topology.edges_at(t)) for t in plan.t)


def _chord(frame, project, world, i, j):
    """Pixels (K, 3) on the middle half of the segment between robots i and j (3 x 3 darkest)."""
    uv = project(world[[i, j]])
    out = []
    for s in np.linspace(0.3, 0.7, 25):
        c, r = np.rint(uv[0] + s * (uv[1] - uv[0])).astype(int)
        win = frame[r - 1:r + 2, c - 1:c + 2].reshape(-1, 3).astype(float)
        out.append(win[np.argmin(win.sum(axis=1))])
    return np.array(out)


@pytest.mark.slow
@needs_gl
def test_video_frames_draw_the_link_only_while_it_exists(tmp_path):
    from robots_nash.physics.scene import build_scene
    from robots_nash.render.panel import Projector
    from robots_nash.render.video import write_video

    sim = switching_sim()
    scene = build_scene(N, 2, scale=1.0, arena_half_size_m=2.0)
    stills = {}
    for t in (0.3, 0.8, 1.05):  # ring, path, ring with link 0-5 just formed again
        sim.step(int(round(t / sim.dt_s)) - sim.step_index)
        rec = sim.record()
        res = write_video(rec, tmp_path / f"v{t}.mp4", scene=scene, fps=20, width=320, height=240, trail_s=0.0,
                          flash_s=0.0, stills=True)
        stills[t] = (res["final_frame"], scene.world_positions(rec.positions[-1]))
    project = Projector(scene.model, scene.camera_ids["top"], 320, 240)
    floor = np.median(stills[0.3][0].reshape(-1, 3), axis=0)
    chords = {t: _chord(f, project, w, 0, N - 1) for t, (f, w) in stills.items()}
    edge = np.asarray(EDGE_RGBA[:3]) * 255
    dark = {t: np.linalg.norm(c - floor, axis=1) > 60 for t, c in chords.items()}
    assert dark[0.3].all() and np.abs(chords[0.3] - edge).max() < 60  # the ring's link 0-5, in the edge grey
    assert not dark[0.8].any()  # the path has no link 0-5: bare floor
    assert dark[1.05].all()  # formed again at 1.0 s: drawn, in the new-link blue
    new = np.asarray(LINK_NEW_RGB) * 255
    assert (np.linalg.norm(chords[1.05] - new, axis=1) < np.linalg.norm(chords[1.05] - edge, axis=1)).all()
    # a link the whole run keeps (3-4) is drawn in every frame
    assert all((np.linalg.norm(_chord(f, project, w, 3, 4) - floor, axis=1) > 60).all() for f, w in stills.values())


@pytest.fixture(scope="module")
def proximity_setup():
    s = load_setup(COVERAGE, ["simulation.duration_s=3"])
    return dataclasses.replace(s, graph=Proximity(s.game.n_agents, 0.9, 0.99))


def test_viewer_edge_geoms_are_the_current_edges(proximity_setup):
    import mujoco

    from robots_nash.app.watch import LiveRun, WatchOptions

    run = LiveRun(proximity_setup, proximity_setup.make_plant("mujoco"), WatchOptions())
    e0 = run.sim.current_edges
    slots0 = run.overlay.edge_slots
    scn = mujoco.MjvScene(run.plant.model, maxgeom=4000)
    seen = set()
    for _ in range(4):
        run.advance(0.5, budget_s=30.0)
        n = run.draw(scn)
        edges = run.sim.current_edges
        frame = run.frame()
        np.testing.assert_array_equal(frame.edges, edges)
        g = run.overlay.geoms(frame)
        s = run.overlay.slices["edge"]
        alpha = g.rgba[s, 3]
        assert (alpha[:len(edges)] > 0).all() and not alpha[len(edges):].any()  # the others hidden
        world = run.world()
        np.testing.assert_allclose(g.pos[s][:len(edges), :2], (world[edges[:, 0], :2] + world[edges[:, 1], :2]) / 2,
                                   atol=1e-9)
        assert n == int((g.rgba[:, 3] > 0).sum())
        seen.add(len(edges))
    assert len(seen) > 1 and len(e0) not in seen  # the links changed as the robots moved
    assert max(seen) > slots0 and run.overlay.edge_slots >= max(seen)  # the overlay grew when a frame had more links


def test_env_neighbours_and_received_follow_the_current_edges(monkeypatch):
    pytest.importorskip("pettingzoo")
    from robots_nash.env.parallel import RobotsNashParallelEnv
    from robots_nash.render import overlay as ov

    s = load_setup(COVERAGE, ["simulation.duration_s=1", "simulation.plant=ideal", "output.layout=view",
                              "output.width=160", "output.height=120"])
    Nc = s.game.n_agents
    s = dataclasses.replace(s, graph=Switching([graphs.ring(Nc), graphs.path(Nc)], [0.1, 0.1]))
    env = RobotsNashParallelEnv(s, render_mode="rgb_array" if GL_OK else None)
    drawn, real = [], ov.Overlay.geoms
    monkeypatch.setattr(ov.Overlay, "geoms", lambda self, frame: drawn.append(frame) or real(self, frame))
    obs, infos = env.reset(seed=0)
    seen, rendered = set(), set()
    for _ in range(40):
        obs, _, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
        e = env.sim.current_edges
        A = np.zeros((Nc, Nc), bool)
        A[e[:, 0], e[:, 1]] = A[e[:, 1], e[:, 0]] = True
        seen.add(bool(A[0, Nc - 1]))
        for i, a in enumerate(env.possible_agents):
            others = [j for j in range(Nc) if j != i]
            o = obs[a]
            np.testing.assert_array_equal(env.neighbours(a), np.flatnonzero(A[i]))
            np.testing.assert_array_equal(infos[a]["neighbours"], np.flatnonzero(A[i]))
            np.testing.assert_array_equal(o["links"], A[i, others].astype(float))
            assert infos[a]["n_edges"] == len(e)
            assert env.observation_space(a).contains(o)
            # consensus = sum over the neighbours now of (xh^i - r_ij): the loop's own numbers
            C = ((o["broadcast"] - o["received"]) * o["links"][:, None, None]).sum(axis=0)
            np.testing.assert_allclose(o["consensus"], C, atol=1e-12)
        if GL_OK and bool(A[0, Nc - 1]) not in rendered:  # render() draws the edges current now (ring, path)
            rendered.add(bool(A[0, Nc - 1]))
            env.render()
            np.testing.assert_array_equal(drawn[-1].edges, e)
    assert seen == {True, False}  # link 0-(N-1) came and went
    assert len(drawn) == (2 if GL_OK else 0)

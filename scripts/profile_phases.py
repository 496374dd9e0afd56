"""Time the phases of the loop at N robots on the MuJoCo plant (coverage game, event trigger).

``python scripts/profile_phases.py 1000 ring`` (or ``random``): the bench's cell, 300 steps in,
each phase called alone on the state (CPU time per call, ``time.process_time``), then 200 whole
steps; "broadcast + record" is the whole step minus the other phases.
"""
import sys
import time

import mujoco

from robots_nash.app import bench
from robots_nash.model.communication import DynamicEvent
from robots_nash.model.compiled import njit
from robots_nash.physics.mujoco_plant import MuJoCoPlant
from robots_nash.sim import phases as ph
from robots_nash.sim.simulation import Simulation

N, kind = int(sys.argv[1]), sys.argv[2]
game, G = bench.coverage_game(N), bench.make_graph(kind, N)
plant = MuJoCoPlant.build(N, 2, timestep_s=0.01, targets=game.targets)
sim = Simulation(game, G, k=3, alpha=3, scheme=DynamicEvent(), duration_s=20.0, dt_s=0.01, plant=plant,
                 estimate_frames=20)
sim.step(300)  # past the start-up transient
par, gf, sf, net, st, pf, rec, w, ctr = (sim._par, sim._game_form, sim._scheme_form, sim._net, sim._store,
                                         sim._plant_form, sim._rec, sim._work, sim._ctr)
s = sim.step_index
def t(f, reps=200):
    f()
    t0 = time.process_time()
    for _ in range(reps):
        f()
    return (time.process_time() - t0) / reps * 1e6


# decide and all_errors have no Python entry (robots_nash.model.compiled.njit_callee): time them through
# compiled wrappers of their own
@njit
def _all_errors(s, par, st, net, w):
    ph.all_errors(s, par, st, net, w)


@njit
def _decide(s, sf, net, w):
    return ph.decide(s, sf, net, w)


res = {}
res["read_plant"] = t(lambda: ph.read_plant(par, pf, st, w))
res["all_errors"] = t(lambda: _all_errors(s, par, st, net, w))
res["decide"] = t(lambda: _decide(s, sf, net, w))
nw = _decide(s, sf, net, w)
res["game_gradient"] = t(lambda: ph.game_gradient(s, par, gf, st, w))
res["control"] = t(lambda: ph.control(par, gf, net, w))
res["plant_step (mj_step)"] = t(lambda: ph.plant_step(par, pf, w), reps=50)
m, d = plant.model, plant.data
res["raw mj_step"] = t(lambda: mujoco.mj_step(m, d), reps=50)
# a whole loop step, and the broadcast part: steps per second of the loop with / without broadcasts
counts0 = sim.broadcasts.sum()
t0 = time.process_time()
sim.step(200)
full = (time.process_time() - t0) / 200 * 1e6
res["full loop step"] = full
print(f"N = {N} {kind}: broadcasters this step {nw}; broadcasts per step (last 200) "
      f"{(sim.broadcasts.sum() - counts0) / 200:.1f}")
other = sum(v for k, v in res.items() if k not in ("raw mj_step", "full loop step"))
print(f"  broadcast + record (full step - other phases) {full - other:10.1f} us")
for k, v in res.items():
    print(f"  {k:45s} {v:10.1f} us")

"""A hashed set of runs that every refactor of the loop must reproduce byte for byte.

Each case is a scenario file of ``scenarios/`` with ``--set`` overrides (short horizons), run
through the public :class:`~robots_nash.app.config.Setup`; its digest is the SHA-256 of every
array of the :class:`~robots_nash.sim.record.RunRecord` (times, positions, velocities, errors,
estimates, events, safety and topology logs). ``python tests/golden/golden_runs.py`` prints the
digests; ``golden_digests.json`` holds those of the release the refactor started from (a2da818).
"""
from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
DIGESTS = Path(__file__).with_name("golden_digests.json")

_SHORT = ["simulation.duration_s=1.5"]
_IDEAL = ["simulation.plant='ideal'"]
_MUJOCO = ["simulation.plant='mujoco'"]
_EAGER_BIG = ["simulation.duration_s=0.6"]

#: name -> (scenario file, overrides, extra keyword arguments of Setup.simulation / RunOptions)
CASES: dict[str, tuple[str, list[str], dict]] = {
    "coverage-mujoco-event": ("coverage.toml", _SHORT + _MUJOCO, {}),
    "coverage-ideal-event": ("coverage.toml", _SHORT + _IDEAL, {}),
    "coverage-ideal-continuous": ("coverage.toml", _SHORT + _IDEAL + ["communication.scheme='continuous'"], {}),
    "coverage-ideal-static": ("coverage.toml", _SHORT + _IDEAL + ["communication.scheme='static'"], {}),
    "coverage-ideal-periodic": ("coverage.toml", _SHORT + _IDEAL + ["communication.scheme='periodic'",
                                                                    "communication.period_s=0.05"], {}),
    "coverage-explicit-deadzone": ("coverage.toml", _SHORT + _IDEAL + ["rule.kink='explicit'",
                                                                       "rule.estimate_deadzone=0.01"], {}),
    "coverage-faults": ("coverage.toml", _SHORT + _IDEAL + ["faults.loss=0.2", "faults.delay_steps=[1, 3]",
                                                            "faults.quantum=0.001"], {}),
    "coverage-faults-mujoco": ("coverage.toml", _SHORT + _MUJOCO + ["faults.loss=0.1", "faults.delay_steps=2"], {}),
    "cournot-paper": ("cournot_paper.toml", ["simulation.duration_s=3"], {}),
    "cournot-periodic": ("cournot_periodic.toml", ["simulation.duration_s=3"], {}),
    "cournot-star-periodic": ("cournot_star_periodic.toml", ["simulation.duration_s=3"], {}),
    "cournot-efficient": ("cournot_efficient.toml", ["simulation.duration_s=3"], {}),
    "coverage-random-event": ("coverage_random_event.toml", _SHORT, {}),
    "coverage-grid-static": ("coverage_grid_static.toml", _SHORT, {}),
    "coverage-efficient": ("coverage_efficient.toml", _SHORT, {}),
    "proximity": ("coverage_proximity.toml", ["simulation.duration_s=3"], {}),
    "proximity-split": ("coverage_proximity_split.toml", ["simulation.duration_s=3"], {}),
    "proximity-ideal-eager": ("coverage_proximity.toml", ["simulation.duration_s=3"] + _IDEAL,
                              {"estimates": "eager"}),
    "crowded-safety": ("coverage_crowded.toml", ["simulation.duration_s=2"], {}),
    "crowded-row": ("coverage_crowded_row.toml", ["simulation.duration_s=2"], {}),
    "crowded-unfiltered": ("coverage_crowded_unfiltered.toml", ["simulation.duration_s=2"], {}),
    "crowded-ideal-own": ("coverage_crowded.toml", ["simulation.duration_s=2", "safety.split='own'"] + _IDEAL, {}),
    "crowded-blend-proximity": ("coverage_crowded.toml", ["simulation.duration_s=2", "safety.split='blend'",
                                                          "graph={kind='proximity', radius_m=1.5}"], {}),
    "swarm-lazy": ("swarm_coverage.toml", ["simulation.duration_s=0.5"], {}),
    "swarm-eager": ("swarm_coverage.toml", _EAGER_BIG, {"estimates": "eager"}),
    "coverage-lazy": ("coverage.toml", _SHORT + _IDEAL, {"estimates": "lazy"}),
    "switching": ("coverage.toml", _SHORT + _IDEAL + [
        "graph={kind='switching', graphs=[{kind='ring', n=8, dwell_s=0.3}, {kind='path', n=8, dwell_s=0.2}]}"],
                  {}),
    "link-failure": ("coverage.toml", _SHORT + _IDEAL + [
        "graph={kind='ring', n=8, link_failure={mean_up_s=0.5, mean_down_s=0.2}}"], {}),
    "digraph": ("coverage.toml", _SHORT + _IDEAL + ["graph={kind='directed_ring', n=8}",
                                                    "communication.scheme='periodic'",
                                                    "communication.period_s=0.02"], {}),
    "explicit-digraph": ("coverage.toml", _SHORT + _IDEAL + [
        "graph={kind='explicit', n=8, directed=true, edges=[[0,1],[1,2],[2,3],[3,4],[4,5],[5,6],[6,7],[7,0],"
        "[0,4],[4,0]]}", "communication.scheme='continuous'"], {}),
}


def _feed(h, value) -> None:
    """Hash ``value``: arrays by dtype, shape and bytes; containers recursively; scalars by repr."""
    if isinstance(value, np.ndarray):
        h.update(f"{value.dtype.str}{value.shape}".encode())
        h.update(np.ascontiguousarray(value).tobytes())
    elif isinstance(value, dict):
        for key in sorted(value, key=str):
            h.update(repr(key).encode())
            _feed(h, value[key])
    elif isinstance(value, (list, tuple)):
        h.update(f"seq{len(value)}".encode())
        for item in value:
            _feed(h, item)
    elif hasattr(value, "__dataclass_fields__"):
        for name in sorted(value.__dataclass_fields__):
            h.update(name.encode())
            _feed(h, getattr(value, name))
    else:
        h.update(repr(value).encode())


def run_case(name: str):
    """The :class:`RunRecord` of case ``name``."""
    from robots_nash.app.config import build_setup, load_scenario
    from robots_nash.sim.simulation import Simulation, finish

    path, overrides, extra = CASES[name]
    setup = build_setup(load_scenario(ROOT / "scenarios" / path, overrides), path)
    sim = setup.simulation()
    if extra:  # the same run with run options replaced (Setup.simulation takes none)
        plant = setup.make_plant(None)
        sim = Simulation(setup.game, setup.graph if setup.topology is None else setup.topology, k=sim.rule.k,
                         alpha=sim.rule.alpha, scheme=setup.make_scheme(None), duration_s=sim.duration_s,
                         dt_s=sim.dt_s, plant=plant,
                         options=sim.options.__class__(**{**sim.options.__dict__, **extra,
                                                          "safety": setup.safety_filter(plant)}))
    return finish(sim, raise_on_divergence=False)


def digest(record) -> str:
    """SHA-256 of every array and log of ``record`` (not ``meta``: it names versions and paths)."""
    h = hashlib.sha256()
    for name in ("times_s", "positions", "velocities", "errors", "estimates", "estimate_times_s",
                 "final_estimates", "diverged"):
        h.update(name.encode())
        _feed(h, getattr(record, name))
    ev = record.events
    _feed(h, [np.asarray(ev.times_s), np.asarray(ev.agents)])
    for log in (record.safety, record.topology):
        _feed(h, None if log is None else {k: v for k, v in vars(log).items() if isinstance(v, np.ndarray)})
    return h.hexdigest()


def main(argv: list[str]) -> int:
    """Print ``{case: digest}`` as JSON, one case per line as each finishes (failures as ``error: ...``)."""
    failed = 0
    print("{")
    for k, name in enumerate(argv or list(CASES)):
        try:
            value = digest(run_case(name))
        except Exception as exc:  # a case that cannot run is reported, and the others still run
            value, failed = f"error: {type(exc).__name__}: {exc}".replace("\n", " ")[:300], failed + 1
        print(f" {json.dumps(name)}: {json.dumps(value)}{',' if k < len(argv or CASES) - 1 else ''}", flush=True)
    print("}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

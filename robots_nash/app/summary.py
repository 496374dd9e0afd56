"""What a run's ``summary.json`` says (convergence, broadcasts, theory, graph, safety, versions) and
the scenario line of its video: plain data built from a record, written by :mod:`robots_nash.app.outputs`."""
from __future__ import annotations

import math
import platform
import string
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path

import numpy as np

from ..model.registry import SCHEMES
from ..model.safety import kkt_residual, min_pair_distance
from ..sim.record import RunRecord
from . import tables

__all__ = ["SAFETY_TOLERANCE", "graph_warnings", "json_safe", "realism_lines", "run_summary",
           "safety_summary", "scheme_label", "versions", "video_caption"]

#: Relative slack of ``safety.records_closer_than_min_distance`` (the loop is sampled, the barrier
#: continuous-time: with feasible QPs distances stay above ``min_distance_m (1 - 1e-4)``).
SAFETY_TOLERANCE = 1e-4


def json_safe(obj):
    """``obj`` with numpy types made plain and non-finite floats replaced by None."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if obj is None or isinstance(obj, str):
        return obj
    return repr(obj)  # an object a core module left in meta: keep the summary writable


def versions() -> dict:
    """Versions of Python and the numerical packages (None when not installed)."""
    out = {"python": platform.python_version()}
    for name in ("numpy", "scipy", "numba", "mujoco", "robots_nash"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def run_summary(setup, record: RunRecord, *, theory: dict, wall_time_s: float,
                theory_paper_constants: dict | None = None, plant_warnings: Iterable[str] = ()) -> dict:
    """The ``summary.json`` content of a run.

    Parameters
    ----------
    setup : robots_nash.app.config.Setup
        The scenario and its core objects.
    record : RunRecord
        The (possibly partial, when diverged) run.
    theory : dict
        ``theory_report(...).to_dict()``.
    wall_time_s : float
        Wall-clock duration of the simulation (the only non-deterministic field).
    theory_paper_constants : dict, optional
        The report evaluated with the paper's stated ``w``, ``theta``.
    plant_warnings : iterable of str
        What the plant's engine warned about (MuJoCo's warnings, see
        :attr:`robots_nash.physics.mujoco_plant.MuJoCoPlant.warnings`); ``plant_warnings`` in
        the summary.
    """
    facts = tables.convergence_facts(record)
    out = {
        "scenario": setup.scenario.to_dict(),
        "scenario_file": Path(setup.source).name,
        "nash_equilibrium": setup.nash.x,
        "ne_residual": setup.nash.residual,
        "final_time_s": facts["final_time_s"],
        "final_positions": record.final_positions,
        "final_error": record.final_error,
        "time_to_1e-2": facts["time_to_0.01"],
        "time_to_1e-3": facts["time_to_0.001"],
        "broadcasts": record.events.counts(),
        "broadcasts_total": facts["broadcasts_total"],
        "broadcasts_to_1e-2": facts["broadcasts_to_0.01"],
        "broadcasts_to_1e-3": facts["broadcasts_to_0.001"],
        "inter_event_s": record.events.intervals(),
        "diverged": bool(record.diverged),
        "message": record.message,
        "plant_warnings": list(plant_warnings),
        "meta": record.meta,
        "theory": theory,
    }
    if theory_paper_constants is not None:
        out["theory_paper_constants"] = theory_paper_constants
    if record.meta.get("realism") is not None:  # a wheeled robot's report of what its wheels fell short of
        out["realism"] = dict(record.meta["realism"])
    if getattr(setup.scenario, "safety", None) is not None:
        out["safety"] = safety_summary(setup, record)
    if record.topology is not None:
        window = getattr(setup, "union_window_s", None)
        out["graph"] = record.topology.summary(window)
        note = getattr(setup, "theory_note", None)
        if note:
            out["theory_graph"] = note
        out["warnings"] = graph_warnings(record)
    out["wall_time_s"] = float(wall_time_s)
    out["versions"] = versions()
    return json_safe(out)


def realism_lines(summary: dict) -> list[str]:
    """The lines ``run`` prints of a wheeled robot's ``realism`` entry (none without one): the substeps
    (and robots) at the torque limit and cut by the torque-speed line, the wheel slip and the
    linearisation error ``||p'' - u||``, so that where the wheels could not deliver ``u`` is never hidden."""
    r = summary.get("realism")
    if not r:
        return []
    sat, slow, lin, slip = r["torque_saturated"], r["speed_limited"], r["linearisation_error"], r["slip_m_s"]
    total = r["substeps"] * len(sat["per_robot"])
    return [f"  wheels ({r['robot']}): torque-saturated {sat['substeps']} of {total} robot-substeps "
            f"({sat['robots']} robots), speed-limited {slow['substeps']} ({slow['robots']} robots)",
            f"  wheels: linearisation error ||p'' - u|| rms {lin['rms']:.3g}, max {lin['max']:.3g}; "
            f"slip rms {slip['rms']:.3g} m/s, max {slip['max']:.3g} m/s"]


def graph_warnings(record: RunRecord) -> list[str]:
    """What a changing graph did that the theory does not cover: one line when it was ever
    disconnected (the time, and the most components); [] otherwise (or for a fixed graph)."""
    log = record.topology
    if log is None:
        return []
    sm = log.summary()
    if not sm["ever_disconnected"]:
        return []
    total = log.n_steps * log.dt_s
    return [f"the communication graph ({sm['kind']}) was disconnected for {sm['disconnected_s']:.4g} s of "
            f"{total:.4g} s (up to {sm['max_components']} components): Assumption 3 fails there, and the groups "
            f"need not reach the NE"]


def safety_summary(setup, record: RunRecord) -> dict:
    """The ``safety`` entry of ``summary.json`` (a scenario with a ``[safety]`` table, enabled or not).

    Distances in metres (strategy units times ``plant.scale``), from the recorded trajectory
    (``record_every`` decimates it); ``records_closer_than_min_distance`` counts records whose closest
    pair is nearer than ``min_distance_m`` by more than :data:`SAFETY_TOLERANCE` of it. Corrections in
    strategy units / s^2. ``contacts`` is MuJoCo's robot-robot contact count (a MuJoCo plant with
    ``plant.collisions = true``; else None). ``kkt_residual`` (per robot, and ``kkt_residual_max``): at
    the final positions, the part of each robot's ``-partial J_i`` that its active distance and wall
    constraints do not explain (:func:`~robots_nash.model.safety.kkt_residual`; ~0 at a local GNE), with
    ``final_speed_max`` (strategy units / s; a KKT point only means something at rest).
    """
    cfg, scale = setup.scenario.safety, float(setup.scenario.plant.scale)
    dmin, per = min_pair_distance(record.positions) if len(record.positions) else (math.nan, np.zeros(0))
    at = int(np.argmin(per)) if per.size else 0
    D = cfg.min_distance_m
    out = {"enabled": bool(cfg.enabled), "min_distance_m": D, "min_pair_distance_m": dmin * scale,
           "min_pair_distance_time_s": float(record.times_s[at]) if per.size else None,
           "records_closer_than_min_distance": int(np.count_nonzero(per * scale < D * (1 - SAFETY_TOLERANCE))),
           "tolerance": SAFETY_TOLERANCE}
    log = record.safety
    stats = log.stats if log is not None else {}
    out["interventions"] = {"robot_steps": stats.get("interventions", 0),
                            "steps": stats.get("steps_with_interventions", 0),
                            "per_robot": log.interventions if log is not None else [0] * record.n_agents}
    out["max_correction"] = stats.get("max_correction", 0.0)
    out["infeasible_steps"] = stats.get("infeasible_steps", 0)
    out["infeasible_robot_steps"] = stats.get("infeasible_robot_steps", 0)
    ne = record.nash_equilibrium
    if ne is not None:
        dev = np.linalg.norm(record.final_positions - ne, axis=-1) * scale
        gaps = np.linalg.norm(ne[:, None] - ne[None], axis=-1) * scale
        iu, ju = np.triu_indices(len(ne), 1)
        close = [[int(i), int(j)] for i, j in zip(iu, ju) if gaps[i, j] < D]
        out.update(final_deviation_from_ne_m=dev, final_deviation_from_ne_max_m=float(dev.max()),
                   ne_pairs_closer_than_min_distance=close)
    game = getattr(setup, "game", None)
    if cfg.enabled and game is not None and record.positions.shape[0] and record.n_agents > 1:
        walls = (record.meta.get("safety") or {}).get("walls")
        kkt = kkt_residual(game, record.final_positions, D / scale, walls)
        out.update(kkt_residual=kkt, kkt_residual_max=float(kkt.max()),
                   final_speed_max=float(np.linalg.norm(record.velocities[-1], axis=-1).max()))
    out["contacts"] = record.meta.get("contacts")
    return out


def scheme_label(com) -> str:
    """`` (Delta = 0.1 s)``: the scheme's parameters as its registered ``label`` shows them
    (:data:`~robots_nash.model.registry.SCHEMES`), ``""`` when it has no label or one of them is unset.

    Parameters
    ----------
    com : CommunicationConfig
        The scenario's ``[communication]`` table (``scheme`` and its parameters).
    """
    label = SCHEMES[com.scheme].fact("label") if com.scheme in SCHEMES else None
    if not label:
        return ""
    fields = [name for _, name, _, _ in string.Formatter().parse(label) if name]
    values = {name: getattr(com, name, None) for name in fields}
    if any(v is None for v in values.values()):
        return ""
    return f" ({label.format(**values)})"


def video_caption(setup) -> str:
    """The scenario line of the video's panel: the scenario's name, then game, N, graph, scheme, gains."""
    s = setup.scenario
    com = s.communication
    scheme = com.scheme + scheme_label(com)
    return (f"{s.name or Path(setup.source).stem}\n{setup.game.name} game, N = {setup.game.n_agents}, "
            f"graph {getattr(setup, 'graph_label', setup.graph.name)}, scheme {scheme}, k = {s.rule.k:g}, "
            f"alpha = {s.rule.alpha:g}, "
            f"{s.simulation.plant} plant")

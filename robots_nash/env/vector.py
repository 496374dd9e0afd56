"""A Gymnasium ``VectorEnv`` of ``num_envs`` independent teams of a scenario, stepped in one compiled call.

Every team is the scenario's own :class:`~robots_nash.sim.simulation.Simulation` (its own plant:
the ideal plant, or an ``MjData`` of MuJoCo stepped by its C ``mj_step``); one environment step
runs :func:`robots_nash.env.batch.step_teams`, the one loop once per team without Python in
between. Team b seen alone is exactly a :class:`~robots_nash.env.parallel.RobotsNashParallelEnv`
with ``flatten=True`` and seed ``seed + b``: same observations, rewards and episode ends, bit for
bit (``tests/env/test_vector_env.py``).
"""
from __future__ import annotations

import numpy as np

from ..app.config.schema import MAX_SEED
from ..app.config.setup import Setup
from ..errors import ParameterError, check_int
from ..sim import loop as L
from ..sim.forms import Counter
from ..sim.status import Status
from . import batch
from .options import ACTION_MODES, DEFAULT_RESET_SPREAD_M, action_limit, check_spread, episode_start
from .parallel import REWARDS, cost_rows, load_scenario, refuse_tracked, wheel_observations
from .restart import TeamStart, team_start

try:
    import gymnasium
    from gymnasium import spaces
    from gymnasium.vector import AutoresetMode, VectorEnv
    from gymnasium.vector.utils import batch_space
    from numba import typed
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError(f"robots_nash.env needs PettingZoo and Gymnasium: pip install -e \".[marl]\" ({exc})") from exc

__all__ = ["RobotsNashVectorEnv", "vector_env"]

_PAUSED = int(Status.AT_CONTROL)
_ENDED = (int(Status.FINISHED), int(Status.DIVERGED))


def vector_env(scenario, num_envs: int, *, seed: int | None = None, render_mode: str | None = None,
               reward: str = "cost", actions: str = "normalised", max_accel_m_s2: float | None = None,
               reset_spread_m: float = DEFAULT_RESET_SPREAD_M, targets_spread_m: float = 0.0,
               **overrides) -> RobotsNashVectorEnv:
    """``num_envs`` teams of a scenario as one Gymnasium ``VectorEnv`` (see :class:`RobotsNashVectorEnv`).

    Parameters
    ----------
    scenario : str, Path or Setup
        A scenario TOML file or a built Setup (as :func:`~robots_nash.env.parallel.parallel_env`).
    num_envs : int
        The number of teams B >= 1.
    seed : int, optional
        Seeds the first :meth:`~RobotsNashVectorEnv.reset` (team b: ``seed + b``) when it gives none.
    render_mode, reward, actions, max_accel_m_s2, reset_spread_m, targets_spread_m
        As for :func:`~robots_nash.env.parallel.parallel_env`.
    **overrides
        Scenario fields by dotted path or with ``__`` for the dot, validated like ``--set``.
    """
    return RobotsNashVectorEnv(load_scenario(scenario, overrides), num_envs, seed=seed, render_mode=render_mode,
                               reward=reward, actions=actions, max_accel_m_s2=max_accel_m_s2,
                               reset_spread_m=reset_spread_m, targets_spread_m=targets_spread_m)


class RobotsNashVectorEnv(VectorEnv):
    """B teams of N robots; every agent's observation is a flat float64 row.

    **Spaces.** ``single_observation_space`` ``Box(-inf, inf, (N, obs_dim))``: row i is robot i's
    observation of :class:`~robots_nash.env.parallel.RobotsNashParallelEnv` flattened (fields and
    slices in :attr:`obs_slices`; ``received`` padded with zeros to the largest in-degree D; a wheeled
    robot, ``plant.robot = "diff_drive"``, adds ``heading`` and on MuJoCo ``wheel_speeds``).
    ``single_action_space`` ``Box(-1, 1, (N, n))`` (``actions="normalised"``: ``u = a *
    max_accel_m_s2``) or ``Box(-L, L, (N, n))`` (``"physical"``). ``observation_space`` and
    ``action_space`` add the leading batch axis B.

    **step(actions)** takes (B, N, n) and returns observations (B, N, obs_dim), rewards (B, N),
    terminations and truncations (B, N) and ``infos``: ``broadcasts`` (B, N) per agent after
    t = 0, ``broadcast`` (B, N) at this instant, ``time_s`` (B,), ``error`` (B,)
    ``max_i ||x_i - x_i*||``.

    **Autoreset** (``metadata["autoreset_mode"]`` is ``SAME_STEP``): a team whose episode ended
    is reset in the same step; the returned observation is its new start, and ``infos`` holds
    ``final_obs`` (object array (B,), the ended teams' last observations) and ``final_info``
    (``time_s``, ``error``, ``broadcasts`` of them), with the masks ``_final_obs`` and
    ``_final_info``.

    **Seeds.** ``reset(seed=s)`` seeds team b with ``s + b`` (or ``seed=[s_0, ..., s_{B-1}]``);
    the starts are drawn as by ``RobotsNashParallelEnv.reset``; autoresets continue each team's
    generator.

    Graphs that change during the run are not batched (``ParameterError``); the single
    environment runs them.
    """

    def __init__(self, setup: Setup, num_envs: int, *, seed: int | None = None, render_mode: str | None = None,
                 reward: str = "cost", actions: str = "normalised", max_accel_m_s2: float | None = None,
                 reset_spread_m: float = DEFAULT_RESET_SPREAD_M, targets_spread_m: float = 0.0):
        B = self.num_envs = check_int("num_envs", num_envs, 1)
        if render_mode not in (None, "rgb_array"):
            raise ParameterError("render_mode", "None or 'rgb_array'", render_mode)
        if reward not in REWARDS:
            raise ParameterError("reward", f"one of {list(REWARDS)}", reward)
        self.base_setup, self.render_mode, self.reward_kind = setup, render_mode, reward
        self.max_accel_m_s2 = action_limit(actions, max_accel_m_s2, setup)
        self.actions, self.normalised = actions, actions == ACTION_MODES[0]
        self.reset_spread_m = check_spread("reset_spread_m", reset_spread_m) or 0.0
        self.targets_spread_m = check_spread("targets_spread_m", targets_spread_m) or 0.0
        self._seed = None if seed is None else _check_seed("seed", seed)
        sims = [setup.simulation() for _ in range(B)]
        refuse_tracked(sims[0], setup)
        if sims[0].topology is not None:
            raise ParameterError("graph.kind", "a fixed graph for vector_env (a graph that changes during the run "
                                 "is stepped by parallel_env)", setup.scenario.graph.kind)
        self.n_agents, self.dim = N, n = sims[0].n_agents, sims[0].dim
        self._ridx = _received_rows(sims[0])
        out = setup.scenario.output
        self.metadata = {"name": f"robots_nash_{setup.scenario.name}_v0", "render_modes": ["rgb_array"],
                         "render_fps": out.fps, "autoreset_mode": AutoresetMode.SAME_STEP}
        self._setups, self._sims = [setup] * B, sims
        m = cost_rows(sims[0].game).shape[1]
        # a wheeled robot's own fields (heading, wheel speeds), copied in after the compiled observation
        self._wheels = {k: v.shape[1] for k, v in (wheel_observations(sims[0].plant) or {}).items()}
        self.obs_slices = batch.obs_layout(N, n, m, self._ridx.shape[1], self._wheels)
        obs_dim = max(sl.stop for sl in self.obs_slices.values())
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (N, obs_dim), np.float64)
        L = 1.0 if self.normalised else self.max_accel_m_s2
        self.single_action_space = spaces.Box(-L, L, (N, n), np.float64)
        self.observation_space = batch_space(self.single_observation_space, B)
        self.action_space = batch_space(self.single_action_space, B)
        self._bounds = (-1.0, 1.0, self.max_accel_m_s2) if self.normalised else (-L, L, 1.0)
        self._obs = np.zeros((B, N, obs_dim))
        self._pos, self._counts = np.zeros((B, N, n)), np.zeros((B, N), dtype=np.int64)
        self._status = np.zeros(B, dtype=np.int64)
        self._lanes = np.zeros((N, n, B))  # the strategies team-minor, for the rewards (_batched_cost)
        self._lanes_view = self._lanes.transpose(2, 0, 1)
        self._teams = self._views = None
        self.team_rngs: list[np.random.Generator | None] = [None] * B
        #: Restart a team in place when its game and graph stay (:mod:`robots_nash.env.restart`; False:
        #: every start is a full ``Simulation.reset``, the same state, bit for bit, but slower).
        self.in_place = True
        self._starts: list[TeamStart | None] = [None] * B
        self._renderer = None
        self._batched: dict[int, tuple] = {}
        self._games: tuple | None = None
        self._rows: list = [None, None]

    # ---- teams ---------------------------------------------------------------------------------
    def _start(self, b: int, options=None) -> None:
        """Start team ``b``'s episode (its generator drawn as by the single environment's reset)."""
        setup, x0 = episode_start(self.team_rngs[b], self.base_setup, options, reset_spread_m=self.reset_spread_m,
                                  targets_spread_m=self.targets_spread_m)
        if setup is not self._setups[b]:
            self._setups[b], self._sims[b], self._starts[b] = setup, setup.simulation(), None
            self._games = None  # a new game: the shared game and the stacked NE are found again
        sim, start = self._sims[b], self._starts[b]
        if start is not None and start.fits(sim) and start.restart(sim, x0):
            st = batch.start_team(self._teams, self._views, b, self._obs, self._pos, self._counts)
            if st != _PAUSED:  # a buffer to grow or a hook at t = 0: the Simulation finishes the start
                sim.answer(st)
                sim.step_to_control(0)
                self._renew(b)
                return
            advanced = getattr(sim.plant, "advanced", None)
            if callable(advanced):  # as Simulation.step_to_control tells the plant (0 steps advanced)
                advanced(0, sim.dt_s)
            self._observe_wheels((b,))
            return
        sim.reset(x0=x0)
        sim.set_controls(np.zeros((self.n_agents, self.dim)))  # every agent overridden; the kernel writes u
        self._starts[b] = team_start(sim) if self.in_place else None
        sim.step_to_control(0)
        self._renew(b)

    def _renew(self, b: int) -> None:
        """Team ``b``'s loop arguments and view (after a reset or a buffer the loop grew), observed."""
        sim = self._sims[b]
        self._teams[b] = sim.loop_arguments(sim.n_steps + 1)
        self._views[b] = batch.team_view(sim, self._ridx, self._cost_rows(sim.game), self._wheels.get("heading", 0))
        batch.observe_team(self._views, b, self._obs, self._pos, self._counts)
        self._observe_wheels((b,))

    def _observe_wheels(self, teams) -> None:
        """The wheeled robots' ``heading`` and ``wheel_speeds`` of ``teams`` into their observation rows."""
        for b in teams if self._wheels else ():
            for name, value in wheel_observations(self._sims[b].plant).items():
                self._obs[b, :, self.obs_slices[name]] = value

    def _lists(self) -> None:
        """The typed Lists of loop arguments and views (built once: their item types are fixed)."""
        sims = self._sims
        self._teams = typed.List([s.loop_arguments(s.n_steps + 1) for s in sims])
        gap = self._wheels.get("heading", 0)
        self._views = typed.List([batch.team_view(s, self._ridx, self._cost_rows(s.game), gap) for s in sims])

    def _cost_rows(self, game) -> np.ndarray:
        """:func:`~robots_nash.env.parallel.cost_rows` of ``game``, built once per game (an
        autoreset keeps the team's game unless ``targets_spread_m`` draws a new one)."""
        cache = self._rows
        if cache[0] is not game:
            cache[:] = [game, cost_rows(game)]
        return cache[1]

    # ---- the VectorEnv API ---------------------------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        """Start every team's episode; returns ``(observations (B, N, obs_dim), infos)``."""
        B = self.num_envs
        seed = self._seed if seed is None else seed
        self._seed = None
        if seed is not None:
            seeds = [seed + b for b in range(B)] if not isinstance(seed, (list, tuple)) else list(seed)
            if len(seeds) != B:
                raise ParameterError("seed", f"an integer or {B} integers (one per team)", seed)
            for b, s in enumerate(seeds):
                self.team_rngs[b] = gymnasium.utils.seeding.np_random(_check_seed(f"seed[{b}]", s))[0]
        for b in range(B):
            if self.team_rngs[b] is None:
                self.team_rngs[b] = gymnasium.utils.seeding.np_random()[0]
        if self._teams is None:
            self._lists()
        self._obs = np.empty_like(self._obs)  # the caller owns the observations returned before
        for b in range(B):
            self._start(b, options)
        self._ended = np.zeros(B, dtype=bool)
        return self._obs, self._infos(np.zeros((B, self.n_agents), dtype=bool))

    def step(self, actions):
        """Every team one step ``dt_s``; returns ``(observations, rewards, terminations, truncations,
        infos)`` (see the class docstring)."""
        if self._teams is None:
            raise RuntimeError("the environment was never reset: call reset() first")
        a = self._check_actions(actions)
        before = self._counts.copy()
        # every row is written below (the loop's teams, then those finished in Python): a new array
        # each step, which the caller owns, instead of a copy of one
        self._obs = np.empty_like(self._obs)
        st = self._status
        batch.step_teams(self._teams, self._views, a, *self._bounds, self._obs, self._pos, self._counts, st)
        self._observe_wheels(range(self.num_envs))
        if not (st == _PAUSED).all():
            self._finish_in_python(np.flatnonzero((st != _PAUSED) & (st != _ENDED[0]) & (st != _ENDED[1])))
        x = self._pos
        rewards = self._rewards(x)
        diverged = st == _ENDED[1]
        ended = diverged | (st == _ENDED[0])
        terminations = np.repeat(diverged[:, None], self.n_agents, axis=1)
        truncations = np.repeat((ended & ~diverged)[:, None], self.n_agents, axis=1)
        infos = self._infos(self._counts > before)
        if ended.any():
            self._autoreset(np.flatnonzero(ended), st, infos)
        return self._obs, rewards, terminations, truncations, infos

    def _check_actions(self, actions) -> np.ndarray:
        """``actions`` as a C-contiguous float64 (B, N, n) array of finite real numbers, else
        :class:`ParameterError` saying what came in."""
        shape = (self.num_envs, self.n_agents, self.dim)
        try:
            a = np.asarray(actions)
        except (TypeError, ValueError):
            raise ParameterError("actions", f"an array of shape {shape} of finite real numbers", actions) from None
        if a.dtype.kind not in "iuf":
            raise ParameterError("actions", f"an array of shape {shape} of finite real numbers",
                                 f"an array of {a.dtype.name}")
        if a.shape != shape:
            raise ParameterError("actions", f"an array of shape {shape} (num_envs, N, n)", f"shape {a.shape}")
        a = np.ascontiguousarray(a, dtype=np.float64)
        if not np.isfinite(a).all():
            bad = tuple(int(k) for k in np.argwhere(~np.isfinite(a))[0])
            raise ParameterError("actions", "finite real numbers", f"{a[bad]} at index {bad} (team, agent, axis)")
        return a

    def _finish_in_python(self, teams: np.ndarray) -> None:
        """Teams whose loop stopped for a buffer or a Python hook: the Simulation answers it and
        finishes the step itself (``step_to_control``), then the team is observed."""
        for b in teams:
            sim = self._sims[b]
            # a hook of the step the actions act on (the scheme's advance, the plant's step) stopped
            # it before the next step: finish this step too; else the next step is under way
            sim.answer(self._status[b])
            within = int(self._views[b].ctr[Counter.PHASE]) in (L.PH_SCHEME, L.PH_PLANT)
            sim.step_to_control(1 if within else 0)
            self._status[b] = _PAUSED if sim.at_control else int(sim.status)
            self._renew(int(b))

    def _rewards(self, x: np.ndarray) -> np.ndarray:
        if self.reward_kind == "ne_distance":
            return -np.linalg.norm(x - self._ne(), axis=-1)
        shared = self._team_games()[0]
        if shared is not None:
            return np.ascontiguousarray(-shared.cost(self._lane_view(x)))
        return -np.stack([s.game.cost(x[b]) for b, s in enumerate(self._sims)])

    def _team_games(self) -> tuple:
        """``(game, ne, ne_lanes)``: the game every team plays when they share one whose ``cost`` takes
        the batch (else None), the teams' NE stacked (B, N, n) and that team-minor
        (:func:`_lane_major`); found again after new games."""
        if self._games is None:
            games = [s.game for s in self._sims]
            g = games[0]
            shared = g if all(h is g for h in games) and self._batched_cost(g) else None
            ne = np.stack([s.nash_equilibrium for s in self._sims])
            self._games = (shared, ne, _lane_major(ne))
        return self._games

    def _batched_cost(self, game) -> bool:
        """True when ``game.cost`` of the (B, N, n) batch equals its cost team by team, bit for bit
        (a game whose cost broadcasts over leading axes); checked once per game on random points.

        The batch is laid out team-minor (:func:`_lane_major`): numpy's loops then run over the B
        teams, not over n = 2 coordinates (half the time at B = 64, N = 8), while each team's
        numbers meet in the same order as in its own evaluation (checked here, bit for bit)."""
        cache = self._batched
        if id(game) not in cache:
            x = np.random.default_rng(0).normal(size=(self.num_envs, self.n_agents, self.dim))
            try:
                c = np.asarray(game.cost(_lane_major(x)))
                ok = c.shape == x.shape[:2] and all(np.array_equal(c[b], game.cost(x[b])) for b in range(len(x)))
            except Exception:  # a cost written for one profile only: evaluated team by team
                ok = False
            cache[id(game)] = (game, ok)
        return cache[id(game)][1]

    def _lane_view(self, x: np.ndarray) -> np.ndarray:
        """``x`` (B, N, n) copied into the team-minor buffer, as a (B, N, n) view of it (:func:`_lane_major`)."""
        self._lanes[...] = x.transpose(1, 2, 0)
        return self._lanes_view

    def _ne(self) -> np.ndarray:
        return self._team_games()[1]

    def _infos(self, broadcast_now: np.ndarray) -> dict:
        d = self._lane_view(self._pos) - self._team_games()[2]  # team-minor: as fast as one team, same bits
        err = np.ascontiguousarray(np.sqrt(np.add.reduce(d * d, axis=-1)).max(axis=-1))
        return {"broadcasts": self._counts.copy(), "broadcast": broadcast_now, "error": err,
                "time_s": self._obs[:, 0, self.obs_slices["time_s"].start].copy()}

    def _autoreset(self, ended: np.ndarray, status: np.ndarray, infos: dict) -> None:
        """Reset the ended teams now; their last observations and infos go to ``final_obs`` /
        ``final_info`` (Gymnasium's same-step autoreset)."""
        B = self.num_envs
        final_obs = np.full(B, None, dtype=object)
        mask = np.zeros(B, dtype=bool)
        mask[ended] = True
        final_info = {k: v.copy() for k, v in infos.items()}
        for b in ended:
            sim = self._sims[b]
            sim.status = Status.of(int(status[b]))
            advanced = getattr(sim.plant, "advanced", None)
            if callable(advanced):  # the plant reads what its C steps left (MuJoCo's warnings)
                advanced(0, sim.dt_s)
            final_obs[b] = self._obs[b].copy()
            self._start(int(b))
        infos.update(final_obs=final_obs, _final_obs=mask, final_info=final_info, _final_info=mask.copy())
        new = self._infos(np.zeros((B, self.n_agents), dtype=bool))
        for k in ("broadcasts", "error", "time_s"):
            infos[k][ended] = new[k][ended]

    # ---- introspection and rendering ------------------------------------------------------------------
    def field(self, observations: np.ndarray, name: str) -> np.ndarray:
        """One field of a batch of observations (..., N, obs_dim) as (..., N, *shape): ``estimates`` /
        ``broadcast`` / ``consensus`` (N, n), ``received`` (D, N, n), others flat."""
        sl = self.obs_slices[name]
        part = np.asarray(observations)[..., sl]
        N, n = self.n_agents, self.dim
        if name in ("estimates", "broadcast", "consensus", "received"):
            return part.reshape(part.shape[:-1] + (-1, N, n) if name == "received" else part.shape[:-1] + (N, n))
        return part

    def simulation(self, b: int):
        """Team ``b``'s :class:`~robots_nash.sim.simulation.Simulation` (read its views; stepping it
        by hand desynchronises the batch until the next reset)."""
        return self._sims[b]

    def render(self):
        """Team 0's video frame of its run so far, (H, W, 3) uint8 (``render_mode="rgb_array"``;
        None with a warning otherwise)."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        if self._teams is None:
            raise RuntimeError("render() before reset(): call reset() first")
        if self._renderer is None:
            from .rendering import FrameRenderer  # lazy: GL only when a frame is asked for

            self._renderer = FrameRenderer(self._setups[0])
        return self._renderer.frame(self._sims[0].record(), self._setups[0])

    def close_extras(self, **kwargs) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _check_seed(name: str, seed) -> int:
    s = check_int(name, seed, 0)
    if s > MAX_SEED:
        raise ParameterError(name, f"an integer in 0..{MAX_SEED} (as simulation.seed)", seed)
    return s


def _lane_major(x: np.ndarray) -> np.ndarray:
    """``x`` (B, N, n) as a view of a new (N, n, B) C-contiguous array (the same values, teams innermost)."""
    return np.ascontiguousarray(x.transpose(1, 2, 0)).transpose(2, 0, 1)


def _received_rows(sim) -> np.ndarray:
    """(N, D) int64: for each agent i, the rows of ``R`` (``Net.Xh`` by source j on a perfect network,
    ``Net.R`` by edge e on a faulty one) of its in-edges in edge order, -1 past its in-degree."""
    N = sim.n_agents
    edges = np.asarray(sim.graph.edges, dtype=np.int64).reshape(-1, 2)
    faulty = sim.network_stats()["model"] != "perfect"
    rows = [np.flatnonzero(edges[:, 0] == i) for i in range(N)]
    rows = [r if faulty else edges[r, 1] for r in rows]
    D = max(1, max(r.size for r in rows))
    out = np.full((N, D), -1, dtype=np.int64)
    for i, r in enumerate(rows):
        out[i, :r.size] = r
    return out

"""The paper's rule as a policy: observations in, eq. ``dsur``'s ``u_i`` out.

:class:`NashSeekingPolicy` computes nothing of its own: it calls the loop's per-agent pieces,
:func:`robots_nash.sim.phases.row_gradient` (``g_i`` from the agent's estimate vector) and
:func:`robots_nash.sim.phases.agent_control` (eq. ``dsur`` with the kink selection), on each
robot's observation. Run in the environment it reproduces ``Setup.run()`` bit for bit on the
eager estimate store (N < 32, or ``simulation.estimates = "eager"``); the lazy store of large
aggregative games computes ``g_i`` from moments, equal up to rounding.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..model.compiled import njit
from ..model.games import GAME_PYTHON
from ..sim import phases as ph
from ..sim.forms import Params

__all__ = ["NashSeekingPolicy"]


@njit
def _controls(idx, par, game, X, x, v, C, grad, wbuf, u, compiled_gradient):
    """Eq. ``dsur`` for the agents ``idx`` from their rows of ``X``, ``x``, ``v``, ``C``."""
    for q in range(idx.size):
        i = idx[q]
        if compiled_gradient:
            ph.row_gradient(i, game, X, x, grad, wbuf)
        ph.agent_control(i, par, game, x, v, grad, C, wbuf, u)


class NashSeekingPolicy:
    """Eq. ``dsur`` (the paper's rule) on the environment's observations.

    Parameters
    ----------
    env : RobotsNashParallelEnv
        Gives the rule's gains ``k``, ``alpha``, the step ``dt_s``, the kink selection and each
        agent's own cost (row i of the game's coefficients; agent i's control reads nothing
        else but its own observation).

    Notes
    -----
    ``policy(observations)`` returns ``{agent: u_i}`` for every agent in ``observations``;
    ``policy.act(agent, observation)`` one ``u_i`` (n,). Observations may be flattened
    (``flatten=True``). Actions are not clipped here; the environment clips them to its box.
    """

    def __init__(self, env):
        self.env = getattr(env, "unwrapped", env)
        sim = self.env.sim
        N, n = sim.n_agents, sim.dim
        self._par = Params(k=sim.rule.k, alpha=sim.rule.alpha, dt=sim.dt_s, gain=-sim.rule.alpha * sim.dt_s,
                           bound=float("inf"), n_steps=sim.n_steps, record_every=1, est_every=1,
                           explicit=sim.options.kink == "explicit", lazy=False, incremental_min=0, every_step=False)
        self._X, self._C = np.zeros((N, N * n)), np.zeros((N, N * n))
        self._x, self._v = np.zeros((N, n)), np.zeros((N, n))
        self._grad, self._u, self._wbuf = np.zeros((N, n)), np.zeros((N, n)), np.zeros(n)
        self._game = self._form = None
        self._all = np.arange(N)

    def _game_form(self):
        game = self.env.game  # a reset with moved targets brings a new game
        if game is not self._game:
            self._game, self._form = game, game.compiled_form()
        return self._form

    def __call__(self, observations: Mapping) -> dict:
        agents = list(observations)
        idx = np.array([self.env.agent_index[a] for a in agents], dtype=np.int64)
        u = self._compute(idx, [observations[a] for a in agents]).copy()
        return {a: u[i] for a, i in zip(agents, idx)}

    def act(self, agent: str, observation) -> np.ndarray:
        """``u_i`` (n,) of one agent."""
        i = self.env.agent_index[agent]
        return self._compute(np.array([i], dtype=np.int64), [observation])[i].copy()

    def _compute(self, idx: np.ndarray, observations: list) -> np.ndarray:
        env, form = self.env, self._game_form()
        if env.flatten:
            from gymnasium.spaces import unflatten

            observations = [unflatten(env.dict_observation_space(env.possible_agents[i]), o)
                            for i, o in zip(idx, observations)]
        N, n = self._x.shape
        rows = slice(None) if idx.size == N and np.array_equal(idx, self._all) else idx  # all agents: no gather
        self._X[rows] = np.array([o["estimates"] for o in observations], dtype=float).reshape(idx.size, N * n)
        self._C[rows] = np.array([o["consensus"] for o in observations], dtype=float).reshape(idx.size, N * n)
        self._x[rows] = np.array([o["position"] for o in observations], dtype=float).reshape(idx.size, n)
        self._v[rows] = np.array([o["velocity"] for o in observations], dtype=float).reshape(idx.size, n)
        compiled = form.kind != GAME_PYTHON
        if not compiled:  # a Python game: its own smooth_gradient on the agents' rows
            self._grad[idx] = env.game.smooth_gradient(self._X.reshape(N, N, n))[idx]
        _controls(idx, self._par, form, self._X, self._x, self._v, self._C, self._grad, self._wbuf, self._u,
                  compiled)
        return self._u

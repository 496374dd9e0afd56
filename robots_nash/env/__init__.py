"""A PettingZoo environment of the robots, and the paper's rule as its baseline policy.

``pip install -e ".[marl]"`` installs PettingZoo and Gymnasium. ::

    from robots_nash.env import NashSeekingPolicy, parallel_env

    env = parallel_env("scenarios/coverage.toml", **{"simulation.duration_s": 5.0})
    obs, infos = env.reset(seed=0)
    policy = NashSeekingPolicy(env)
    while env.agents:
        obs, rewards, terminations, truncations, infos = env.step(policy(obs))

One environment step is one control step ``dt_s`` of the scenario; see
:class:`~robots_nash.env.parallel.RobotsNashParallelEnv` for the observations, actions, rewards
and episodes, and :class:`~robots_nash.env.policy.NashSeekingPolicy` for the baseline.
"""
from __future__ import annotations

from .parallel import DEFAULT_ACTION_LIMIT, REWARDS, RobotsNashParallelEnv, parallel_env
from .policy import NashSeekingPolicy

__all__ = ["DEFAULT_ACTION_LIMIT", "NashSeekingPolicy", "REWARDS", "RobotsNashParallelEnv", "parallel_env"]

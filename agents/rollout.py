"""Playing a fixed policy for a budget: the "training" of agents that do not learn.

Random actions, the heuristics and MCTS do not learn, but a trial still
records the return of every episode it plays within its budget, so their
``scores.npy`` reads like a learner's. There are no losses.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from agents.base import Budget, EnvSpec, EpisodeLog, Policy, Reporter, RunResult


def act_one(policy: Policy, env: gym.Env, obs: np.ndarray) -> int:
    """The action ``policy`` takes at ``obs`` in ``env``: a policy that plans
    in the environment itself (``needs_env``, e.g. MCTS) reads ``env``'s state."""
    if getattr(policy, "needs_env", False):
        return policy.act_env(env, obs)
    return int(policy.act(np.asarray(obs, dtype=np.float32)[None])[0])


def play(
    policy: Policy,
    env: EnvSpec,
    seed: int,
    budget: Budget,
    reporter: Reporter | None = None,
) -> RunResult:
    """Run ``policy`` for ``budget`` in one env seeded with ``seed``."""
    start = time.perf_counter()
    log = EpisodeLog(reporter, learns=False)
    instance = env.make()
    obs, _ = instance.reset(seed=seed)
    steps, total = 0, 0.0
    reason = None
    while reason is None:
        action = act_one(policy, instance, obs)
        obs, reward, terminated, truncated, _ = instance.step(action)
        steps += 1
        total += float(reward)
        ended = terminated or truncated
        if ended:
            log.end_episode(total, steps)
            total = 0.0
            obs, _ = instance.reset()
        reason = log.after_step(budget, steps, ended)
    instance.close()
    return log.result(steps, reason, start, policy)

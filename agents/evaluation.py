"""Greedy evaluation of any policy: N episodes stepped side by side.

Episode ``i`` is reset with seed ``seed + i``, so two policies evaluated with
the same seed face the same N landers (common random numbers), and the
policy is asked for the actions of all unfinished episodes in one call.
"""

from __future__ import annotations

import numpy as np

from agents.base import EnvSpec, Policy


def evaluate(policy: Policy, env: EnvSpec, episodes: int, seed: int) -> np.ndarray:
    """Returns of ``episodes`` greedy episodes, in episode order.

    >>> from agents.base import EnvSpec
    >>> class Noop:
    ...     def act(self, observations): return np.zeros(len(observations), dtype=int)
    >>> evaluate(Noop(), EnvSpec("CartPole-v1"), episodes=2, seed=0).shape
    (2,)
    """
    if episodes <= 0:
        return np.zeros(0)
    envs = [env.make(checks=False) for _ in range(episodes)]  # each resets before it steps
    obs = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(envs)]).astype(np.float32)
    returns = np.zeros(episodes)
    live = np.arange(episodes)
    plans = getattr(policy, "needs_env", False)  # e.g. MCTS: it reads each env's state
    while live.size:
        if plans:
            actions = [policy.act_env(envs[i], obs[i]) for i in live]
        else:
            actions = policy.act(obs[live])
        still = []
        for row, i in enumerate(live):
            observation, reward, terminated, truncated, _ = envs[i].step(int(actions[row]))
            returns[i] += reward
            obs[i] = observation
            if not (terminated or truncated):
                still.append(i)
        live = np.asarray(still, dtype=np.int64)
    for e in envs:
        e.close()
    return returns

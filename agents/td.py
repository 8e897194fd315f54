"""The training loop of the tabular and linear TD learners, shared.

Tabular SARSA and Q-learning (``agents.tabular``) and linear SARSA
(``agents.linear_sarsa``) differ only in how they see a state (a table cell, a
feature vector), how they pick an action and how one update changes them. The
episodes around that are the same, and live here: epsilon fixed for an
episode from the schedule, an epsilon-greedy action, one update per env step,
the episode's return and mean squared TD error recorded when it ends.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym

from agents.base import Budget, EpisodeLog


def run_td(
    instance: gym.Env,
    seed: int,
    budget: Budget,
    log: EpisodeLog,
    epsilon_at: Callable[[int, int], float],
    state_of: Callable[[Any], Any],
    choose: Callable[[Any, float], tuple[int, Any]],
    learn: Callable[..., float],
) -> tuple[int, str]:
    """Train in ``instance`` until ``budget`` ends; returns (env steps, stop reason).

    - ``epsilon_at(episodes, steps)``: exploration for the next episode;
    - ``state_of(observation)``: the learner's view of a state;
    - ``choose(state, epsilon) -> (action, what learn needs of it)``;
    - ``learn(state, action, reward, next_state, next_action, next_choice,
      terminated) -> TD error``, one update in place.

    A TD error that is not finite stops the run as "diverged"."""
    steps, reason = 0, None
    obs, _ = instance.reset(seed=seed)
    while reason is None:
        epsilon = epsilon_at(len(log.scores), steps)
        state = state_of(obs)
        action, _ = choose(state, epsilon)
        total, squared, updates, ended = 0.0, 0.0, 0, False
        while not ended and reason is None:
            obs, reward, terminated, truncated, _ = instance.step(action)
            steps += 1
            total += float(reward)
            ended = terminated or truncated
            next_state = state_of(obs)
            next_action, next_choice = choose(next_state, epsilon)
            error = learn(state, action, float(reward), next_state, next_action, next_choice,
                          terminated)  # fmt: skip
            squared += error * error
            updates += 1
            state, action = next_state, next_action
            if not math.isfinite(error):
                reason = "diverged"
                break
            if ended:
                log.end_episode(total, steps, squared / updates)
                obs, _ = instance.reset()
            reason = log.after_step(budget, steps, ended)
    return steps, reason

"""An env for the tests that breaks once per listed seed: LunarLander-v3, except
that an episode reset with one of the seeds in ``$FLAKY_ONCE_SEEDS`` (comma
separated) raises at its first step, the first time that seed is met by any
process: a marker file per seed in ``$FLAKY_ONCE_DIR`` says it was. So a trial
whose run seed is listed fails once and its retry trains as if nothing had
happened. Without both variables it is LunarLander-v3 exactly.

Named in a space as ``env: tests.flaky_once:FlakyLander-v0`` (the repository's
root on the path, as the tests' processes and the workers they spawn have it).
"""

from __future__ import annotations

import os
from pathlib import Path

import gymnasium as gym
from gymnasium.envs.box2d.lunar_lander import LunarLander


def first_time(seed: int) -> bool:
    """Whether ``seed`` is listed and no process has met it before (then it has now)."""
    folder, listed = os.environ.get("FLAKY_ONCE_DIR"), os.environ.get("FLAKY_ONCE_SEEDS", "")
    if not folder or str(seed) not in listed.split(","):
        return False
    try:
        os.close(os.open(Path(folder) / str(seed), os.O_WRONLY | os.O_CREAT | os.O_EXCL))
    except FileExistsError:
        return False
    return True


class FlakyLander(LunarLander):
    doomed = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self.doomed = False  # LunarLander's reset takes a step itself
        first = super().reset(seed=seed, options=options)
        self.doomed = seed is not None and first_time(seed)
        return first

    def step(self, action):
        if self.doomed:
            raise RuntimeError("the flaky env broke, once")
        return super().step(action)


gym.register("FlakyLander-v0", entry_point=FlakyLander, max_episode_steps=1000,
             reward_threshold=200)  # fmt: skip

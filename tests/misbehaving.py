"""Plugins that misbehave, for the tests: an agent whose ``train`` does what its
``mode`` says, and envs that never end or break for some seeds.

Named in a space as ``agent: tests.misbehaving:MISBEHAVING`` and
``env: tests.misbehaving:Endless-v0`` (the repository's root on the path, as
the tests' processes and the workers they spawn have it).
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from agents import AgentSpec, Budget, EnvNeeds, EnvSpec, Reporter, RunResult
from agents.base import EpisodeLog

MODES = (
    "ok",
    "huge_steps",
    "overrun",
    "sys_exit",
    "os_exit",
    "os_exit_4",
    "keyboard_interrupt",
    "base_exception",
    "bad_losses",
    "bad_weights",
)


class PluginsOwn(BaseException):
    """An exception a careless plugin derives from BaseException."""


@dataclass(frozen=True)
class MisbehavingConfig:
    mode: str = "ok"
    """What ``train`` does: play random actions ("ok"), then return an impossible
    result or ignore its budget, or leave its process in one of the ways a
    careless plugin can."""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")


class RandomPolicy:
    def act(self, observations: np.ndarray) -> np.ndarray:
        return np.zeros(len(observations), dtype=np.int64)


def train(config: MisbehavingConfig, env: EnvSpec, seed: int, budget: Budget,
          reporter: Reporter | None = None) -> RunResult:  # fmt: skip
    if config.mode == "sys_exit":
        sys.exit(3)
    if config.mode == "os_exit":
        os._exit(0)
    if config.mode == "os_exit_4":  # the exit code of a worker that found the disk full
        os._exit(4)
    if config.mode == "keyboard_interrupt":
        raise KeyboardInterrupt
    if config.mode == "base_exception":
        raise PluginsOwn("a plugin's own BaseException")
    start = time.perf_counter()
    instance = env.make()
    instance.reset(seed=seed)
    log = EpisodeLog(reporter)
    limit = budget.max_steps or 10**6
    steps, total, reason = 0, 0.0, None
    while reason is None:
        _, reward, terminated, truncated, _ = instance.step(0)
        steps, total = steps + 1, total + float(reward)
        if terminated or truncated:
            log.end_episode(total, steps)
            total = 0.0
            instance.reset()
        reason = log.after_step(budget, steps, terminated or truncated)
        if config.mode == "overrun" and reason is not None and steps < 3 * limit:
            reason = None  # it ignores its budget
    instance.close()
    result = log.result(steps, reason, start, RandomPolicy())
    if config.mode == "huge_steps":
        result.steps = 10**30
    if config.mode == "bad_losses":
        result.losses = np.array([object()] * len(result.scores), dtype=object)
    if config.mode == "bad_weights":
        result.weights = {"w": np.zeros(3)}
    return result


MISBEHAVING = AgentSpec(
    name="misbehaving",
    config_type=MisbehavingConfig,
    train=train,
    summary="a plugin that misbehaves as its mode says (tests)",
    default_budget=Budget(max_steps=200),
    learns=False,
    needs=EnvNeeds(),
)


class Endless(gym.Env):
    """An env that never terminates nor truncates, registered without a time limit."""

    observation_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action):
        return np.zeros(2, dtype=np.float32), 0.0, False, False, {}


class Fragile(Endless):
    """An env whose episodes end after 20 steps, and which breaks in its second
    episode when it was first reset with a seed divisible by 3: one trial's env
    fails, not its neighbours' (evaluation plays one episode per env: it never breaks).
    ``breaks`` says how: a RuntimeError ("runtime"), sys.exit ("exit"), or a
    RuntimeError at that first reset, as its trial is admitted ("reset")."""

    doomed = False
    steps = 0

    def __init__(self, breaks: str = "runtime") -> None:
        self.breaks = breaks

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None and self.steps == 0:
            self.doomed = seed % 3 == 0
            if self.doomed and self.breaks == "reset":
                raise RuntimeError("the fragile env broke")
        self.t = 0
        return super().reset(seed=seed, options=options)

    def step(self, action):
        self.t += 1
        self.steps += 1
        if self.doomed and self.steps == 25:
            if self.breaks == "exit":
                sys.exit(0)
            raise RuntimeError("the fragile env broke")
        return np.zeros(2, dtype=np.float32), 1.0, self.t >= 20, False, {}


gym.register("Endless-v0", entry_point=Endless)
gym.register("Fragile-v0", entry_point=Fragile, max_episode_steps=20)

"""The contract between an agent and the sweeper.

An agent is one module with a frozen config dataclass and a ``train`` function::

    train(config, env, seed, budget, reporter) -> RunResult

A run is data in, data out: it never writes files and never imports optuna.
The sweeper decides where results go; pruning reaches the agent only through
the small ``Reporter`` protocol below.
"""

from __future__ import annotations

import collections
import importlib
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch
from threadpoolctl import threadpool_limits

from agents.validation import ConfigError, clip

DEFAULT_ENV_ID = "LunarLander-v3"

# The version of this contract (AgentSpec, train, Reporter, RunResult, Policy,
# the stacked learner of agents.population) that outside agents are written
# against. A change an outside agent would notice bumps it, and is listed in
# docs/EXTENDING.md; a spec of another version is refused (agents.plugins).
AGENT_CONTRACT = 1

# Where an env's registration sets no episode limit (``max_episode_steps``), its
# episodes are cut here, as Gymnasium's TimeLimit cuts them: an env that never
# terminates must not hang training, evaluation or replay. Gymnasium's own
# ``max_episode_steps`` among the env's kwargs sets another limit.
DEFAULT_EPISODE_CAP = 10_000


class EpisodeCapWarning(UserWarning):
    """An env sets no episode limit, so ``DEFAULT_EPISODE_CAP`` cuts its episodes."""


class QuickDiscrete(gym.spaces.Discrete):
    """A ``Discrete`` action space whose membership check of a plain int is two comparisons.

    Gymnasium's envs assert ``action_space.contains(action)`` at every step, and
    ``Discrete.contains`` goes through numpy's integer types (about 3 us of
    LunarLander's 30 us step; issue 20's profile). The trainers hand over plain
    ints; anything else takes ``Discrete``'s own check. The space is the same
    otherwise: same size, start, dtype, and the same generator for ``sample()``.
    """

    def __init__(self, space: gym.spaces.Discrete) -> None:
        super().__init__(int(space.n), start=int(space.start), dtype=space.dtype)
        self._np_random = space._np_random  # sample() draws as the original would
        self._low, self._high = int(space.start), int(space.start) + int(space.n)

    def contains(self, x: Any) -> bool:
        if type(x) is int:
            return self._low <= x < self._high
        return super().contains(x)


def env_dims(instance: gym.Env) -> tuple[int, int]:
    """The observation size and the number of (discrete) actions of a built env."""
    observations = instance.observation_space
    return int(np.prod(observations.shape or (1,))), int(instance.action_space.n)


@dataclass(frozen=True)
class EnvSpec:
    """Which Gymnasium environment to build, and with which keyword arguments.

    ``package`` is a module imported before the env is looked up or made (one
    that registers it: Gymnasium's ``module:EnvId``). ``solved`` is the return
    that counts as solving it, when not the env's own ``reward_threshold``.
    An env registered without an episode limit has its episodes cut at
    ``DEFAULT_EPISODE_CAP`` steps (``episode_cap``), unless ``kwargs`` gives
    Gymnasium's ``max_episode_steps``."""

    id: str = DEFAULT_ENV_ID
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    package: str | None = None
    solved: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "kwargs", dict(self.kwargs))  # a private copy
        for key, value in self.kwargs.items():
            # NaN passes an env's own range checks (LunarLander's wind_power) and
            # then hangs or poisons every episode; no env keyword needs one.
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"kwargs.{key}", f"expected a finite number, got {value}")

    def registered(self) -> gym.envs.registration.EnvSpec:
        """Gymnasium's registration of the env (its package imported first)."""
        if self.package is not None:
            importlib.import_module(self.package)
        return gym.spec(self.id)

    def episode_cap(self, registered: gym.envs.registration.EnvSpec | None = None) -> int | None:
        """The steps an episode is cut at where the env's registration sets no
        limit and the space none either (``DEFAULT_EPISODE_CAP``); None otherwise."""
        registered = registered or self.registered()
        if self.kwargs.get("max_episode_steps") is not None or registered.max_episode_steps:
            return None
        return DEFAULT_EPISODE_CAP

    def make(self, *, checks: bool = True, **extra: Any) -> gym.Env:
        """A fresh environment. ``extra`` is for things like ``render_mode``.

        ``checks=False`` leaves out the two wrappers ``gym.make`` adds that only
        check how the env is used (``OrderEnforcing``: no step before a reset;
        ``PassiveEnvChecker``: the first reset's and step's outputs against the
        spaces): the same env, the same values, about 1 us less a step. For the
        trainers' own envs, which always reset first; the population engine
        keeps the checks on its first member's env, so a plugin env's warnings
        still come once."""
        registered = self.registered()
        kwargs = dict(self.kwargs)
        cap = self.episode_cap(registered)
        if cap is not None:  # kwargs' own max_episode_steps is none: the cap takes its place
            kwargs["max_episode_steps"] = cap
        if not checks:
            registered = replace(registered, order_enforce=False)
            extra = {**extra, "disable_env_checker": True}
        instance = gym.make(registered, **kwargs, **extra)
        space = instance.unwrapped.action_space
        if type(space) is gym.spaces.Discrete:
            instance.unwrapped.action_space = QuickDiscrete(space)
        return instance

    @property
    def solved_threshold(self) -> float | None:
        """The return that counts as solved: the space's own, or the env's
        ``reward_threshold`` (200 for LunarLander), or None when it has none."""
        if self.solved is not None:
            return self.solved
        threshold = self.registered().reward_threshold
        return None if threshold is None else float(threshold)

    def dims(self) -> tuple[int, int]:
        """The observation size and the number of (discrete) actions."""
        probe = self.make()
        try:
            return env_dims(probe)
        finally:
            probe.close()

    def to_dict(self) -> dict[str, Any]:
        optional = {"package": self.package, "solved": self.solved}
        return {"id": self.id, "kwargs": dict(self.kwargs),
                **{key: value for key, value in optional.items() if value is not None}}  # fmt: skip


@dataclass(frozen=True)
class EnvNeeds:
    """The environments an agent can run on, checked before anything runs
    (``AgentSpec.env_problem``) rather than by every trial failing.

    Every agent here picks one of n actions, so they need a ``Discrete`` action
    space. DQN's networks take one flat vector. The heuristics and the binned and
    linear learners read LunarLander's observation by position (x, y, ..., the
    leg flags) and MCTS saves and restores its Box2D world, so they need
    LunarLander itself (with any kwargs that keep its actions discrete).
    """

    discrete_actions: bool = True
    flat_observations: bool = False
    lunar_lander: bool = False

    def problem(self, agent: str, env_id: str, instance: gym.Env) -> str | None:
        """Why ``agent`` cannot run on ``instance`` (built from ``env_id``), or None."""
        actions, observations = instance.action_space, instance.observation_space
        if self.discrete_actions and not isinstance(actions, gym.spaces.Discrete):
            return f"{agent} needs a discrete action space; {env_id} has {clip(str(actions))}"
        if self.flat_observations and len(observations.shape or ()) != 1:
            return (
                f"{agent} needs a flat observation vector; {env_id} has {clip(str(observations))}"
            )
        if self.lunar_lander and not _is_lunar_lander(instance):
            return f"{agent} needs LunarLander; {env_id} is {type(instance.unwrapped).__name__}"
        return None


def _is_lunar_lander(instance: gym.Env) -> bool:
    from gymnasium.envs.box2d.lunar_lander import LunarLander  # needs Box2D: only when asked

    return isinstance(instance.unwrapped, LunarLander)


def derive_seed(*parts: int) -> int:
    """A 32-bit seed mixed from integers (numpy's SeedSequence): the one way a seed
    is derived from others, in a sweep (``sweeper.space.seeding``) and in a PBT
    population (``agents.pbt``).

    >>> derive_seed(1, 0, 0) == derive_seed(1, 0, 0) != derive_seed(1, 0, 1)
    True
    """
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1)[0])


def format_bytes(size: int | float) -> str:
    """A memory size in binary units with one decimal: ``1.5 TiB``."""
    units = ("bytes", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB")
    if size >= 1024 ** len(units):
        return "over 1024 EiB"
    exponent = 0
    while size >= 1024 and exponent < len(units) - 1:
        size, exponent = size / 1024, exponent + 1
    return f"{size:.0f} bytes" if exponent == 0 else f"{size:.1f} {units[exponent]}"


def machine_memory() -> int | None:
    """This machine's physical memory in bytes, or None where the OS does not say."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):  # no sysconf (Windows) or no such name
        return None


def trial_memory(config: Any, obs_dim: int, n_actions: int) -> dict[str, int]:
    """What one trial of ``config`` allocates, in bytes by part (``{"replay buffer": ...}``).

    A config declares it with ``memory_parts(obs_dim, n_actions)``; an agent
    whose memory does not grow with its hyperparameters has none (empty)."""
    parts = getattr(config, "memory_parts", None)
    return dict(parts(obs_dim, n_actions)) if parts is not None else {}


def memory_problem(parts: Mapping[str, int], available: int | None) -> str | None:
    """Why a trial allocating ``parts`` cannot fit in ``available`` bytes, or None."""
    total = sum(parts.values())
    if available is None or total <= available:
        return None
    detail = ", ".join(f"{name} {format_bytes(size)}" for name, size in parts.items())
    return (
        f"a trial would need {format_bytes(total)} of memory ({detail}), "
        f"this machine has {format_bytes(available)}"
    )


@dataclass(frozen=True)
class Budget:
    """How long one run may train. Whichever limit is reached first ends it.

    ``stop_above`` / ``stop_below`` end the run early once the mean return of
    the last ``window`` training episodes crosses them (Kancharla stopped at
    200 and -700 over 100 episodes). The window must be full before they apply.
    """

    max_steps: int | None = None
    max_episodes: int | None = None
    stop_above: float | None = None
    stop_below: float | None = None
    window: int = 100

    def __post_init__(self) -> None:
        if self.max_steps is None and self.max_episodes is None:
            raise ValueError("a budget needs max_steps or max_episodes")
        for name in ("max_steps", "max_episodes"):
            value = getattr(self, name)
            if value is not None and value <= 0:
                raise ValueError(f"{name} must be positive, got {value}")
        if self.window <= 0:
            raise ValueError(f"window must be positive, got {self.window}")

    def stop_reason(self, steps: int, scores: list[float]) -> str | None:
        """Why a run with these totals must stop now, or None to go on."""
        if self.max_steps is not None and steps >= self.max_steps:
            return "max_steps"
        if self.max_episodes is not None and len(scores) >= self.max_episodes:
            return "max_episodes"
        if len(scores) >= self.window and (
            self.stop_above is not None or self.stop_below is not None
        ):
            recent = float(np.mean(scores[-self.window :]))
            if self.stop_above is not None and recent >= self.stop_above:
                return "stop_above"
            if self.stop_below is not None and recent <= self.stop_below:
                return "stop_below"
        return None

    def after_step(
        self, steps: int, scores: list[float], ended: bool, reporter: Reporter
    ) -> str | None:
        """Why a run stops after an env step, or None. Budgets are checked when
        an episode ends or the step limit is hit; a reporter may stop a run
        ("pruned") at an episode's end."""
        if not ended and steps != self.max_steps:
            return None
        reason = self.stop_reason(steps, scores)
        if reason is None and ended and reporter.should_stop():
            return "pruned"
        return reason

    def to_dict(self) -> dict[str, Any]:
        return {
            "max_steps": self.max_steps,
            "max_episodes": self.max_episodes,
            "stop_above": self.stop_above,
            "stop_below": self.stop_below,
            "window": self.window,
        }


@dataclass(frozen=True)
class Checkpoints:
    """Greedy evaluations during training: at each of ``steps`` (env steps), the
    run's greedy policy plays ``episodes`` episodes seeded ``seed``, ``seed + 1``...
    (the same episodes for every run that shares them), and its reporter gets
    the mean (``Reporter.checkpoint``). The population engine runs them."""

    steps: tuple[int, ...]
    episodes: int = 10
    seed: int = 0

    def __post_init__(self) -> None:
        if any(s <= 0 for s in self.steps) or list(self.steps) != sorted(set(self.steps)):
            raise ValueError(f"checkpoint steps must be positive and ascending, got {self.steps}")
        if self.episodes <= 0:
            raise ValueError(f"checkpoint episodes must be positive, got {self.episodes}")

    def to_dict(self) -> dict[str, Any]:
        return {"steps": list(self.steps), "episodes": self.episodes, "seed": self.seed}


@dataclass(frozen=True)
class Schedule:
    """A run's hyperparameters changing as it trains, as a PBT member's did
    (``agents.pbt.replay_schedule``): at each ``(steps, seed, changes)``, in env
    steps ascending, its running episode is cut as a time limit would cut it, its
    env reset with ``seed``, and its config changed by ``changes`` (possibly
    none), as a PBT round does. The population engine applies it; its learner
    must offer ``inherit``."""

    rounds: tuple[tuple[int, int, dict[str, Any]], ...]

    def __post_init__(self) -> None:
        steps = [s for s, _, _ in self.rounds]
        if any(s <= 0 for s in steps) or steps != sorted(set(steps)):
            raise ValueError(f"schedule steps must be positive and ascending, got {steps}")

    def to_dict(self) -> dict[str, Any]:
        return {"rounds": [[s, seed, dict(c)] for s, seed, c in self.rounds]}


class Reporter(Protocol):
    """How a run tells the outside world its progress, and learns it should stop.

    Agents call ``report(mean return of the last 100 episodes, episodes
    finished, env steps taken)`` after every episode and stop when
    ``should_stop()`` turns true.

    A run trained with ``Checkpoints`` (population-engine runs) also calls
    ``checkpoint(steps, mean greedy return)`` at each, and stops when that
    returns True: how a multi-fidelity pruner compares runs at equal compute on
    a greedy evaluation. A reporter without that method never stops one there.

    ``EpisodeLog`` also hands a reporter that has an ``episode(Episode)`` method
    every finished episode in full (a reporter without it gets only ``report``).
    """

    def report(self, value: float, episodes: int, steps: int) -> None: ...

    def should_stop(self) -> bool: ...


@dataclass(frozen=True)
class Episode:
    """One finished episode, as a reporter's optional ``episode(Episode)`` gets it
    (the sweeper writes it to TensorBoard): its return and length, the mean of the
    last ``PROGRESS_WINDOW`` of each, the run's env steps so far, its mean loss
    (NaN: no learning step) and exploration rate (None: the agent has none)."""

    steps: int
    episode_return: float
    length: int
    mean_return: float
    mean_length: float
    loss: float = math.nan
    exploration: float | None = None


class NullReporter:
    """A reporter that records nothing and never stops a run."""

    def report(self, value: float, episodes: int, steps: int) -> None:
        pass

    def should_stop(self) -> bool:
        return False

    def checkpoint(self, steps: int, score: float) -> bool:
        return False


class Policy(Protocol):
    """A greedy policy: one action per observation row.

    A policy that plans in the environment itself (MCTS) sets ``needs_env``
    and provides ``act_env(env, obs) -> action``; evaluation then calls that.
    """

    def act(self, observations: np.ndarray) -> np.ndarray: ...


def use_one_core() -> None:
    """One thread for torch and one for numpy's BLAS, in this process: a worker is
    one core's worth of work, and BLAS pools of two threads in two workers on two
    cores slow each other down (a [4, 128, 128] matmul took twice as long).

    SciPy's OpenBLAS, which the compiled passes of ``agents.kernels`` call through
    numba, is loaded first, so that the limit covers it too: a library loaded after
    the limit keeps its own pool of threads, and a matmul split over threads sums
    in another order, which would make a run depend on the machine's core count."""
    import scipy.linalg.cython_blas  # noqa: F401  (loads SciPy's OpenBLAS)

    torch.set_num_threads(1)
    threadpool_limits(1)


# The episodes a run's progress is the mean of, for its reporter and ``last100_mean``.
PROGRESS_WINDOW = 100


@dataclass
class RunResult:
    """Everything one training run produced, in memory."""

    scores: np.ndarray  # return of every training episode
    losses: np.ndarray | None  # mean TD loss of every episode (NaN: no update); None: no learning
    steps: int
    stop_reason: str
    wall_time_s: float
    policy: Policy
    weights: dict[str, torch.Tensor] | None = None
    # (env steps, mean greedy return) at each of its ``Checkpoints`` it reached
    checkpoints: list[tuple[int, float]] = field(default_factory=list)
    # the run's env steps at the end of each training episode (None: not recorded)
    episode_steps: np.ndarray | None = None

    @property
    def episodes(self) -> int:
        return len(self.scores)

    def problem(self, budget: Budget) -> str | None:
        """Why this cannot be the result of a run under ``budget``, or None: a plugin's
        ``train`` may return anything, and an impossible count (``steps = 10**30``)
        must fail its own trial, not the files, the study or TensorBoard after it."""
        steps, scores = self.steps, self.scores
        if type(steps) is not int or steps < 0:
            return f"steps: expected a whole number of env steps, got {clip(repr(steps))}"
        if budget.max_steps is not None and steps > budget.max_steps:
            return (f"steps: it trained {steps:,} env steps, beyond its budget of "
                    f"{budget.max_steps:,}")  # fmt: skip
        if not (isinstance(scores, np.ndarray) and scores.ndim == 1
                and scores.dtype.kind in "biuf"):  # fmt: skip
            return "scores: expected a 1-d array of episode returns"
        if budget.max_episodes is not None and len(scores) > budget.max_episodes:
            return (f"scores: {len(scores):,} episodes, beyond its budget of "
                    f"{budget.max_episodes:,}")  # fmt: skip
        losses = self.losses
        if losses is not None and not (isinstance(losses, np.ndarray) and losses.ndim == 1
                                       and losses.dtype.kind in "biuf"
                                       and len(losses) == len(scores)):  # fmt: skip
            return "losses: expected None or a 1-d array of numbers, one for each episode"
        weights = self.weights
        if weights is not None and not (
            isinstance(weights, dict)
            and all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in weights.items())
        ):
            return "weights: expected None or a dict of names -> torch tensors (a state_dict)"
        if not isinstance(self.stop_reason, str):
            return f"stop_reason: expected a string, got {clip(repr(self.stop_reason))}"
        return None

    @property
    def last100_mean(self) -> float:
        if len(self.scores) == 0:
            return math.nan
        return float(np.mean(self.scores[-PROGRESS_WINDOW:]))

    @property
    def best100_mean(self) -> float:
        """The best mean of ``PROGRESS_WINDOW`` consecutive training episodes (the
        peak of the moving average a training-curve plot draws); with fewer
        episodes, the mean of them all."""
        scores = np.asarray(self.scores, dtype=np.float64)
        if scores.size == 0:
            return math.nan
        if scores.size <= PROGRESS_WINDOW:
            return float(scores.mean())
        sums = np.convolve(scores, np.ones(PROGRESS_WINDOW), mode="valid")
        return float(sums.max() / PROGRESS_WINDOW)

    def steps_to(self, threshold: float) -> int | None:
        """The env steps at the end of the first episode at which the mean of the last
        ``PROGRESS_WINDOW`` training returns reached ``threshold`` (a full window, as
        "solved" is counted), or None: never, or its episodes' ends not recorded."""
        scores, ends = np.asarray(self.scores, dtype=np.float64), self.episode_steps
        if ends is None or len(ends) != scores.size or scores.size < PROGRESS_WINDOW:
            return None
        sums = np.convolve(scores, np.ones(PROGRESS_WINDOW), mode="valid")
        reached = np.flatnonzero(sums >= threshold * PROGRESS_WINDOW)
        return int(ends[reached[0] + PROGRESS_WINDOW - 1]) if reached.size else None


class EpisodeLog:
    """What every agent records as an episode ends: its return (and, for learners,
    its mean loss), then the mean of the last ``PROGRESS_WINDOW`` returns reported.
    ``scores`` is what a ``Budget`` reads to decide whether the run stops."""

    def __init__(self, reporter: Reporter | None = None, *, learns: bool = True) -> None:
        self.reporter = reporter or NullReporter()
        self.scores: list[float] = []
        self.losses: list[float] | None = [] if learns else None
        self.lengths: collections.deque[int] = collections.deque(maxlen=PROGRESS_WINDOW)
        self.steps_so_far = 0  # env steps at the end of the last episode
        self.ends: list[int] = []  # env steps at the end of each episode
        self.episode = getattr(self.reporter, "episode", None)

    def end_episode(self, total: float, steps: int, loss: float = math.nan,
                    exploration: float | None = None) -> None:  # fmt: skip
        """An episode of return ``total`` ended at ``steps`` env steps of the run."""
        self.scores.append(float(total))
        if self.losses is not None:
            self.losses.append(float(loss))
        recent = float(np.mean(self.scores[-PROGRESS_WINDOW:]))
        self.reporter.report(recent, len(self.scores), int(steps))
        if self.episode is not None:
            length = int(steps) - self.steps_so_far
            self.lengths.append(length)
            self.episode(Episode(int(steps), float(total), length, recent,
                                 sum(self.lengths) / len(self.lengths), float(loss),
                                 exploration))  # fmt: skip
        self.steps_so_far = int(steps)
        self.ends.append(self.steps_so_far)

    def after_step(self, budget: Budget, steps: int, ended: bool) -> str | None:
        """Why the run stops after this env step (``Budget.after_step``), or None."""
        return budget.after_step(steps, self.scores, ended, self.reporter)

    def result(self, steps: int, reason: str, start: float, policy: Policy,
               weights: dict[str, torch.Tensor] | None = None) -> RunResult:  # fmt: skip
        """The run's ``RunResult``; ``start`` is its ``time.perf_counter()`` at the start."""
        return RunResult(
            scores=np.asarray(self.scores, dtype=np.float64),
            losses=None if self.losses is None else np.asarray(self.losses, dtype=np.float64),
            steps=steps, stop_reason=reason, wall_time_s=time.perf_counter() - start,
            policy=policy, weights=weights, episode_steps=np.asarray(self.ends, dtype=np.int64),
        )  # fmt: skip


TrainFn = Callable[..., RunResult]
# load_policy(config, weights or None, env, seed) -> the greedy policy a trial left
PolicyLoader = Callable[..., Policy]


@dataclass(frozen=True)
class AgentSpec:
    """One entry of the agent registry."""

    name: str
    config_type: type
    train: TrainFn
    summary: str
    # learner(env) -> a stacked learner (agents.population), for agents that train
    # in the population engine (see agents.dqn); None trains their runs one by one.
    learner: Callable[[EnvSpec], Any] | None = None
    defaults: Mapping[str, Any] = field(default_factory=dict)  # overrides of config defaults
    default_budget: Budget = field(default_factory=lambda: Budget(max_steps=100_000))
    env_budgets: Mapping[str, Budget] = field(default_factory=dict)  # by env id, if it differs
    # Rebuilds a trained policy for `sweeper replay`; learners need their weights.pt.
    load_policy: PolicyLoader | None = None
    learns: bool = True
    needs: EnvNeeds = field(default_factory=EnvNeeds)  # the environments it can run on
    contract: int = AGENT_CONTRACT  # the contract version it was written for

    def budget_for(self, env: EnvSpec) -> Budget:
        """The budget a run gets when none is given: the env's own, or the default."""
        return self.env_budgets.get(env.id, self.default_budget)

    def env_problem(self, env_id: str, instance: gym.Env) -> str | None:
        """Why this agent cannot run on ``instance`` (built from ``env_id``), or None.
        The one rule for spaces (``env:``) and ``sweeper train --env``."""
        return self.needs.problem(self.name, env_id, instance)

    def memory_problem(self, config: Any, dims: tuple[int, int]) -> str | None:
        """Why one trial of ``config`` on an env of these ``(obs_dim, n_actions)``
        cannot fit in this machine's memory, or None. Every trial fails its
        allocation otherwise, after the sweep has started."""
        return memory_problem(trial_memory(config, *dims), machine_memory())

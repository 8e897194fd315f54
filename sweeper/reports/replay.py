"""Replaying a trial: rebuild its policy from its files, play greedy episodes, film them.

Episode ``i`` is reset with the trial's evaluation seed plus ``i``, as its
evaluation was, so a deterministic policy replays the returns of its
``eval.npy``. With a video folder, Gymnasium's ``RecordVideo`` writes one MP4
per episode (Gülsøy's inference step); the files are made in a temporary
folder and moved into place when complete. Every file of the trial is read
and checked before anything is played or filmed (``sweeper.results.artifacts``).
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents import ConfigError, EnvSpec, get_agent, make_config
from agents.base import AgentSpec, Policy
from agents.rollout import act_one
from agents.validation import bounded, validate
from sweeper.results import artifacts, trial_files
from sweeper.results.artifacts import DamagedFile
from sweeper.space import MAX_EVAL_EPISODES, build_env
from sweeper.space.schema import EnvDocument
from sweeper.space.seeding import MAX_SEED


class ReplayError(ValueError):
    """The trial cannot be replayed; the message says why."""


@dataclass
class Replay:
    returns: list[float]
    videos: list[Path]
    evaluated: np.ndarray | None  # the trial's own evaluation returns, to compare


def load_trial_policy(folder: Path) -> tuple[Policy, dict[str, Any]]:
    """The greedy policy a trial folder holds, and its config record.

    Every file is checked as it is read, before anything is played or filmed:
    one that does not fit (an unknown agent, weights of another network) is a
    ``DamagedFile`` naming it, never a crash deep in the agent or numpy."""
    record_path = folder / trial_files.CONFIG
    if not record_path.is_file():
        raise ReplayError(f"{folder}: no {trial_files.CONFIG} (not a finished trial)")
    record = trial_files.read_config(folder)
    agent, config, env = _trial_setup(record, record_path)
    if not agent.learns:
        return agent.load_policy(config, None, env, record["seed"]), record
    weights_path = folder / trial_files.WEIGHTS
    if not weights_path.is_file():
        raise ReplayError(f"{folder}: no {trial_files.WEIGHTS}; this {record['agent']} trial "
                          "left no trained weights to replay")  # fmt: skip
    weights = trial_files.read_weights(folder)
    try:
        return agent.load_policy(config, weights, env, record["seed"]), record
    except (KeyError, ValueError, TypeError, IndexError, RuntimeError) as error:
        # how each agent's loader meets tensors of another network or other names
        problem = f"does not fit this {record['agent']} trial's config ({error})"
        raise DamagedFile(weights_path, problem) from None


def _trial_setup(record: dict[str, Any], path: Path) -> tuple[AgentSpec, Any, EnvSpec]:
    """The agent, config and environment that ``config.json`` at ``path`` names."""
    try:
        agent = get_agent(record["agent"])
        config = make_config(record["agent"], record["config"])
    except ConfigError as error:
        raise DamagedFile(path, f"config.{error}") from None
    except ValueError as error:  # an unknown agent
        raise DamagedFile(path, str(error)) from None
    try:  # the rules a space's env: and a replay's seeds are held to
        env, _ = build_env(validate(EnvDocument, record["env"], "env"), (agent.name,))
        validate(bounded(0, MAX_SEED - MAX_EVAL_EPISODES), record["eval_seed"], "eval_seed")
    except ConfigError as error:
        raise DamagedFile(path, str(error)) from None
    return agent, config, env


def replay(folder: Path, episodes: int, video_dir: Path | None = None,
           seed: int | None = None) -> Replay:  # fmt: skip
    """Play ``episodes`` greedy episodes of the trial in ``folder``; with ``video_dir``
    (confined by the caller: ``artifacts.sweep_path``) film each into an MP4 there."""
    policy, record = load_trial_policy(folder)
    evaluated = trial_files.read_eval(folder)
    env_spec = EnvSpec(**record["env"])
    first = record["eval_seed"] if seed is None else seed
    if video_dir is None:
        return Replay(_play(policy, env_spec.make(), first, episodes), [], evaluated)
    with artifacts.writing(video_dir, "videos"):
        returns, videos = _film(policy, env_spec, first, episodes, video_dir)
    return Replay(returns, videos, evaluated)


def _play(policy: Policy, env: gym.Env, first: int, episodes: int) -> list[float]:
    """Greedy episodes, episode ``i`` reset with seed ``first + i``; closes ``env``."""
    returns = []
    try:
        for i in range(episodes):
            obs, _ = env.reset(seed=first + i)
            total, ended = 0.0, False
            while not ended:
                action = act_one(policy, env, obs)
                obs, reward, terminated, truncated, _ = env.step(action)
                total += float(reward)
                ended = terminated or truncated
            returns.append(total)
    finally:
        env.close()  # RecordVideo writes the last episode's file here
    return returns


def _film(policy: Policy, env_spec: EnvSpec, first: int, episodes: int,
          video_dir: Path) -> tuple[list[float], list[Path]]:  # fmt: skip
    """The episodes filmed in a temporary folder, each MP4 moved into ``video_dir``
    once complete; the temporary folder goes, whatever happens."""
    video_dir.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=video_dir, prefix=".recording-"))
    try:
        env = gym.wrappers.RecordVideo(env_spec.make(render_mode="rgb_array"),
                                       str(staging / "mp4"),
                                       episode_trigger=lambda _: True, name_prefix="episode",
                                       disable_logger=True)  # fmt: skip
        returns = _play(policy, env, first, episodes)
        videos = []
        for i, made in enumerate(sorted((staging / "mp4").glob("*.mp4"), key=_episode_number)):
            target = video_dir / f"episode-{i}-seed-{first + i}.mp4"
            made.replace(target)
            videos.append(target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return returns, videos


def _episode_number(path: Path) -> int:
    return int(path.stem.rsplit("-", 1)[-1])

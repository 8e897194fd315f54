"""Replaying a trial: rebuild its policy from its files, play greedy episodes, film them.

Episode ``i`` is reset with the trial's evaluation seed plus ``i``, as its
evaluation was, so a deterministic policy replays the returns of its
``eval.npy``. With a video folder, Gymnasium's ``RecordVideo`` writes one MP4
per episode (seed 001's inference step); the files are made in a temporary
folder and moved into place when complete.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents import EnvSpec, get_agent, make_config
from agents.base import Policy
from agents.rollout import act_one
from sweeper import artifacts


class ReplayError(ValueError):
    """The trial cannot be replayed; the message says why."""


@dataclass
class Replay:
    returns: list[float]
    videos: list[Path]
    evaluated: np.ndarray | None  # the trial's own evaluation returns, to compare


def load_trial_policy(folder: Path) -> tuple[Policy, dict[str, Any]]:
    """The greedy policy a trial folder holds, and its config record."""
    record_path = folder / "config.json"
    if not record_path.is_file():
        raise ReplayError(f"{folder}: no config.json (not a finished trial)")
    record = artifacts.read_json(record_path)
    agent = get_agent(record["agent"])
    config = make_config(record["agent"], record["config"])
    env = EnvSpec(**record["env"])
    weights_path = folder / "weights.pt"
    weights = None
    if agent.learns:
        if not weights_path.is_file():
            raise ReplayError(f"{folder}: no weights.pt; this {record['agent']} trial "
                              "left no trained weights to replay")  # fmt: skip
        weights = artifacts.load_weights(weights_path)
    return agent.load_policy(config, weights, env, record["seed"]), record


def replay(folder: Path, episodes: int, video_dir: Path | None = None,
           seed: int | None = None) -> Replay:  # fmt: skip
    policy, record = load_trial_policy(folder)
    env_spec = EnvSpec(**record["env"])
    first = record["eval_seed"] if seed is None else seed
    staging = None
    if video_dir is None:
        env = env_spec.make()
    else:
        video_dir.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(dir=video_dir, prefix=".recording-"))
        env = gym.wrappers.RecordVideo(env_spec.make(render_mode="rgb_array"),
                                       str(staging / "mp4"),
                                       episode_trigger=lambda _: True, name_prefix="episode",
                                       disable_logger=True)  # fmt: skip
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
    videos = []
    if staging is not None:
        for i, made in enumerate(sorted((staging / "mp4").glob("*.mp4"), key=_episode_number)):
            target = video_dir / f"episode-{i}-seed-{first + i}.mp4"
            made.replace(target)
            videos.append(target)
        shutil.rmtree(staging, ignore_errors=True)
    evaluated = np.load(folder / "eval.npy") if (folder / "eval.npy").exists() else None
    return Replay(returns, videos, evaluated)


def _episode_number(path: Path) -> int:
    return int(path.stem.rsplit("-", 1)[-1])

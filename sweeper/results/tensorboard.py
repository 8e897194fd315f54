"""TensorBoard event files, one run per trial, written as it trains.

``tensorboard --logdir results/<sweep>`` shows a sweep with no extra step: each
trial is the run ``tensorboard/search/<number>`` (or ``tensorboard/reruns/...``),
its x axis env steps, its scalars under the names Stable-Baselines3 and
CleanRL write, so dashboards and scripts made for either read these too:

    rollout/ep_rew_mean, rollout/ep_len_mean   mean of the last 100 episodes (SB3)
    rollout/exploration_rate                   epsilon, for agents that have one (SB3)
    train/loss, losses/td_loss                 the episode's mean loss (SB3, CleanRL)
    time/fps, charts/SPS                       env steps per second so far (SB3, CleanRL)
    charts/episodic_return, charts/episodic_length   every episode (CleanRL)
    sweep/objective                            the trial's objective, at its end

tensorboardX writes the files (its C CRC through the crc32c package): one
event of all an episode's values, queued to its writer thread. An event file is
an append-only log that TensorBoard reads up to its last whole record, so a
killed trial leaves a readable, shorter run (its retry is another trial, and
another run).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from agents.base import Episode

FLUSH_S = 30  # how stale a running trial's curves may be in TensorBoard
QUEUE = 1000  # events a writer holds before the trainer would wait for it


class TrialBoard:
    """The TensorBoard run of one trial; its writer opens at the first episode."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.writer = None
        self.start = time.perf_counter()

    def episode(self, episode: Episode) -> None:
        values = {
            "rollout/ep_rew_mean": episode.mean_return,
            "rollout/ep_len_mean": episode.mean_length,
            "charts/episodic_return": episode.episode_return,
            "charts/episodic_length": episode.length,
        }
        if math.isfinite(episode.loss):
            values["train/loss"] = values["losses/td_loss"] = episode.loss
        if episode.exploration is not None:
            values["rollout/exploration_rate"] = episode.exploration
        elapsed = time.perf_counter() - self.start
        if elapsed > 0:
            values["time/fps"] = values["charts/SPS"] = episode.steps / elapsed
        self._write(values, episode.steps)

    def close(self, objective: float | None = None, steps: int = 0) -> None:
        """The end of the trial: its objective, if it has one, then the file closed."""
        if objective is not None and math.isfinite(objective):
            self._write({"sweep/objective": objective}, steps)
        if self.writer is not None:
            self.writer.close()
            self.writer = None

    def _write(self, values: dict[str, float], steps: int) -> None:
        from tensorboardX.proto.summary_pb2 import Summary

        if self.writer is None:
            from tensorboardX import FileWriter

            self.folder.mkdir(parents=True, exist_ok=True)
            self.writer = FileWriter(str(self.folder), max_queue=QUEUE, flush_secs=FLUSH_S)
        summary = Summary(value=[Summary.Value(tag=tag, simple_value=float(value))
                                 for tag, value in values.items()])  # fmt: skip
        self.writer.add_summary(summary, int(steps))

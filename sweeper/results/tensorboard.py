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

tensorboardX's EventsWriter writes the files, in the trainer's own thread (its
C CRC through the crc32c package): one event of all an episode's values,
flushed every FLUSH_S seconds and at the trial's end. An event file is an
append-only log that TensorBoard reads up to its last whole record, so a
killed trial leaves a readable, shorter run (its retry is another trial, and
another run). TensorBoard is a view, never the results: a run that cannot be
written (a full disk) is given up with one warning and the trial goes on.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from agents.base import Episode

FLUSH_S = 30  # how stale a running trial's curves may be in TensorBoard


class TrialBoard:
    """The TensorBoard run of one trial; its file opens at the first episode."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.writer = None
        self.start = time.perf_counter()
        self.flushed = time.monotonic()
        self.given_up = False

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
        writer, self.writer = self.writer, None
        if writer is not None and not self.given_up:
            self._guarded(writer.close)

    def _write(self, values: dict[str, float], steps: int) -> None:
        if self.given_up:
            return
        self._guarded(lambda: self._append(values, steps))

    def _append(self, values: dict[str, float], steps: int) -> None:
        from tensorboardX.event_file_writer import EventsWriter
        from tensorboardX.proto.event_pb2 import Event
        from tensorboardX.proto.summary_pb2 import Summary

        if self.writer is None:
            self.folder.mkdir(parents=True, exist_ok=True)
            self.writer = EventsWriter(str(self.folder / "events"))
        summary = Summary(value=[Summary.Value(tag=tag, simple_value=float(value))
                                 for tag, value in values.items()])  # fmt: skip
        self.writer.write_event(Event(wall_time=time.time(), step=int(steps), summary=summary))
        if time.monotonic() - self.flushed >= FLUSH_S:
            self.writer.flush()
            self.flushed = time.monotonic()

    def _guarded(self, write) -> None:
        try:
            write()
        except OSError as error:
            self.given_up = True
            print(f"warning: {self.folder}: TensorBoard events not written, given up for "
                  f"this trial ({error})", file=sys.stderr, flush=True)  # fmt: skip

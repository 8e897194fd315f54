"""Each trial's TensorBoard run, read back with TensorBoard's own reader."""

from __future__ import annotations

import numpy as np
import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from agents.base import Episode
from sweeper import api
from sweeper.results.tensorboard import TrialBoard
from tests.test_api import SPACE as NOTEBOOK

SPACE = {**NOTEBOOK, "name": "board", "trials": 2, "seed": 6,
         "leaderboard": {"top": 1, "seeds": 1}}  # fmt: skip
SB3 = ["rollout/ep_rew_mean", "rollout/ep_len_mean", "rollout/exploration_rate", "train/loss",
       "time/fps"]  # fmt: skip
CLEANRL = ["charts/episodic_return", "charts/episodic_length", "losses/td_loss", "charts/SPS"]


def test_every_trial_writes_the_scalars_sb3_and_cleanrl_name(tmp_path):
    sweep = api.run(SPACE, tmp_path / "results", workers=1, plots=False)
    board = sweep.folder / "tensorboard"
    assert sorted(p.relative_to(board).as_posix() for p in board.glob("*/*")) == [
        "reruns/0", "search/0", "search/1"]  # fmt: skip
    for number in (0, 1):
        events = EventAccumulator(str(board / "search" / str(number)))
        events.Reload()
        assert set(SB3 + CLEANRL + ["sweep/objective"]) <= set(events.Tags()["scalars"])
        curves = sweep.curves(number)
        returns = [e.value for e in events.Scalars("charts/episodic_return")]
        assert returns == pytest.approx(curves["scores"].tolist(), abs=1e-3)  # every episode
        lengths = [e.value for e in events.Scalars("charts/episodic_length")]
        steps = [e.step for e in events.Scalars("charts/episodic_return")]
        assert np.diff([0, *steps]).tolist() == lengths  # x axis: env steps
        learning = curves["losses"][np.isfinite(curves["losses"])]
        assert [e.value for e in events.Scalars("losses/td_loss")] == pytest.approx(learning)
        epsilon = [e.value for e in events.Scalars("rollout/exploration_rate")]
        assert epsilon == sorted(epsilon, reverse=True) and 0 < epsilon[-1] < 1
        (objective,) = events.Scalars("sweep/objective")
        trial = next(t for t in sweep.view.search if t.number == number)
        assert objective.value == pytest.approx(trial.value) and objective.step == 1500


def test_a_run_that_cannot_be_written_is_given_up_and_the_trial_goes_on(tmp_path, capsys):
    blocker = tmp_path / "tensorboard"
    blocker.write_text("a file where the runs' folder would be")
    board = TrialBoard(blocker / "search" / "0")
    for steps in (10, 20):
        board.episode(Episode(steps, 1.0, 10, 1.0, 10.0, 0.5, 0.9))
    board.close(objective=3.0, steps=20)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "TensorBoard events not written, given up" in err

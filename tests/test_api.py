"""The Python API: a sweep from a dict, its results as DataFrames and arrays."""

from __future__ import annotations

import numpy as np
import pytest

from sweeper import api
from sweeper.space import SpaceError

SPACE = {
    "name": "notebook",
    "agent": "dqn",
    "trials": 3,
    "seed": 2,
    "budget": {"max_steps": 1500},
    "eval_episodes": 2,
    "fixed": {"buffer_size": 2000, "learning_starts": 200, "hidden_size": 16},
    "params": {"lr": [0.001, 0.0001]},
    "leaderboard": {"top": 2, "seeds": 2},
}


def test_a_sweep_from_a_dict_gives_its_leaderboard_and_curves(tmp_path):
    results = tmp_path / "results"
    sweep = api.run(SPACE, results, workers=1, plots=False)
    assert sweep.folder == (results / "notebook").resolve()
    assert sweep.table_kind == "leaderboard"
    board = sweep.leaderboard()
    assert len(board) == 2 and board["Runs"].tolist() == [2, 2]
    assert list(board["Average"]) == sorted(board["Average"], reverse=True)
    trials = sweep.trials()
    assert len(trials) == 3 and {"lr", "Score", "#"} <= set(trials.columns)

    curves = sweep.curves(0)
    assert set(curves) == {"scores", "losses", "eval"}
    assert len(curves["scores"]) == len(curves["losses"]) > 0 and len(curves["eval"]) == 2
    assert np.isfinite(curves["scores"]).all()
    assert len(sweep.curves(0, rerun=True)["eval"]) == 2
    with pytest.raises(ValueError, match="not a finished trial"):
        sweep.curves(99)

    again = api.open_sweep("notebook", results)  # as a later notebook would
    assert again.leaderboard().equals(board)
    assert "Leaderboard: top 2" in again.report()
    assert api.run(SPACE, results, workers=1, plots=False).leaderboard().equals(board)  # resumes


def test_a_bad_dict_is_one_line_and_writes_nothing(tmp_path):
    with pytest.raises(SpaceError) as raised:
        api.run({**SPACE, "params": {"lr": ["fast"]}}, tmp_path / "results")
    assert str(raised.value) == "<dict>: params.lr.choices[0]: expected a number, got 'fast'"
    assert not (tmp_path / "results").exists()
    with pytest.raises(ValueError, match=r"unknown sweep .nothing. in .*; existing sweeps: none"):
        api.open_sweep("nothing", tmp_path / "results")

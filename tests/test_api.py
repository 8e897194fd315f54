"""The Python API: a sweep from a dict, its results as DataFrames and arrays."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from sweeper import api
from sweeper.reports.report import SweepView
from sweeper.space import SpaceError
from tests.conftest import run_env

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
    for _, row in trials.iterrows():  # the training curve's moving average, last and best
        scores = np.load(sweep.folder / "trials" / str(row["#"]) / "scores.npy")
        window = np.convolve(scores, np.ones(100), "valid") / 100 if len(scores) > 100 else [
            scores.mean()]  # fmt: skip
        assert row["Train last 100"] == pytest.approx(scores[-100:].mean())
        assert row["Train best 100"] == pytest.approx(max(window))

    curves = sweep.curves(0)
    assert set(curves) == {"scores", "losses", "eval"}
    assert len(curves["scores"]) == len(curves["losses"]) > 0 and len(curves["eval"]) == 2
    assert np.isfinite(curves["scores"]).all()
    assert len(sweep.curves(0, rerun=True)["eval"]) == 2
    with pytest.raises(ValueError, match=r"has no search trial 99 \(numbered 0 to 2\)"):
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


# --- hostile arguments: each one documented error, with the CLI's bounds and words ---------

TINY = {**SPACE, "name": "tiny", "trials": 1, "budget": {"max_steps": 300}, "eval_episodes": 1,
        "fixed": {"buffer_size": 500, "learning_starts": 100, "hidden_size": 8},
        "params": {"lr": [0.001]}, "leaderboard": {"top": 0}}  # fmt: skip


def cli_error(capsys, argv: list[str]) -> str:
    """The one line ``sweeper`` prints for ``argv``, without its ``sweeper: error: --``."""
    from sweeper.cli import main

    assert main(argv) == 2
    line = capsys.readouterr().err.strip()
    assert "\n" not in line
    return line.removeprefix("sweeper: error: --")


def refused(call, *args, **kwargs) -> str:
    """The one line ``call`` refuses its arguments with: an ``ArgumentError`` (a ``ValueError``)."""
    with pytest.raises(ValueError) as raised:
        call(*args, **kwargs)
    assert isinstance(raised.value, api.ArgumentError)
    return str(raised.value)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> api.Sweep:
    """One finished trial, for the methods' arguments."""
    return api.run(TINY, tmp_path_factory.mktemp("tiny") / "results", workers=1, plots=False)


def test_a_script_without_a_main_guard_runs_as_written(tmp_path):
    # The README's example saved as a script: no `if __name__ == "__main__":`.
    # Spawned workers used to run it again, each refused with DriverBusy.
    space = {**TINY, "name": "nb", "trials": 2, "params": {"lr": [0.001, 0.0005]}}
    script = tmp_path / "nb.py"
    script.write_text(
        "from sweeper import api\n\n"
        f"sweep = api.run({space!r}, workers=2, plots=False)\n"
        "print('trials', len(sweep.trials()))\n"
        "print('file', __file__)\n"
    )
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=run_env(),
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    assert "DriverBusy" not in done.stderr and "Traceback" not in done.stderr
    assert "trials 2" in done.stdout
    assert f"file {script}" in done.stdout  # the script's own __main__ as it was


@pytest.mark.parametrize("given", [{"workers": 10**6}, {"workers": -3}, {"workers": 0},
                                   {"side_by_side": -1}, {"side_by_side": 0},
                                   {"side_by_side": 10**9}])  # fmt: skip
def test_workers_and_side_by_side_have_the_cli_flags_bounds(tmp_path, capsys, given):
    (key, value), results = next(iter(given.items())), tmp_path / "results"
    flag = key.replace("_", "-")
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY))
    expected = cli_error(capsys, ["run", str(path), "--results", str(results),
                                  f"--{flag}", str(value)])  # fmt: skip
    assert expected.startswith(f"{flag}: expected ")
    with pytest.raises(ValueError) as raised:
        api.run(TINY, results, plots=False, **given)
    assert str(raised.value) == key + expected.removeprefix(flag)
    assert isinstance(raised.value, api.ArgumentError) and raised.value.key == key
    assert not results.exists()


def test_population_is_side_by_sides_old_name(tmp_path):
    old_name = pytest.warns(DeprecationWarning, match=r"now side_by_side")
    with old_name, pytest.raises(api.ArgumentError, match=r"^side_by_side: expected a positive"):
        api.run(TINY, tmp_path / "results", plots=False, population=0)
    assert not (tmp_path / "results").exists()


@pytest.mark.parametrize(("call", "message"), [
    (lambda r: api.run(TINY, r, workers="two"), "workers: expected an integer, got 'two'"),
    (lambda r: api.run(TINY, r, workers=True), "workers: expected an integer, got True"),
    (lambda r: api.run(TINY, r, workers=2.5), "workers: expected an integer, got 2.5"),
    (lambda r: api.run(TINY, r, side_by_side=math.nan),
     "side_by_side: expected an integer, got nan"),
    (lambda r: api.run(TINY, r, progress="no"), "progress: expected true or false, got 'no'"),
    (lambda r: api.run(TINY, r, plots=None), "plots: expected true or false, got None"),
    (lambda r: api.run(TINY, 5), "results: expected a folder (a str or a Path), got int 5"),
    (lambda r: api.run(TINY, f"{r}\0x"), "results: expected a folder, got a path with a NUL "
                                         "character"),
    (lambda r: api.run(TINY, r, storage=5), "storage: expected a string, got 5"),
    (lambda r: api.run(5, r), "space: expected a Space, a space's name, a YAML file or a "
                              "mapping, got int 5"),
    (lambda r: api.create(TINY, b"results"), "results: expected a folder (a str or a Path), "
                                             "got bytes b'results'"),
    (lambda r: api.create(TINY, r, storage=["x"]), "storage: expected a string, got ['x']"),
    (lambda r: api.load(None), "source: expected a space's name, a YAML file or a mapping, "
                               "got nothing"),
    (lambda r: api.load({k: v for k, v in TINY.items() if k != "name"}, name=5),
     "name: expected a string, got 5"),
    (lambda r: api.load({k: v for k, v in TINY.items() if k != "name"}, name="../up"),
     "name: expected letters, digits, '_', '-' or '.' (at most 100), not starting with '.' "
     "or '-', got '../up'"),
    (lambda r: api.open_sweep(5, r), "name: expected a string, got 5"),
    (lambda r: api.open_sweep("tiny", 5), "results: expected a folder (a str or a Path), "
                                          "got int 5"),
])  # fmt: skip
def test_an_argument_of_the_wrong_kind_is_one_argument_error(tmp_path, call, message):
    results = tmp_path / "results"
    assert refused(call, results) == message
    assert not results.exists()


def test_a_sweeps_methods_refuse_bad_arguments_as_the_cli_does(tiny, capsys):
    expected = cli_error(capsys, ["report", "tiny", "--results", str(tiny.folder.parent),
                                  "--top", "0"])  # fmt: skip
    assert expected == "top: expected a positive integer, got 0"
    for call in (tiny.leaderboard, tiny.report):
        for top, message in ((0, expected), ("x", "top: expected an integer, got 'x'"),
                             (True, "top: expected an integer, got True")):  # fmt: skip
            assert refused(call, top) == message
    for number, message in (("x", "expected an integer, got 'x'"),
                            (-1, "expected a non-negative integer, got -1"),
                            (True, "expected an integer, got True"),
                            (1.5, "expected an integer, got 1.5")):  # fmt: skip
        assert refused(tiny.curves, number) == f"number: {message}"
    assert refused(tiny.curves, 0, rerun="yes") == "rerun: expected true or false, got 'yes'"
    for number in (1, 10**30, 10**5000):  # no such trial; nor a folder name of 5000 digits
        with pytest.raises(ValueError, match=r"^number: sweep tiny has no search trial "
                           r".* \(numbered 0 to 0\)$"):  # fmt: skip
            tiny.curves(number)
    with pytest.raises(ValueError, match=r"^number: sweep tiny has no re-run 0 \(none yet\)$"):
        tiny.curves(0, rerun=True)
    assert tiny.leaderboard(top=1).equals(tiny.leaderboard())  # good ones still work
    assert set(tiny.curves("0")) == {"scores", "losses", "eval"}


def test_lineage_of_a_sweep_without_pbt_says_it_has_no_populations(tiny):
    with pytest.raises(ValueError) as raised:
        tiny.lineage(0)
    assert str(raised.value) == ("sweep tiny has no PBT populations: its sampler is random, "
                                 "not pbt")  # fmt: skip


def test_lineage_of_a_population_that_is_not_there_is_one_line(tmp_path):
    from tests.test_pbt import PBT_SPACE

    space = api.load({**yaml.safe_load(PBT_SPACE), "name": "pbt"})
    empty = api.Sweep(SweepView(tmp_path / "pbt", space, [], []))
    with pytest.raises(ValueError, match=r"^number: sweep pbt has no search trial 0 \(none yet\)$"):
        empty.lineage(0)
    assert refused(empty.lineage, "x") == "number: expected an integer, got 'x'"

"""Damaged or tampered results folders, and paths that lead out of them.

Every command gives exactly one line on stderr naming the file or folder and
what is wrong, exits 2, never shows a traceback, and writes nothing outside
the results folder. Each test damages a copy of the smoke sweep, never the
shared one.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch

from sweeper.cli import main
from tests.conftest import SWEEPER, run_env
from tests.test_faults import mounts  # noqa: F401 - the tmpfs fixture


@pytest.fixture
def sweep(smoke: Path, tmp_path: Path) -> Path:
    """A copy of the smoke sweep, ``<tmp>/results/smoke``, to damage."""
    folder = tmp_path / "results" / "smoke"
    shutil.copytree(smoke, folder)
    return folder


def fails_in_one_line(capsys, *argv: str) -> str:
    """Run ``sweeper argv``: exit 2 and exactly one ``sweeper: error:`` line on stderr."""
    code = main(list(argv))
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("sweeper: error: ") and err.count("\n") == 1, err
    return err


class RunsCode:
    """Pickles as a call of ``os.mkdir(marker)``: loading it would run code."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (os.mkdir, (self.marker,))


def code_object(path: Path) -> None:  # torch.save's own archive, holding no tensors
    torch.save(RunsCode(path.parent / "code-ran"), path)


def text(path: Path) -> None:
    path.write_text("not this file\n")


def truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def object_array(path: Path) -> None:
    np.save(path, np.array([{"a": 1}, None], dtype=object), allow_pickle=True)


def cube(path: Path) -> None:
    np.save(path, np.zeros((2, 3, 4)))


def too_short(path: Path) -> None:
    np.save(path, np.ones(3))


def smaller_layers(path: Path) -> None:
    state = torch.load(path, weights_only=True)
    torch.save({name: tensor[:3] for name, tensor in state.items()}, path)


def other_tensors(path: Path) -> None:
    torch.save({"foo": torch.zeros(3)}, path)


def a_list(path: Path) -> None:
    torch.save([torch.zeros(3)], path)


def json_file(payload: object) -> Callable[[Path], None]:
    def write(path: Path) -> None:
        path.write_text(json.dumps(payload))

    return write


def edited(**changes: object) -> Callable[[Path], None]:
    def edit(path: Path) -> None:
        path.write_text(json.dumps({**json.loads(path.read_text()), **changes}))

    return edit


def seconds_as(value: object) -> Callable[[Path], None]:
    def edit(path: Path) -> None:  # the first run's seconds (json writes nan as NaN)
        runs = json.loads(path.read_text())
        runs[0]["seconds"] = value
        path.write_text(json.dumps(runs))

    return edit


REPLAY_CASES = [
    pytest.param("weights.pt", code_object,
                 "not a weights file (it holds objects other than tensors", id="weights-code"),
    pytest.param("weights.pt", text, "not a weights file (not an archive of torch.save)",
                 id="weights-text"),
    pytest.param("weights.pt", truncate, "not a weights file (truncated: the archive has no end)",
                 id="weights-truncated"),
    pytest.param("weights.pt", a_list, "not a weights file (expected names -> tensors, got list)",
                 id="weights-list"),
    pytest.param("weights.pt", smaller_layers,
                 "does not fit this dqn trial's config (layer 0: weights of shape (3, 8)",
                 id="weights-shapes"),
    pytest.param("weights.pt", other_tensors, "does not fit this dqn trial's config (not the "
                 "tensors of a 8->32->32->4 network: no 0.weight", id="weights-keys"),
    pytest.param("eval.npy", text, "not an array file (", id="eval-text"),
    pytest.param("eval.npy", object_array, "not an array file (Object arrays cannot be loaded",
                 id="eval-objects"),
    pytest.param("eval.npy", truncate, "not an array file (", id="eval-truncated"),
    pytest.param("eval.npy", cube, "expected a 1-d array of numbers, got float64 of shape "
                 "(2, 3, 4)", id="eval-3d"),
    pytest.param("config.json", edited(agent="nope"), "unknown agent 'nope'; known agents: dqn",
                 id="config-agent"),
    pytest.param("config.json", edited(config={"lr": "fast"}), "config.lr: expected a number",
                 id="config-value"),
    pytest.param("config.json", edited(env={"id": "NoSuchEnv-v0"}),
                 "env.id: unknown Gymnasium environment 'NoSuchEnv-v0'", id="config-env"),
    pytest.param("config.json", edited(seed="7"), "seed: expected an integer, got a string",
                 id="config-seed"),
    pytest.param("config.json", edited(eval_seed=-5), "eval_seed: expected a non-negative integer",
                 id="config-eval-seed"),
    pytest.param("config.json", edited(env={"id": "Pendulum-v1"}),
                 "env: dqn needs a discrete action space; Pendulum-v1 has Box(", id="config-box"),
    pytest.param("config.json", edited(env={"id": "LunarLander-v3",
                                            "kwargs": {"wind_power": float("inf")}}),
                 "env.kwargs.wind_power: expected a finite number", id="config-env-inf"),
    pytest.param("config.json", text, "not JSON (", id="config-text"),
    pytest.param("config.json", json_file({}), "no 'agent' in it", id="config-empty"),
    pytest.param("config.json", json_file([1]), "expected an object, got an array",
                 id="config-array"),
]  # fmt: skip


@pytest.mark.parametrize(("name", "damage", "problem"), REPLAY_CASES)
def test_replay_of_a_damaged_trial_file_is_one_line(sweep, capsys, name, damage, problem):
    path = sweep / "trials" / "0" / name
    damage(path)
    err = fails_in_one_line(capsys, "replay", "smoke", "--trial", "0", "--episodes", "1",
                            "--video", "--results", str(sweep.parent))  # fmt: skip
    assert f"{path}: {problem}" in err
    assert not (path.parent / "code-ran").exists()
    assert not (sweep / "videos").exists()  # everything is read before anything is filmed


def test_a_weights_file_torch_refuses_is_one_line_from_the_command(sweep):
    """In a process of its own: torch's warnings would be a second line on stderr."""
    path = sweep / "trials" / "0" / "weights.pt"
    code_object(path)
    done = subprocess.run([SWEEPER, "replay", "smoke", "--trial", "0", "--episodes", "1",
                           "--results", str(sweep.parent)], env=run_env(), capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert done.returncode == 2
    assert done.stderr == (f"sweeper: error: {path}: not a weights file (it holds objects "
                           "other than tensors; not loaded)\n")  # fmt: skip
    assert not (path.parent / "code-ran").exists()


PLOT_CASES = [
    pytest.param("scores.npy", truncate, "not an array file (", id="scores-truncated"),
    pytest.param("scores.npy", object_array, "not an array file (Object arrays cannot be loaded",
                 id="scores-objects"),
    pytest.param("scores.npy", cube, "expected a 1-d array of numbers", id="scores-3d"),
    pytest.param("losses.npy", text, "not an array file (", id="losses-text"),
    pytest.param("losses.npy", too_short, "3 losses for the ", id="losses-short"),
]  # fmt: skip


@pytest.mark.parametrize("command", [["plot"], ["report", "--html"]], ids=["plot", "html"])
@pytest.mark.parametrize(("name", "damage", "problem"), PLOT_CASES)
def test_plots_of_a_damaged_trial_file_are_one_line(sweep, capsys, command, name, damage,
                                                    problem):  # fmt: skip
    shutil.rmtree(sweep / "plots")  # else up-to-date pictures are kept, their files unread
    path = sweep / "trials" / "0" / name
    damage(path)
    err = fails_in_one_line(capsys, command[0], "smoke", *command[1:],
                            "--results", str(sweep.parent))  # fmt: skip
    assert f"{path}: {problem}" in err
    assert not (sweep / "report.html").exists()


SWEEP_RECORD_CASES = [
    pytest.param(text, "not JSON (", id="text"),
    pytest.param(json_file([1]), "expected an object, got an array", id="array"),
    pytest.param(json_file({"storage": None}), "no 'space' in it", id="no-space"),
    pytest.param(edited(storage=3), "storage: expected a string or null, got an integer",
                 id="storage-number"),
    pytest.param(edited(space=["agent", "dqn"]), "space: expected an object, got an array",
                 id="space-array"),
]  # fmt: skip


@pytest.mark.parametrize("command", ["report", "plot", "run"])
@pytest.mark.parametrize(("damage", "problem"), SWEEP_RECORD_CASES)
def test_a_damaged_sweep_record_is_one_line(sweep, capsys, command, damage, problem):
    path = sweep / "sweep.json"
    damage(path)
    before = path.read_bytes()
    err = fails_in_one_line(capsys, command, "smoke", "--results", str(sweep.parent))
    assert f"{path.name}: {problem}" in err and str(sweep) in err
    assert path.read_bytes() == before


def test_list_says_which_file_of_a_sweep_it_cannot_read(sweep, capsys):
    text(sweep / "sweep.json")
    assert main(["list", "--results", str(sweep.parent)]) == 0
    out = capsys.readouterr().out
    assert f"- smoke: cannot read ({sweep / 'sweep.json'}: not JSON (" in out


RUNS_CASES = [
    pytest.param(text, "not JSON (", id="text"),
    pytest.param(json_file({"seconds": 1}), "expected an array, got an object", id="object"),
    pytest.param(json_file([{"seconds": 1}]), "entry 0: not a run record (", id="few-fields"),
    pytest.param(json_file(["a run"]), "entry 0: not a run record (", id="string"),
    pytest.param(seconds_as("long"), "entry 0: seconds: expected a number of seconds, "
                 "got 'long'", id="seconds-text"),
    pytest.param(seconds_as(float("nan")), "entry 0: seconds: expected a number of seconds, "
                 "got nan", id="seconds-nan"),
    pytest.param(seconds_as(-5), "entry 0: seconds: expected a number of seconds, got -5",
                 id="seconds-negative"),
]  # fmt: skip


@pytest.mark.parametrize(("damage", "problem"), RUNS_CASES)
def test_a_damaged_runs_record_is_one_line_in_the_report(sweep, capsys, damage, problem):
    path = sweep / "runs.json"
    damage(path)
    err = fails_in_one_line(capsys, "report", "smoke", "--results", str(sweep.parent))
    assert f"{path}: {problem}" in err


def test_a_run_sets_a_damaged_runs_record_aside_and_starts_a_new_one(sweep, capsys):
    path = sweep / "runs.json"
    path.write_text('[{"started": "2026-01-01T00:00:00+00:00", "seco')
    damaged = path.read_bytes()
    assert main(["run", "smoke", "--results", str(sweep.parent), "--workers", "1"]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sweeper: warning: "), err
    assert "runs.json: not JSON (" in err and "set aside as runs.json.damaged" in err
    assert (sweep / "runs.json.damaged").read_bytes() == damaged
    runs = json.loads(path.read_text())
    assert len(runs) == 1 and runs[0]["outcome"] == "complete"


@pytest.fixture
def read_only_sweep(smoke: Path, mounts) -> Path:  # noqa: F811 - the fixture imported above
    """A copy of the smoke sweep (its plots not drawn yet) on a read-only tmpfs: as
    root, chmod does not stop writes."""
    where = mounts("ro", "20m")
    folder = where / "results" / "smoke"
    shutil.copytree(smoke, folder)
    shutil.rmtree(folder / "plots")
    done = subprocess.run(["mount", "-o", "remount,ro", str(where)], capture_output=True,
                          text=True)  # fmt: skip
    if done.returncode != 0:
        pytest.skip(f"cannot make the tmpfs read-only: {done.stderr.strip()}")
    return folder


@pytest.mark.parametrize(("argv", "folder", "what"), [
    (["report", "smoke", "--html"], "plots", "plots"),
    (["plot", "smoke"], "plots", "plots"),
    (["replay", "smoke", "--trial", "0", "--episodes", "1", "--video"], "videos/trial-0",
     "videos"),
], ids=["html", "plot", "video"])  # fmt: skip
def test_a_read_only_results_folder_is_one_line(read_only_sweep, capsys, argv, folder, what):
    err = fails_in_one_line(capsys, *argv, "--results", str(read_only_sweep.parent))
    assert f"{read_only_sweep / folder}: cannot write {what} there (Read-only file system)" in err


def contents(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@pytest.mark.parametrize("argv", [
    ["report", "{name}", "--html"],
    ["plot", "{name}"],
    ["replay", "{name}", "--trial", "0", "--episodes", "1", "--video"],
], ids=["html", "plot", "video"])  # fmt: skip
@pytest.mark.parametrize("relative", [True, False], ids=["dotdot", "absolute"])
def test_a_sweep_name_that_is_a_path_is_refused(sweep, capsys, argv, relative):
    elsewhere = sweep.parent.parent / "elsewhere"
    shutil.copytree(sweep, elsewhere)
    shutil.rmtree(elsewhere / "plots")
    before = contents(elsewhere)
    name = "../elsewhere" if relative else str(elsewhere)
    err = fails_in_one_line(capsys, *[a.format(name=name) for a in argv],
                            "--results", str(sweep.parent))  # fmt: skip
    assert f"sweep: expected the name of a sweep in {sweep.parent}, got {name!r}" in err
    assert contents(elsewhere) == before


@pytest.mark.parametrize(("link", "argv"), [
    ("plots", ["plot", "smoke"]),
    ("plots", ["report", "smoke", "--html"]),
    ("videos", ["replay", "smoke", "--trial", "0", "--episodes", "1", "--video"]),
], ids=["plot", "html", "video"])  # fmt: skip
def test_a_symlink_out_of_the_sweep_is_never_written_through(sweep, capsys, link, argv):
    outside = sweep.parent.parent / "outside"
    outside.mkdir()
    shutil.rmtree(sweep / link, ignore_errors=True)
    (sweep / link).symlink_to(outside)
    err = fails_in_one_line(capsys, *argv, "--results", str(sweep.parent))
    assert f"{sweep / link}" in err and f"leads outside {sweep.parent} (to {outside}" in err
    assert not list(outside.iterdir())


def test_a_sweep_with_a_symlinked_trials_folder_writes_no_trial_through_it(tmp_path):
    results, outside = tmp_path / "results", tmp_path / "outside"
    outside.mkdir()
    (results / "smoke").mkdir(parents=True)
    (results / "smoke" / "trials").symlink_to(outside)
    done = subprocess.run([SWEEPER, "run", "smoke", "--results", str(results), "--workers", "1"],
                          env=run_env(), capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("sweeper: error: ")
    assert f"leads outside {results} (to {outside}" in done.stderr
    assert not list(outside.iterdir())
    assert done.stdout == ""  # refused before anything ran
    assert sorted(p.name for p in (results / "smoke").iterdir()) == ["trials"]  # nothing written


def test_a_trial_folder_replays_but_films_only_inside_itself(sweep, capsys):
    trial = sweep.parent.parent / "trial"
    shutil.copytree(sweep / "trials" / "0", trial)
    assert main(["replay", str(trial), "--episodes", "1"]) == 0  # reading: any folder
    capsys.readouterr()
    outside = sweep.parent.parent / "outside"
    outside.mkdir()
    (trial / "videos").symlink_to(outside)
    err = fails_in_one_line(capsys, "replay", str(trial), "--episodes", "1", "--video")
    assert f"{trial / 'videos'} leads outside {trial} (to {outside})" in err
    assert not list(outside.iterdir())

"""What a user sees: progress lines, plots, replay videos, report formats, the HTML page."""

from __future__ import annotations

import io
import json
import shutil
import subprocess
from collections import Counter
from pathlib import Path

import imageio.v2 as imageio
import matplotlib.image
import numpy as np
import pandas as pd
import pytest

from sweeper.cli import main
from sweeper.reports.page import PAGE
from sweeper.reports.plots import SUMMARY_PLOTS, moving_average
from sweeper.reports.report import load_sweep, readable
from sweeper.results.standing import Standing
from sweeper.results.study import SEARCH
from sweeper.run.progress import (
    EtaClock,
    LiveStatus,
    ProgressDisplay,
    read_live,
    worker_line,
)
from tests.conftest import ROOT, SWEEPER, run_env

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def check_png(path: Path) -> None:
    assert path.read_bytes()[:8] == PNG_MAGIC, path
    height, width = matplotlib.image.imread(path).shape[:2]
    assert 300 <= width <= 3000 and 200 <= height <= 3000, (path, width, height)


def test_a_smoke_sweep_draws_every_plot(smoke):
    plots = smoke / "plots"
    # the smoke sweep has no pruner (tests/test_pruning.py), no PBT (tests/test_pbt.py)
    # and one objective (tests/test_objectives.py)
    not_its_own = {"checkpoints.png", "lineage.png", "pareto.png"}
    for name in SUMMARY_PLOTS.keys() - not_its_own:
        check_png(plots / name)
    assert not any((plots / name).exists() for name in not_its_own)
    view = load_sweep(smoke)
    for kind, trials in (("trials", view.search), ("reruns", view.reruns)):
        assert len(trials) == 4
        for trial in trials:
            check_png(plots / kind / f"{trial.number}.png")


def test_plot_redraws_only_what_is_out_of_date(smoke, capsys):
    assert main(["plot", "smoke", "--results", str(smoke.parent)]) == 0
    out = capsys.readouterr().out
    assert "8 per-trial pictures (0 new)" in out
    assert "leaderboard.png" in out and "importances.png" in out


def test_moving_average_is_the_mean_of_the_last_100():
    values = np.arange(250, dtype=float)
    average = moving_average(values)
    assert average[0] == 0 and average[9] == pytest.approx(4.5)
    assert average[249] == pytest.approx(values[150:].mean())


def test_replay_with_video_writes_mp4s_of_the_evaluated_episodes(smoke, capsys):
    assert main(["replay", "smoke", "--trial", "0", "--episodes", "2", "--video",
                 "--results", str(smoke.parent)]) == 0  # fmt: skip
    out = capsys.readouterr().out
    evaluated = np.load(smoke / "trials" / "0" / "eval.npy")
    for i in range(2):  # the same seeds as its evaluation: the same returns
        assert f"episode {i}: return {evaluated[i]:.2f} (its evaluation: {evaluated[i]:.2f})" in out
    videos = sorted((smoke / "videos" / "trial-0").glob("*.mp4"))
    assert len(videos) == 2 and all(f"video: {v}" in out for v in videos)
    reader = imageio.get_reader(str(videos[0]), "ffmpeg")
    frames = [frame for frame in reader]  # not list(): the reader reports an infinite length
    reader.close()
    assert len(frames) > 10 and frames[0].shape == (400, 600, 3)
    assert frames[0].std() > 0  # a picture, not a blank
    assert not list((smoke / "videos").glob("**/.recording-*"))  # nothing half-made left


def test_replay_of_a_learner_without_weights_is_a_clear_error(smoke, tmp_path, capsys):
    trial = tmp_path / "trial"
    shutil.copytree(smoke / "trials" / "1", trial)
    (trial / "weights.pt").unlink()
    assert main(["replay", str(trial)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no weights.pt" in err and str(trial) in err


def test_replay_needs_a_trial_number_for_a_sweep(smoke, capsys):
    assert main(["replay", "smoke", "--results", str(smoke.parent)]) == 2
    assert "--trial" in capsys.readouterr().err


def test_report_takes_the_space_file_a_sweep_was_run_from(smoke, tmp_path, capsys):
    # `sweeper run my_space.yaml` then `sweeper report my_space.yaml`: the file names its sweep
    space = ROOT / "search_spaces" / "smoke.yaml"
    assert main(["report", str(space), "--results", str(smoke.parent)]) == 0
    assert capsys.readouterr().out.startswith("sweep smoke (dqn")
    renamed = tmp_path / "elsewhere.yaml"  # a space file whose sweep was never run
    renamed.write_text(space.read_text())
    assert main(["report", str(renamed), "--results", str(smoke.parent)]) == 2
    assert "unknown sweep 'elsewhere' in" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "missing.yaml"), "--results", str(smoke.parent)]) == 2
    assert "missing.yaml: file: no such search space file" in capsys.readouterr().err


def report(smoke: Path, capsys, *args: str) -> str:
    assert main(["report", "smoke", "--results", str(smoke.parent), *args]) == 0
    return capsys.readouterr().out


def parse_markdown(text: str) -> pd.DataFrame:
    rows = [[c.strip() for c in line.strip("|").split(" | ")] for line in text.splitlines()]
    return pd.DataFrame(rows[2:], columns=rows[0])


def test_every_report_format_holds_the_same_rows(smoke, capsys):
    board = pd.read_csv(smoke / "leaderboard.csv")
    from_csv = pd.read_csv(io.StringIO(report(smoke, capsys, "--format", "csv")))
    pd.testing.assert_frame_equal(from_csv, board)
    payload = json.loads(report(smoke, capsys, "--format", "json"))
    assert payload["table"] == "leaderboard" and payload["sweep"] == "smoke"
    from_json = pd.DataFrame(payload["rows"], columns=payload["columns"])
    pd.testing.assert_frame_equal(from_json, board, check_dtype=False)
    assert payload["interval"] == "a 95% Student's t interval of the mean over the runs"
    assert "88% to 94%" in payload["interval_coverage"]
    from_markdown = parse_markdown(report(smoke, capsys, "--format", "markdown"))
    # For a person: each interval in one cell, its ends two decimals apart from the csv's
    shown = readable(board)
    assert list(from_markdown.columns) == list(shown.columns)
    assert "95% CI" in shown.columns and "CI low" not in shown.columns
    assert len(from_markdown) == len(board)
    for i, row in board.iterrows():
        assert from_markdown["95% CI"][i] == f"[{row['CI low']:.2f}, {row['CI high']:.2f}]"
        hits = round(row["Solved rate"] * row["Runs"])
        assert from_markdown["Solved runs"][i] == (
            f"{hits}/{row['Runs']} [{row['Solved low']:.2f}, {row['Solved high']:.2f}]"
        )
    for column in shown.columns:  # two decimals for scores, parameters as written
        expected = shown[column]
        if expected.dtype.kind == "f":
            got = from_markdown[column].replace("-", "nan").astype(float)
            np.testing.assert_allclose(got, expected, atol=0.005)
        else:
            assert from_markdown[column].tolist() == expected.astype(str).tolist()
    table = report(smoke, capsys)
    assert all(f"{v:.2f}" in table for v in board["Average"])
    assert "plots:" in table


def test_a_bad_format_is_one_line(smoke, capsys):
    assert main(["report", "smoke", "--results", str(smoke.parent), "--format", "xml"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--format" in err and "markdown" in err


def test_compare_puts_two_sweeps_side_by_side(smoke, tmp_path, capsys):
    results = tmp_path / "results"
    shutil.copytree(smoke, results / "smoke")
    assert main(["run", "smoke", "--name", "smoke_again", "--results", str(results)]) == 0
    capsys.readouterr()
    assert main(["report", "smoke", "--compare", "smoke_again", "--results", str(results),
                 "--format", "csv"]) == 0  # fmt: skip
    frame = pd.read_csv(io.StringIO(capsys.readouterr().out))
    board = pd.read_csv(smoke / "leaderboard.csv")
    assert len(frame) == len(board)  # the same sweep again: the same configurations
    # Same seeds, same machine: the re-run sweep scores every configuration identically.
    np.testing.assert_allclose(frame["Score smoke"], frame["Score smoke_again"])
    assert (frame["Score smoke_again - smoke"] == 0).all()
    assert sorted(frame["Score smoke"]) == sorted(board["Average"])
    # The same runs on both sides: a difference interval around 0, even odds.
    assert ((frame["CI low"] < 0) & (frame["CI high"] > 0)).all()
    assert (frame["P(smoke_again better)"] == 0.5).all()
    assert main(["report", "smoke", "--compare", "smoke_again", "--results", str(results)]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "winners: smoke_again's first" in out and "not separated" in out
    assert "P(smoke_again's run beats smoke's) = 0.50" in out


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def test_the_html_page_opens_in_a_real_browser(smoke, capsys):
    browser = chromium()
    if browser is None:
        pytest.skip("Chromium is not installed (`make test` installs Debian's chromium as root)")
    out = report(smoke, capsys, "--html")
    page = smoke / PAGE
    assert f"page: {page}" in out
    text = page.read_text()
    assert "http://" not in text and "https://" not in text  # self-contained: opens offline
    dom = subprocess.run(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
         "--no-first-run", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", f"--user-data-dir={smoke.parent / 'chromium-profile'}",
         "--virtual-time-budget=10000", "--dump-dom", page.as_uri()],
        capture_output=True, text=True, timeout=120, check=True,
    ).stdout  # fmt: skip
    board = pd.read_csv(smoke / "leaderboard.csv")
    body = dom[dom.index("<body") : dom.index(">", dom.index("<body"))]
    # all but checkpoints.png, lineage.png and pareto.png: no pruner, no PBT, one objective
    images = len(SUMMARY_PLOTS) - 3
    # The browser decoded every embedded picture...
    assert f'data-images-loaded="{images}"' in body and f'data-images="{images}"' in body
    # ...and shows one leaderboard row per configuration and one row per search trial.
    leaderboard = dom[dom.index('<table id="leaderboard"') : dom.index("</table>")]
    assert leaderboard.count('<tr class="row') == len(board)
    for value in board["Average"]:
        assert f"{value:.2f}" in leaderboard
    for _, row in board.iterrows():  # each interval in one cell, and the rows tied with rank 1
        assert f"[{row['CI low']:.2f}, {row['CI high']:.2f}]" in leaderboard
    assert (
        leaderboard.count('<tr class="row tied') + leaderboard.count('<tr class="row solved tied')
        == (board["vs 1st"] == "tied").sum()
    )
    assert dom.count('<p class="verdict">') == 2
    assert dom.count('<tr class="trial">') == 4
    assert dom.count('href="plots/trials/') == 4


def test_live_status_files_and_worker_lines(tmp_path):
    from agents import Budget

    status = LiveStatus(tmp_path, "host:123", every=0.0)
    status.track(SEARCH, 5, "experiment 1, trial 6", Budget(max_steps=1000))
    status.track(SEARCH, 6, "experiment 1, trial 7", Budget(max_steps=1000))
    status.update(5, -120.0, 10, 500)
    status.update(6, 35.5, 12, 250)
    (record,) = read_live(tmp_path)
    line = worker_line(record)
    assert "2 search trials (#5-#6)" in line and "episodes 10-12" in line
    assert "best 35.5 (#6)" in line and "38% of budget" in line
    status.drop(5)
    line = worker_line(read_live(tmp_path)[0])
    assert "experiment 1, trial 7 (#6), episode 12, last-100 mean 35.5, 25% of budget" in line
    status.close()
    assert read_live(tmp_path) == []


def phase_standing(planned: int, finished: int, done_units: float) -> Standing:
    return Standing(phase=SEARCH, planned=planned, finished=finished, running=0, pruned=0,
                    pruned_reasons=Counter(), failed=0, best=None,
                    done_units=done_units)  # fmt: skip


def population(worker: str, numbers: range, steps: int) -> dict:
    trials = [{"number": n, "steps": steps, "max_steps": 1000} for n in numbers]
    return {"worker": worker, "phase": SEARCH, "trials": trials}


def test_the_eta_waits_for_the_slowest_population():
    clock = EtaClock()
    assert clock.eta(phase_standing(75, 0, 0.0), [], now=0.0) is None  # starts the clock
    # 40 min on, 70 of 75 trials done; the last 5 train in one worker's population.
    live = [population("w1", range(70, 75), 100), {"worker": "w2", "phase": SEARCH, "trials": []}]
    # The population has no rate of its own yet: the phase's rate alone.
    eta = clock.eta(phase_standing(75, 70, 70.5), live, now=2400.0)
    assert eta == pytest.approx(4.5 * 2400 / 70.5)
    live[0] = population("w1", range(70, 75), 200)
    # The phase's rate says 2.3 min; the population, at 10% of its budget a minute,
    # needs 8 more minutes.
    assert clock.eta(phase_standing(75, 70, 71.0), live, now=2460.0) == pytest.approx(480.0)
    # With many trials still to run, the phase's rate gives the longer time, and it stands.
    clock = EtaClock()
    clock.eta(phase_standing(75, 0, 0.0), [population("w1", range(0, 32), 0)], now=0.0)
    live = [population("w1", range(0, 32), 100)]
    assert clock.eta(phase_standing(75, 0, 3.2), live, now=60.0) == pytest.approx(71.8 / 3.2 * 60)


def test_a_population_keeps_its_clock_until_a_new_one_starts():
    clock = EtaClock()
    left = clock.population_left
    assert left(population("w1", range(0, 32), 100), now=0.0) is None
    # A trial leaving early (pruned, diverged) keeps the population's clock: 10% a minute.
    assert left(population("w1", range(1, 32), 200), now=60.0) == pytest.approx(480)
    # The worker's next population has no rate yet, however far the last one went.
    assert left(population("w1", range(32, 64), 900), now=120.0) is None
    assert left(population("w1", range(32, 64), 950), now=180.0) == pytest.approx(60)


def test_a_trial_admitted_into_a_running_population_gets_its_neighbours_rate():
    clock = EtaClock()
    left = clock.population_left
    assert left(population("w1", range(0, 4), 100), now=0.0) is None
    # 100 steps a minute; trial 9 joins at step 0 and needs 1000 steps: 10 minutes,
    # not the 8 the others need.
    live = population("w1", range(1, 4), 200)
    live["trials"].append({"number": 9, "steps": 0, "max_steps": 1000})
    assert left(live, now=60.0) == pytest.approx(600)


def test_the_live_panel_renders_on_a_terminal(smoke):
    from rich.console import Console

    view = load_sweep(smoke)
    studies = [("search", 4, FakeStudy(view.search)), ("reruns", 0, FakeStudy(view.reruns))]
    display = ProgressDisplay(smoke, studies, interactive=True)
    console = Console(file=io.StringIO(), force_terminal=True, width=200)
    console.print(display.render())
    text = console.file.getvalue()
    assert "reruns: 4/4 finished" in text and "best search score" in text


class FakeStudy:
    def __init__(self, trials):
        self.trials = trials

    def get_trials(self, deepcopy=False):
        return self.trials


def test_plain_progress_lines_when_output_is_not_a_terminal(write_space, tmp_path):
    space = (ROOT / "search_spaces" / "smoke.yaml").read_text().replace("top: 2", "top: 0")
    path = write_space(space, name="quiet")
    done = subprocess.run(
        [SWEEPER, "run", str(path), "--results", str(tmp_path / "results")],
        capture_output=True, text=True, timeout=300,
        env={**run_env(), "SWEEPER_PROGRESS_S": "0.5"},
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    progress = [line for line in done.stdout.splitlines() if line.startswith("[progress]")]
    assert progress and all("search:" in line and "/4 finished" in line for line in progress)
    assert any(line.startswith("  worker ") for line in done.stdout.splitlines())
    assert "\x1b[" not in done.stdout  # no terminal control codes in a log

"""Several workers, two processes standing for two machines, share one sweep on a
real PostgreSQL server; one is killed mid-trial."""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import optuna
import pandas as pd
import pytest
from optuna.trial import TrialState

from sweeper.results.standing import counts_towards_plan
from sweeper.results.study import NoSweepsHere, read_storage
from tests.conftest import SWEEPER, run_env
from tests.postgres import PASSWORD, server_or_skip
from tests.test_sweep import SLOW_SPACE

SPACE = (SLOW_SPACE.replace("trials: 6", "trials: 8").replace("{top: 0}", "{top: 2, seeds: 2}")
         .replace("max_steps: 2500", "max_steps: 6000"))  # fmt: skip


@pytest.fixture(scope="module")
def postgres():
    yield from server_or_skip()


def trials(url: str, name: str) -> list[optuna.trial.FrozenTrial]:
    try:
        return optuna.load_study(study_name=name, storage=read_storage(url, Path("."))).get_trials()
    except (KeyError, NoSweepsHere):  # not created yet
        return []


@contextmanager
def counting_connections(postgres) -> Iterator[list[int]]:
    """The most connections to the database seen at once while the block runs."""
    peak, done = [0], threading.Event()

    def count() -> None:
        while not done.wait(0.2):
            peak[0] = max(peak[0], postgres.connections())

    counter = threading.Thread(target=count, daemon=True)
    counter.start()
    try:
        yield peak
    finally:
        done.set()
        counter.join()


@contextmanager
def running(command: list[str], env: dict) -> Iterator[subprocess.Popen]:
    """``command`` started, and killed if the block leaves it running (a failure)."""
    process = subprocess.Popen(
        command, env=env, text=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT
    )
    try:
        yield process
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()


def wait_for_sweep(url: str, name: str, driver: subprocess.Popen) -> None:
    deadline = time.monotonic() + 120
    while not trials(url, name):
        assert driver.poll() is None, driver.communicate()[0]
        assert time.monotonic() < deadline
        time.sleep(0.2)


def test_two_machines_share_a_sweep_and_survive_a_killed_worker(postgres, write_space, tmp_path):
    url, name = postgres.url, "shared"
    path = write_space(SPACE, name=name)
    results = tmp_path / "results"
    env = {**run_env(), "SWEEPER_HEARTBEAT_S": "1", "SWEEPER_GRACE_S": "15"}
    driving = [SWEEPER, "run", str(path), "--storage", url, "--workers", "1",
               "--side-by-side", "2", "--results", str(results)]  # fmt: skip
    joining = [SWEEPER, "worker", name, "--storage", url, "--side-by-side", "2",
               "--results", str(results)]  # fmt: skip
    with counting_connections(postgres) as peak, running(driving, env) as driver:
        wait_for_sweep(url, name, driver)
        with running(joining, env) as other:  # the second machine

            def others_running() -> list[optuna.trial.FrozenTrial]:
                return [t for t in trials(url, name) if t.state == TrialState.RUNNING
                        and t.user_attrs.get("claimed")
                        and t.user_attrs.get("worker", "").endswith(f":{other.pid}")]  # fmt: skip

            deadline = time.monotonic() + 120
            while not others_running():
                assert other.poll() is None, other.stdout.read()
                assert time.monotonic() < deadline
                time.sleep(0.1)
            os.kill(other.pid, signal.SIGKILL)  # mid-trial
            killed_out = other.communicate()[0]
        out, _ = driver.communicate(timeout=600)
        assert driver.returncode == 0, out
    # One pool per process and database: the driver, the workers, this test and
    # the counter hold a few connections each however often they read the
    # storage, plus a worker's short-lived claim lock (measured: 10 at peak).
    # With a storage opened per read they held 80 at once, until the garbage
    # collector closed them, and once exhausted the server's 100 in CI.
    assert 0 < peak[0] <= 16, peak[0]

    search = trials(url, name)
    complete = [t for t in search if t.state == TrialState.COMPLETE]
    assert len(complete) == 8
    assert sorted(t.user_attrs["slot"] for t in complete) == list(range(8))  # each slot once
    dead = [t for t in search if t.state == TrialState.FAIL]
    assert dead and all("no heartbeat" in t.user_attrs["error"] for t in dead)
    assert all(not counts_towards_plan(t) for t in dead)
    # A trial the kill caught between study.ask() and its stamp has no worker yet;
    # it never started (no "claimed"), and it frees its slot all the same.
    assert all(t.user_attrs["worker"].endswith(f":{other.pid}") for t in dead
               if "worker" in t.user_attrs)  # fmt: skip
    assert all("claimed" not in t.user_attrs for t in dead if "worker" not in t.user_attrs)
    assert any(t.user_attrs.get("claimed") for t in dead)  # the one killed mid-trial
    assert all(not t.user_attrs["worker"].endswith(f":{other.pid}") for t in complete)

    reruns = trials(url, f"{name}:reruns")
    done = [t for t in reruns if t.state == TrialState.COMPLETE]
    assert sorted((t.user_attrs["rank"], t.user_attrs["run"]) for t in done) == [
        (1, 1), (1, 2), (2, 1), (2, 2)]  # each re-run once  # fmt: skip
    board = pd.read_csv(results / name / "leaderboard.csv")
    assert len(board) == 2 and board["Runs"].tolist() == [2, 2]

    # The report works from the storage alone, on a machine without the results.
    elsewhere = subprocess.run(
        [SWEEPER, "report", name, "--storage", url, "--results", str(tmp_path / "nothing")],
        env=env, capture_output=True, text=True,
    )  # fmt: skip
    assert elsewhere.returncode == 0, elsewhere.stderr
    assert "Leaderboard: top 2" in elsewhere.stdout and "8/8 trials finished" in elsewhere.stdout

    # The password is never printed, logged or written into results.
    for text in (out, killed_out, elsewhere.stdout, elsewhere.stderr):
        assert PASSWORD not in text
    for file in Path(results).rglob("*"):
        if file.is_file():
            assert PASSWORD.encode() not in file.read_bytes(), file


def in_another_pid_namespace(command: list[str]) -> list[str] | None:
    """``command`` run as on another machine: a new pid namespace, so its pids are
    not this machine's (the same hostname, as containers on a host network
    share). None where this process may not create one (not root)."""
    wrapped = ["unshare", "--pid", "--fork", "--mount-proc"]
    try:
        probe = subprocess.run([*wrapped, "true"], capture_output=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return [*wrapped, *command] if probe.returncode == 0 else None


def test_a_worker_woken_after_its_trials_were_taken_drops_them_and_goes_on(
    postgres, write_space, tmp_path
):
    """A worker of another machine (another pid namespace, the same hostname) is
    stopped past the grace period, as a suspended laptop is: the driver's worker
    settles its trials. Woken, it drops them with one line and works on; both
    end cleanly and every slot is finished exactly once."""
    url, name = postgres.url, "woken"
    space = SPACE.replace("{top: 2, seeds: 2}", "{top: 0}").replace("trials: 8", "trials: 12")
    path = write_space(space, name=name)
    results = tmp_path / "results"
    joining = [SWEEPER, "worker", name, "--storage", url, "--side-by-side", "2",
               "--results", str(results)]  # fmt: skip
    joining = in_another_pid_namespace(joining)
    if joining is None:
        pytest.skip("cannot create a pid namespace here (unshare needs root)")
    env = {**run_env(), "SWEEPER_HEARTBEAT_S": "1", "SWEEPER_GRACE_S": "6"}
    driving = [SWEEPER, "run", str(path), "--storage", url, "--workers", "1",
               "--side-by-side", "2", "--results", str(results)]  # fmt: skip
    here = os.stat("/proc/self/ns/pid").st_ino

    def elsewhere(trial: optuna.trial.FrozenTrial) -> bool:
        return trial.user_attrs.get("process", "").split("/")[1:2] not in ([], [str(here)])

    def settled_elsewhere() -> list[optuna.trial.FrozenTrial]:
        return [t for t in trials(url, name) if t.state == TrialState.FAIL and elsewhere(t)
                and "silent for" in t.user_attrs.get("error", "")]  # fmt: skip

    with running(driving, env) as driver:
        wait_for_sweep(url, name, driver)
        other = subprocess.Popen(joining, env=env, text=True, start_new_session=True,
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT)  # fmt: skip
        try:
            for _ in range(5):
                deadline = time.monotonic() + 120
                while not any(t.state == TrialState.RUNNING and t.user_attrs.get("claimed")
                              and elsewhere(t) for t in trials(url, name)):  # fmt: skip
                    assert other.poll() is None, other.stdout.read()
                    assert time.monotonic() < deadline, "the other machine claimed nothing"
                    time.sleep(0.1)
                os.killpg(other.pid, signal.SIGSTOP)  # mid-trial
                # Stopped while it held the sweep's lock (in a claim or a tell), it
                # blocks every worker until woken: then it is tried again.
                deadline = time.monotonic() + 30  # the grace, a claim's poll, a margin
                while not settled_elsewhere() and time.monotonic() < deadline:
                    time.sleep(0.2)
                os.killpg(other.pid, signal.SIGCONT)
                if settled_elsewhere():
                    break
            assert settled_elsewhere(), "its trials were never settled"
            woken_out = other.communicate(timeout=300)[0]
        finally:
            if other.poll() is None:
                os.killpg(other.pid, signal.SIGKILL)
                other.communicate()
        out, _ = driver.communicate(timeout=300)
    assert driver.returncode == 0, out
    assert other.returncode == 0, woken_out
    assert "settled meanwhile by another worker" in woken_out and "Traceback" not in woken_out
    search = trials(url, name)
    complete = sorted(t.user_attrs["slot"] for t in search if t.state == TrialState.COMPLETE)
    assert complete == list(range(12))  # each slot once, the taken ones by their retries
    taken = {t.user_attrs["slot"] for t in settled_elsewhere()}
    retried = {t.user_attrs["slot"] for t in search if "retry_of" in t.user_attrs}
    assert taken and taken <= retried


def test_a_bad_storage_url_is_one_line(tmp_path, capsys):
    from sweeper.cli import main

    url = "postgresql://sweeper:hunter2@127.0.0.1:1/nowhere"
    assert main(["worker", "nope", "--storage", url, "--results", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "hunter2" not in err and "***" in err


@pytest.mark.parametrize(
    "url",
    [
        "postgresql://:secret123@127.0.0.1:1/db",  # no user name
        "postgresql://sweeper@127.0.0.1:1/db?password=secret123",  # libpq's query form
        "postgresql://sweeper:secret123@127.0.0.1:1/db?sslpassword=secret123",
        "postgresql+psycopg://sweeper:s%40cret123@127.0.0.1:1/db",  # an encoded '@'
    ],
)
def test_an_unreachable_storage_writes_nothing_and_never_shows_its_password(url, tmp_path, capsys):
    from sweeper.cli import main

    results = tmp_path / "results"
    assert main(["run", "smoke", "--storage", url, "--results", str(results)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "***" in err and "127.0.0.1:1" in err
    assert "secret123" not in err and "cret123" not in err
    assert not (results / "smoke").exists()  # no sweep.json, no lock: a plain run is not refused


def test_an_unencoded_at_in_the_password_is_refused_without_showing_it(tmp_path, capsys):
    from sweeper.cli import main

    url = "postgresql://sweeper:p@ss123@127.0.0.1:1/db"
    assert main(["run", "smoke", "--storage", url, "--results", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "%40" in err and "ss123" not in err
    assert not list(tmp_path.iterdir())


def test_a_database_without_its_driver_is_one_line(tmp_path, capsys):
    from sweeper.cli import main

    url = "mysql://sweeper:secret123@127.0.0.1/db"  # MySQLdb is not installed here
    for command in (["run", "smoke"], ["report", "smoke"]):
        assert main([*command, "--storage", url, "--results", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "pip install pymysql" in err and "secret123" not in err
    assert not list(tmp_path.iterdir())

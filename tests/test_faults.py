"""Faults injected into real sweeps: killed workers, Ctrl-C, divergence, full disks."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import signal
import socket
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import optuna
import pytest
import yaml
from optuna.trial import TrialState

from sweeper.cli import main
from sweeper.results import artifacts
from sweeper.results.folder import check_writable, prepare_sweep
from sweeper.results.history import read_runs
from sweeper.results.layout import JOURNAL_FILE
from sweeper.results.study import RERUNS, SEARCH, open_storage
from sweeper.run.claims import GRACE_S, alive, recover_stale
from sweeper.run.driver import create_studies
from sweeper.run.phases import Phase
from sweeper.run.supervisor import MAX_BARREN_DEATHS, Supervisor, SweepStopped
from sweeper.run.worker import WorkerJob
from sweeper.space import load_space, parse_space
from tests.conftest import SWEEPER, run_env
from tests.test_sweep import SLOW_SPACE, trials_of, trials_so_far

SPACE = SLOW_SPACE.replace("trials: 6", "trials: 8")


def start(path: Path, results: Path, *extra: str) -> subprocess.Popen:
    command = [SWEEPER, "run", str(path), "--results", str(results), "--workers", "2", *extra]
    return subprocess.Popen(command, env=run_env(), start_new_session=True, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)  # fmt: skip


def wait_for(predicate, process: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert process.poll() is None, "the sweep ended too early:\n" + process.stdout.read()
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def workers_of(driver: int) -> list[int]:
    """Worker processes of a driver (multiprocessing's spawned children)."""
    found = []
    for child in Path(f"/proc/{driver}/task/{driver}/children").read_text().split():
        cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
        if b"spawn_main" in cmdline and b"resource_tracker" not in cmdline:
            found.append(int(child))
    return found


def busy_worker(folder: Path, name: str, driver: int) -> int | None:
    """The pid of a live worker of ``driver`` that holds a claimed, running trial."""
    for trial in trials_so_far(folder, name):
        if trial.state == TrialState.RUNNING and trial.user_attrs.get("claimed"):
            pid = int(trial.user_attrs["worker"].rsplit(":", 1)[1])
            return pid if pid in workers_of(driver) else None
    return None


def running(folder: Path, name: str) -> int:
    return sum(t.state == TrialState.RUNNING for t in trials_so_far(folder, name))


def assert_exact(folder: Path, name: str, planned: int) -> list[optuna.trial.FrozenTrial]:
    """The sweep ended with exactly ``planned`` trials, each slot once, none lost."""
    trials = trials_of(folder, name)
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    assert len(complete) == planned
    assert sorted(t.user_attrs["slot"] for t in complete) == list(range(planned))
    assert not [t for t in trials if t.state in (TrialState.RUNNING, TrialState.WAITING)]
    for trial in trials:
        if trial.state == TrialState.FAIL:
            assert trial.user_attrs["counted"] is False
    for trial in complete:  # every finished trial's files are whole
        files = {p.name for p in (folder / "trials" / str(trial.number)).iterdir()}
        assert {"scores.npy", "eval.npy", "result.json", "weights.pt"} <= files
    assert not list(folder.glob("**/*.tmp"))
    return trials


def test_a_killed_worker_is_replaced_and_its_trials_retried(write_space, results):
    # Trials long enough that the victim is still training when the kill lands.
    path = write_space(SPACE.replace("max_steps: 2500", "max_steps: 8000"), name="kill_worker")
    folder = results / "kill_worker"
    process = start(path, results, "--side-by-side", "2")

    wait_for(lambda: busy_worker(folder, "kill_worker", process.pid) is not None, process)
    victim = busy_worker(folder, "kill_worker", process.pid)
    os.kill(victim, signal.SIGKILL)  # mid-trial
    out, _ = process.communicate(timeout=300)
    assert process.returncode == 0, out
    assert "died (exit code -9)" in out and "queued for a retry" in out
    trials = assert_exact(folder, "kill_worker", planned=8)
    dead = [t for t in trials if t.state == TrialState.FAIL]
    # A trial the kill caught between study.ask() and its stamp has no worker yet
    # (and never started); every other one was the victim's.
    assert dead and all(t.user_attrs["worker"].endswith(f":{victim}") for t in dead
                        if "worker" in t.user_attrs)  # fmt: skip
    assert all("claimed" not in t.user_attrs for t in dead if "worker" not in t.user_attrs)
    retries = {t.user_attrs["retry_of"]: t for t in trials if "retry_of" in t.user_attrs}
    started = [t for t in dead if t.user_attrs.get("claimed")]  # not those killed mid-claim
    assert started
    for trial in started:
        retry = retries[trial.number]
        assert retry.state == TrialState.COMPLETE and retry.params == trial.params
        assert retry.user_attrs["seed"] == trial.user_attrs["seed"]


def test_ctrl_c_stops_cleanly_and_the_same_command_resumes(write_space, results):
    # Four long trials, all training at once when Ctrl-C lands.
    space = SPACE.replace("max_steps: 2500", "max_steps: 20000").replace("trials: 8", "trials: 4")
    path = write_space(space, name="interrupt")
    folder = results / "interrupt"
    process = start(path, results, "--side-by-side", "2")
    wait_for(lambda: running(folder, "interrupt") == 4,
             process)  # fmt: skip
    os.killpg(process.pid, signal.SIGINT)  # what a terminal sends on Ctrl-C
    out, _ = process.communicate(timeout=120)
    assert process.returncode == 130, out
    assert "interrupted" in out and "Run the same command again to resume" in out
    trials = trials_of(folder, "interrupt")
    assert not [t for t in trials if t.state == TrialState.RUNNING]
    requeued = [t for t in trials if t.state == TrialState.FAIL]
    states = [(t.number, t.state.name, t.user_attrs.get("error", "")[:60]) for t in trials]
    assert requeued and all("interrupted" in t.user_attrs["error"] for t in requeued), (out, states)
    assert all("retry_of" not in t.user_attrs for t in trials)  # no retry was spent
    done = subprocess.run([SWEEPER, "run", str(path), "--results", str(results)],
                          env=run_env(), capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    assert_exact(folder, "interrupt", planned=4)
    assert [run.outcome for run in read_runs(folder)] == ["interrupted", "complete"]


def test_a_second_ctrl_c_stops_at_once_and_the_orphans_are_recovered(write_space, results):
    path = write_space(SPACE, name="twice")
    folder = results / "twice"
    process = start(path, results, "--side-by-side", "2")
    wait_for(lambda: running(folder, "twice") >= 2,
             process)  # fmt: skip
    os.killpg(process.pid, signal.SIGINT)
    time.sleep(0.2)
    os.kill(process.pid, signal.SIGINT)
    started = time.monotonic()
    out, _ = process.communicate(timeout=60)
    assert process.returncode == 130 and time.monotonic() - started < 30, out
    done = subprocess.run([SWEEPER, "run", str(path), "--results", str(results)],
                          env=run_env(), capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    assert_exact(folder, "twice", planned=8)


def test_a_diverging_trial_is_pruned_with_its_reason(write_space, results, capfd):
    space = SLOW_SPACE.replace(
        "params:\n  lr: [0.001, 0.0005, 0.0001]\n  batch_size: [32, 64]",
        "params:\n  lr: [1000000.0]",
    ).replace("trials: 6", "trials: 2")
    space = space.replace("fixed: {", "fixed: {gamma: 1.0, train_every: 1, ")
    path = write_space(space, name="diverge")
    assert main(["run", str(path), "--results", str(results), "--workers", "1"]) == 0
    trials = trials_of(results / "diverge", "diverge")
    assert [t.state for t in trials] == [TrialState.PRUNED] * 2
    assert all(t.user_attrs["stop_reason"] == "diverged" for t in trials)
    out = capfd.readouterr().out  # the workers' lines come from their own processes
    assert "pruned (diverged)" in out and "2 pruned: 2 diverged" in out


def test_stale_trials_of_a_silent_worker_are_recovered(write_space, results):
    space = load_space(str(write_space(SPACE, name="stale")))
    folder, _ = prepare_sweep(space, results, None)
    phase = Phase(SEARCH, space, folder)
    create_studies([phase, Phase(RERUNS, space, folder)])
    study = phase.open_study()
    from sweeper.run.claims import claim_batch

    ((trial, _),) = claim_batch(study, phase, size=1)
    trial.set_user_attr("process", "another-boot/1/4242/1")  # its worker ran elsewhere
    with phase.lock():
        assert recover_stale(study) == 0  # just stamped
        assert recover_stale(study, now=time.time() + GRACE_S + 1) == 1
    (settled,) = [t for t in study.get_trials() if t.number == trial.number]
    assert settled.state == TrialState.FAIL and "no heartbeat" in settled.user_attrs["error"]
    (retry,) = [t for t in study.get_trials() if t.state == TrialState.WAITING]
    assert retry.system_attrs["fixed_params"] == settled.params
    assert retry.user_attrs["retry_of"] == trial.number


def test_a_silent_worker_of_this_machine_still_running_is_not_taken_for_dead(write_space, results):
    """A machine woken from suspend: every heartbeat is minutes old, but the
    workers still run, so their trials stay theirs. A live pid that is not the
    process recorded (the kernel handed the pid on) is a dead worker; the same
    pid in another pid namespace (a container) is not this machine's to judge."""
    space = load_space(str(write_space(SPACE, name="asleep")))
    folder, _ = prepare_sweep(space, results, None)
    phase = Phase(SEARCH, space, folder)
    create_studies([phase, Phase(RERUNS, space, folder)])
    study = phase.open_study()
    from sweeper.run.claims import claim_batch, process_identity, worker_here

    claims = claim_batch(study, phase, size=3)  # this process holds all three
    (mine, _), (handed_on, _), (contained, _) = claims
    boot, namespace, pid, ticks = process_identity(os.getpid()).split("/")
    with subprocess.Popen(["sleep", "60"]) as later:
        _, _, later_pid, later_ticks = process_identity(later.pid).split("/")
        handed_on.set_user_attr("process", f"{boot}/{namespace}/{later_pid}/{int(later_ticks) - 1}")
        contained.set_user_attr("process", f"{boot}/{int(namespace) + 1}/{pid}/{ticks}")
        by_number = {t.number: t for t in study.get_trials()}
        assert [worker_here(by_number[t.number]) for t, _ in claims] == [True, False, None]
        with phase.lock():
            assert recover_stale(study) == 0  # every heartbeat fresh
            assert recover_stale(study, now=time.time() + GRACE_S + 600) == 2
        later.kill()
    states = {t.number: t.state for t in study.get_trials()}
    assert states[mine.number] == TrialState.RUNNING
    assert states[handed_on.number] == states[contained.number] == TrialState.FAIL


@pytest.mark.parametrize("when", ["while it trains", "just before its tell"])
def test_a_trial_settled_by_another_worker_is_dropped_and_the_rest_train_on(
    write_space, results, monkeypatch, capfd, when
):
    """A worker whose machine slept past GRACE_S finds, when it wakes, that a
    worker elsewhere settled one of its trials as died and queued its retry.
    It drops that trial and trains and tells the others; the retry runs too,
    and the plan ends exact. Settled while it trains, the trial stops at its
    next heartbeat and episode end; settled after its results were written
    but before its tell, the tell (under the sweep's lock) finds it settled."""
    import sweeper.run.worker as worker
    from sweeper.run.claims import claim_batch, settle
    from sweeper.run.progress import LiveStatus
    from sweeper.run.worker import Heartbeat, work_phase

    space = load_space(str(write_space(SPACE.replace("trials: 8", "trials: 4"), name="woken")))
    folder, _ = prepare_sweep(space, results, None)
    search, reruns = Phase(SEARCH, space, folder), Phase(RERUNS, space, folder)
    create_studies([search, reruns])
    study, taken = search.open_study(), []

    def take(trial):
        with search.lock():
            settle(study, trial, "worker elsewhere: silent (no heartbeat)", kind="died")

    def claim_then_lose_one(study, phase, *args, **kwargs):
        claims = claim_batch(study, phase, *args, **kwargs)
        if claims and not taken:  # the first trial of the first batch is the one lost
            taken.append(claims[0][0])
            if when == "while it trains":
                take(claims[0][0])
        return claims

    set_user_attr = optuna.Trial.set_user_attr

    def write_then_lose(self, key, value):
        set_user_attr(self, key, value)
        if when == "just before its tell" and key == "side_by_side" and self is taken[0]:
            take(self)  # its last result written, its tell next

    monkeypatch.setattr(worker, "claim_batch", claim_then_lose_one)
    monkeypatch.setattr(optuna.Trial, "set_user_attr", write_then_lose)
    heartbeat = Heartbeat(interval=0.05)  # finds a trial taken at its next stamp
    job = WorkerJob(search, reruns, side_by_side=4)
    assert work_phase(search, job, heartbeat, LiveStatus(folder, "test"), quota=None) == 5
    heartbeat.stop()
    trials = search.open_study().get_trials()
    lost = taken[0].number
    assert [t.state for t in trials if t.number == lost] == [TrialState.FAIL]
    trained = json.loads((folder / "trials" / str(lost) / "result.json").read_text())
    if when == "while it trains":  # its reporter stopped it long before its budget
        assert trained["stop_reason"] == "pruned" and trained["steps"] < 2500
    else:
        assert trained["stop_reason"] == "max_steps"
    (retry,) = [t for t in trials if t.user_attrs.get("retry_of") == lost]
    assert retry.state == TrialState.COMPLETE
    assert sorted(t.user_attrs["slot"] for t in trials if t.state == TrialState.COMPLETE) == [
        0, 1, 2, 3
    ]  # fmt: skip
    out = capfd.readouterr().out
    assert f"(#{lost}): settled meanwhile by another worker" in out and "failed" not in out


def test_a_pbt_trial_taken_over_leaves_its_checkpoint_to_its_retry(results, monkeypatch, capfd):
    """A PBT population another worker settled (it took this one for dead) after its
    first round: it stops at its next episode end, writes no trial folder and
    leaves ``populations/<slot>.pt`` alone; the retry, in the same shared results
    folder, goes on from that round and ends the population."""
    import sweeper.run.populations as populations
    from sweeper.run.claims import settle
    from sweeper.run.progress import LiveStatus
    from sweeper.run.worker import Heartbeat, work_phase
    from tests.test_pbt_files import SPACE as PBT_SPACE

    space = parse_space(yaml.safe_load(PBT_SPACE), source="pbt.yaml", default_name="taken")
    folder, _ = prepare_sweep(space, results, None)
    search, reruns = Phase(SEARCH, space, folder), Phase(RERUNS, space, folder)
    create_studies([search, reruns])
    study, rounds = search.open_study(), []
    write = artifacts.write_file_atomic

    def write_then_lose(path, data):
        write(path, data)
        if path.parent.name == "populations":
            rounds.append(path.read_bytes())
            if len(rounds) == 1:  # its first round written: another worker settles it now
                (trial,) = study.get_trials(states=(TrialState.RUNNING,))
                with search.lock():
                    settle(study, trial, "worker elsewhere: silent (no heartbeat)", kind="died")
                deadline = time.monotonic() + 60
                while trial._trial_id not in heartbeat.taken and time.monotonic() < deadline:
                    time.sleep(0.01)  # until the heartbeat (every 0.05 s) finds it settled

    monkeypatch.setattr(populations.artifacts, "write_file_atomic", write_then_lose)
    heartbeat = Heartbeat(interval=0.05)
    job = WorkerJob(search, reruns, side_by_side=1)
    assert work_phase(search, job, heartbeat, LiveStatus(folder, "test"), quota=None) == 2
    heartbeat.stop()
    lost, retry = search.open_study().get_trials()
    assert (lost.state, retry.state) == (TrialState.FAIL, TrialState.COMPLETE)
    assert retry.user_attrs["retry_of"] == lost.number
    assert not (folder / "trials" / str(lost.number)).exists()  # it wrote nothing
    assert (folder / "trials" / str(retry.number) / "lineage.json").is_file()
    out = capfd.readouterr().out
    assert f"(#{lost.number}): settled meanwhile by another worker" in out
    assert "goes on from round 1" in out  # the retry took the round the lost one left
    assert not (folder / "populations" / "0.pt").exists()  # the finished population's is gone


def test_workers_probing_one_folder_at_once_do_not_trip_each_other(tmp_path):
    # Workers started together all check the sweep's folder at the same moment:
    # one's probe must never be another's to remove.
    folder = tmp_path / "results" / "together"
    with ThreadPoolExecutor(8) as pool:
        list(pool.map(lambda _: check_writable(folder), range(800)))
    assert list(folder.iterdir()) == []


def test_results_under_a_file_are_refused_before_training(tmp_path, capsys):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    assert main(["run", "smoke", "--results", str(blocker / "results")]) == 2
    err = capsys.readouterr().err
    assert "cannot write results there" in err and err.count("\n") == 1


@pytest.mark.parametrize("where", ["tensorboard/search", "tensorboard/reruns", "populations",
                                   "trials", "plots/trials"])  # fmt: skip
@pytest.mark.parametrize("made", ["a symlink out", "a file"])
def test_a_folder_of_the_sweep_that_is_a_symlink_out_or_a_file_is_refused_before_training(
    tmp_path, capsys, where, made
):
    results, outside = tmp_path / "results", tmp_path / "outside"
    outside.mkdir()
    path = results / "smoke" / where
    path.parent.mkdir(parents=True)
    if made == "a file":
        path.write_text("")
    else:
        path.symlink_to(outside)
    assert main(["run", "smoke", "--results", str(results), "--workers", "1"]) == 2
    out, err = capsys.readouterr()
    assert err.count("\n") == 1 and err.startswith(f"sweeper: error: {path}"), err
    problem = "expected a folder of the sweep, found a file" if made == "a file" else (
        f"leads outside {results} (to {outside})")  # fmt: skip
    assert problem in err
    assert out == "" and not list(outside.iterdir())
    assert not (results / "smoke" / "sweep.json").exists()  # refused before anything was written


def mount_tmpfs(where: Path, size: str, *options: str) -> None:
    where.mkdir(parents=True)
    flags = ",".join((f"size={size}", *options))
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", flags, "tmpfs", str(where)],
                          capture_output=True, text=True)  # fmt: skip
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here to fake a full or read-only disk: "
                    f"{done.stderr.strip()}")  # fmt: skip


@pytest.fixture
def mounts(tmp_path):
    made: list[Path] = []
    yield lambda name, size, *options: made.append(tmp_path / name) or mount_tmpfs(
        tmp_path / name, size, *options) or tmp_path / name  # fmt: skip
    for where in made:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def test_a_read_only_results_folder_is_refused_before_training(mounts, capsys):
    where = mounts("ro", "10m", "ro")
    assert main(["run", "smoke", "--results", str(where / "results")]) == 2
    assert "Read-only file system" in capsys.readouterr().err


def test_a_full_disk_stops_the_sweep_without_corrupting_it(mounts, write_space):
    where = mounts("small", "230m")
    results = where / "results"
    path = write_space(SPACE.replace("max_steps: 2500", "max_steps: 8000"), name="full")
    folder = results / "full"
    process = start(path, results, "--side-by-side", "2")
    wait_for(lambda: len(list(folder.glob("trials/*/result.json"))) >= 1, process)
    # The whole sweep (driver and workers: one process group) is held while the
    # disk fills, so that it meets a full disk mid-run however fast it trains.
    os.killpg(process.pid, signal.SIGSTOP)
    filler = where / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT)  # fill the disk to the last byte
    with contextlib.suppress(OSError):  # tmpfs keeps a little back
        os.posix_fallocate(fd, 0, shutil.disk_usage(where).free - 2**20)
    with contextlib.suppress(OSError):
        while True:
            os.write(fd, b"\0" * 4096)
    os.close(fd)
    os.killpg(process.pid, signal.SIGCONT)
    out, _ = process.communicate(timeout=300)
    assert process.returncode == 1, out
    assert "could not be written" in out
    # Nothing half-written, and the storage still opens.
    for result in folder.glob("trials/*/result.json"):
        json.loads(result.read_text())
    assert not list(folder.glob("**/*.tmp"))
    filler.unlink()
    done = subprocess.run([SWEEPER, "run", str(path), "--results", str(results)],
                          env=run_env(), capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    trials = assert_exact(folder, "full", planned=8)
    # Stopped by the disk, not by the trials: queued again without spending an
    # attempt, even where the journal itself had no room left (its reserve).
    assert not [t.user_attrs["error"] for t in trials if "retry_of" in t.user_attrs]
    shutil.rmtree(results)


def test_a_full_disk_met_by_a_claim_queues_the_trials_held_again_as_they_were(
    write_space, results, monkeypatch
):
    """The disk fills between a worker's ticks and its next claim's journal append
    is the first write to meet it, not a trial's files: the trial it holds is
    queued again as it was (no attempt spent) and the error stops the worker, as
    one met in training does. (Met here, it once crashed the worker, whose trials
    were then retried as died.)"""
    import sweeper.run.worker as worker
    from sweeper.run.claims import claim_batch
    from sweeper.run.progress import LiveStatus
    from sweeper.run.worker import Heartbeat, work_phase

    space = load_space(str(write_space(SPACE, name="claim_full")))
    folder, _ = prepare_sweep(space, results, None)
    search, reruns = Phase(SEARCH, space, folder), Phase(RERUNS, space, folder)
    create_studies([search, reruns])
    calls = []

    def one_then_full(study, phase, size, *args, **kwargs):
        calls.append(size)
        if len(calls) > 1:  # the first tick is over: the disk is full now
            raise OSError(errno.ENOSPC, "No space left on device")
        return claim_batch(study, phase, 1, *args, **kwargs)  # room left: claims again

    monkeypatch.setattr(worker, "claim_batch", one_then_full)
    heartbeat = Heartbeat(interval=0.05)
    job = WorkerJob(search, reruns, side_by_side=4)
    with pytest.raises(OSError, match="No space left"):
        work_phase(search, job, heartbeat, LiveStatus(folder, "test"), quota=None)
    heartbeat.stop()
    assert len(calls) == 2
    held, queued = search.open_study().get_trials()
    assert held.state == TrialState.FAIL and "No space left" in held.user_attrs["error"]
    assert held.user_attrs["counted"] is False
    assert queued.state == TrialState.WAITING
    assert queued.user_attrs["slot"] == held.user_attrs["slot"]
    assert "retry_of" not in queued.user_attrs and "attempt" not in queued.user_attrs
    assert queued.system_attrs["fixed_params"] == held.params


def test_a_journal_append_that_fails_half_way_is_taken_back(tmp_path, monkeypatch):
    storage = open_storage(None, tmp_path)
    study = optuna.create_study(study_name="s", storage=storage)
    study.enqueue_trial({"x": 1})
    before = (tmp_path / JOURNAL_FILE).read_bytes()
    real_write = os.write

    def half_then_full(fd, data):  # the disk fills in the middle of a record
        real_write(fd, bytes(data[: len(data) // 2]))
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "write", half_then_full)
    with pytest.raises(OSError, match="No space"):
        study.enqueue_trial({"x": 2})
    monkeypatch.setattr(os, "write", real_write)
    assert (tmp_path / JOURNAL_FILE).read_bytes() == before  # no half record left
    study.enqueue_trial({"x": 3})  # a later append lands on a clean line
    reread = optuna.load_study(study_name="s", storage=open_storage(None, tmp_path))
    queued = [t.system_attrs["fixed_params"] for t in reread.get_trials()]
    assert queued == [{"x": 1}, {"x": 3}]


def test_a_zombie_worker_counts_as_dead():
    from sweeper.run.claims import alive

    child = subprocess.Popen(["sleep", "0"])  # exits at once; unreaped, it is a zombie
    deadline = time.monotonic() + 10
    while Path(f"/proc/{child.pid}/stat").read_text().rsplit(")", 1)[-1].split()[0] != "Z":
        assert time.monotonic() < deadline
        time.sleep(0.01)
    assert not alive(child.pid)
    child.wait()
    assert not alive(child.pid)
    assert alive(os.getpid())


# Trials far longer than any test waits: only a stop ends them in time.
ENDLESS = SPACE.replace("max_steps: 2500", "max_steps: 5000000").replace("trials: 8", "trials: 4")


def test_workers_of_a_killed_driver_stop_and_leave_their_trials_to_the_next_run(
    write_space, results
):
    path = write_space(ENDLESS, name="orphans")
    folder = results / "orphans"
    process = start(path, results, "--side-by-side", "2")
    wait_for(lambda: running(folder, "orphans") == 4,
             process)  # fmt: skip
    workers = workers_of(process.pid)
    assert len(workers) == 2
    os.kill(process.pid, signal.SIGKILL)  # the driver alone: nobody tells the workers
    process.communicate(timeout=30)
    deadline = time.monotonic() + 60
    while any(alive(pid) for pid in workers):
        assert time.monotonic() < deadline, "the orphaned workers still train"
        time.sleep(0.2)
    trials = trials_of(folder, "orphans")
    assert not [t for t in trials if t.state == TrialState.RUNNING]
    stopped = [t for t in trials if t.state == TrialState.FAIL]
    assert len(stopped) == 4 and all("driver is gone" in t.user_attrs["error"] for t in stopped)
    queued = [t for t in trials if t.state == TrialState.WAITING]
    assert len(queued) == 4 and all("retry_of" not in t.user_attrs for t in queued)


def test_a_run_killed_within_seconds_still_counts_its_time(write_space, results):
    path = write_space(ENDLESS, name="short")
    folder = results / "short"
    process = start(path, results)
    wait_for(lambda: running(folder, "short") >= 1,
             process)  # fmt: skip
    time.sleep(3)
    os.killpg(process.pid, signal.SIGKILL)  # the driver and its workers, at once
    process.communicate(timeout=30)
    (run,) = read_runs(folder)
    assert run.outcome is None and run.seconds >= 3  # it was counted as 0 s below 30 s


def test_workers_that_keep_dying_at_start_stop_the_driver(write_space, results):
    space = load_space(str(write_space(SPACE, name="barren")))
    folder, _ = prepare_sweep(space, results, None)
    search, reruns = Phase(SEARCH, space, folder), Phase(RERUNS, space, folder)
    create_studies([search, reruns])
    log_file = folder / "gone" / "workers.log"  # each worker dies opening it, holding nothing
    job = WorkerJob(search, reruns, log_file=str(log_file))
    lines: list[str] = []
    began = time.monotonic()

    def tick() -> None:
        assert time.monotonic() - began < 180, "the driver keeps replacing dead workers"

    with pytest.raises(SweepStopped, match="workers keep dying before they train") as stopped:
        Supervisor(job, 2, lines.append, tick).run(quota=4, rerun_workers=2)
    assert stopped.value.code == 1 and str(log_file) in str(stopped.value)
    deaths = [line for line in lines if " died (exit code 1)" in line]
    assert MAX_BARREN_DEATHS <= len(deaths) <= MAX_BARREN_DEATHS + 1  # + one stopped then
    assert not [t for t in trials_of(folder, "barren") if t.state != TrialState.WAITING]


def test_temporary_files_of_killed_writers_are_removed_when_the_sweep_runs(smoke, tmp_path):
    results = tmp_path / "results"
    shutil.copytree(smoke, results / "smoke")
    folder = results / "smoke"
    gone = subprocess.Popen(["true"])
    gone.wait()  # a pid that no longer runs: a writer killed mid-write
    tag = f"{socket.gethostname()}-pid"
    stale = [folder / "live" / f".w.json.{tag}{gone.pid}.abc.tmp",
             folder / "trials" / f".9.{tag}{gone.pid}.def.tmp"]  # fmt: skip
    stale[0].parent.mkdir(exist_ok=True)
    stale[0].write_text("{")
    stale[1].mkdir()
    (stale[1] / "scores.npy").write_bytes(b"half")
    writing = folder / "trials" / f".8.{tag}{os.getpid()}.ghi.tmp"  # a live writer's
    writing.mkdir()
    assert main(["run", "smoke", "--results", str(results)]) == 0
    assert not [p for p in stale if p.exists()] and writing.is_dir()

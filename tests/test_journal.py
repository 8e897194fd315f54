"""A damaged journal: readers read around it, a run sets the damage aside and never
appends behind it, and nothing is lost."""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading

import optuna
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend

from sweeper.cli import main
from sweeper.results import journal
from sweeper.results.layout import DAMAGED_FILE, JOURNAL_FILE

RECORD = b'{"op_code":0,"worker_id":"w","study_name":"s","directions":[1]}\n'


def test_repair_sets_aside_every_line_that_is_not_a_record(tmp_path):
    path = tmp_path / JOURNAL_FILE
    path.write_bytes(RECORD + b"not json\n" + RECORD + b"[1, 2]\n\xff\xfe\n" + RECORD + b'{"op')
    found = journal.repair(path)
    assert found is not None
    assert [n for n, _ in found.bad] == [2, 4, 5] and found.partial == b'{"op'
    assert found.where() == "lines 2, 4, 5 are not journal records; the last line is cut short"
    assert path.read_bytes() == RECORD * 3  # the records, in their order, as written
    aside = (tmp_path / DAMAGED_FILE).read_bytes()
    for line in (b"# line 2:\nnot json\n", b"# line 4:\n[1, 2]\n", b"# line 5:\n\xff\xfe\n",
                 b'{"op\n'):  # fmt: skip
        assert line in aside  # nothing is lost: every byte set aside is kept
    assert journal.repair(path) is None  # whole now
    assert (tmp_path / DAMAGED_FILE).read_bytes() == aside


def test_a_whole_journal_is_left_alone(tmp_path):
    path = tmp_path / JOURNAL_FILE
    path.write_bytes(RECORD * 2)
    assert journal.repair(path) is None
    assert path.read_bytes() == RECORD * 2 and not (tmp_path / DAMAGED_FILE).exists()


def test_a_run_on_a_damaged_journal_repairs_it_and_never_appends_behind_it(smoke, tmp_path, capsys):
    results = tmp_path / "results"
    shutil.copytree(smoke, results / "smoke")
    path = results / "smoke" / JOURNAL_FILE
    lines = path.read_bytes().splitlines(keepends=True)
    damaged = b"".join([*lines[:5], b"garbage in the middle\n", *lines[5:], b"this is not json\n"])
    path.write_bytes(damaged + b"\x00\xffbinary tail")
    before = len(lines)

    # A reader reads around the damage, says so, and writes nothing.
    assert main(["report", "smoke", "--results", str(results)]) == 0
    out, err = capsys.readouterr()
    assert "4/4 trials finished" in out and "Leaderboard: top 2" in out
    assert err.count("\n") == 1 and str(path) in err
    assert "lines 6, " in err and "the last line is cut short" in err
    assert path.read_bytes() == damaged + b"\x00\xffbinary tail"

    # A run sets it aside first, then works on a journal of records only.
    assert main(["run", "smoke", "--results", str(results)]) == 0
    err = capsys.readouterr().err
    assert err.startswith(f"sweeper: warning: {path}: lines 6, ") and "set aside in" in err
    repaired = path.read_bytes().splitlines(keepends=True)
    assert repaired[:before] == lines  # every record kept, in order
    aside = (path.parent / DAMAGED_FILE).read_bytes()
    assert b"garbage in the middle" in aside and b"this is not json" in aside
    assert b"\x00\xffbinary tail" in aside

    # Optuna's own reader opens it, and the report needs no help any more.
    storage = JournalStorage(JournalFileBackend(str(path)))
    trials = optuna.load_study(study_name="smoke", storage=storage).get_trials()
    assert len([t for t in trials if t.state.name == "COMPLETE"]) == 4
    assert main(["report", "smoke", "--results", str(results)]) == 0
    assert capsys.readouterr().err == ""


def test_records_optuna_cannot_replay_are_read_around_and_set_aside(smoke, tmp_path, capsys):
    results = tmp_path / "results"
    shutil.copytree(smoke, results / "smoke")
    path = results / "smoke" / JOURNAL_FILE
    lines = path.read_bytes().splitlines(keepends=True)
    # An op code without its fields, and one Optuna does not know, among real records.
    forged = [b'{"op_code": 5}\n', b'{"op_code": 99}\n']
    path.write_bytes(b"".join([*lines[:9], forged[0], *lines[9:], forged[1]]))
    assert main(["report", "smoke", "--results", str(results)]) == 0
    out, err = capsys.readouterr()
    assert "4/4 trials finished" in out
    assert err.count("\n") == 1 and f"{path}: lines 10, {len(lines) + 2} are not" in err
    assert main(["run", "smoke", "--results", str(results)]) == 0
    assert "set aside in" in capsys.readouterr().err
    assert path.read_bytes().splitlines(keepends=True)[: len(lines)] == lines
    aside = (path.parent / DAMAGED_FILE).read_bytes()
    assert all(line in aside for line in forged)
    assert main(["report", "smoke", "--results", str(results)]) == 0
    assert capsys.readouterr().err == ""


def test_a_journal_that_cannot_be_read_is_one_line(smoke, tmp_path, capsys):
    results = tmp_path / "results"
    shutil.copytree(smoke, results / "smoke")
    path = results / "smoke" / JOURNAL_FILE
    path.unlink()
    path.mkdir()  # not a file at all
    for command in (["report", "smoke"], ["run", "smoke"]):
        assert main([*command, "--results", str(results)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"{path}: cannot read the journal (Is a directory)" in err


HOLD = """
import sys, time
from pathlib import Path
from sweeper.results.journal import journal_lock
lock = journal_lock(Path(sys.argv[1]))
lock.acquire()
print("held", flush=True)
time.sleep(float(sys.argv[2]))
lock.release()
"""


def test_the_journal_lock_excludes_appends_and_dies_with_its_holder(tmp_path):
    path = tmp_path / JOURNAL_FILE
    storage = journal.open_journal(path)
    study = optuna.create_study(study_name="s", storage=storage)

    def append_in_background() -> threading.Thread:
        thread = threading.Thread(target=study.enqueue_trial, args=({"x": 1},), daemon=True)
        thread.start()
        return thread

    # A live holder keeps every append out until it lets go.
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(path), "3"], text=True,
                              stdout=subprocess.PIPE)  # fmt: skip
    assert holder.stdout.readline() == "held\n"
    append = append_in_background()
    append.join(timeout=1.0)
    assert append.is_alive()  # waiting for the lock
    holder.wait(timeout=30)
    append.join(timeout=10)
    assert not append.is_alive()

    # A holder killed with the lock held: the next append goes through at once
    # (Optuna's default symlink lock made everyone wait 30 s, then broke it).
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(path), "600"], text=True,
                              stdout=subprocess.PIPE)  # fmt: skip
    assert holder.stdout.readline() == "held\n"
    holder.kill()
    holder.wait()
    append = append_in_background()
    append.join(timeout=10)
    assert not append.is_alive()
    assert len(study.get_trials()) == 2

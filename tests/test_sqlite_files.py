"""SQLite storages: a read-only file is named as such, a missing one is never made
by a command that only joins or reads a sweep, and a `create` that fails leaves
nothing behind."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
import sqlalchemy

from sweeper.cli import main
from sweeper.results.study import create_tables
from sweeper.run import driver
from sweeper.run.driver import create_sweep
from sweeper.space import load_space


@pytest.fixture
def read_only(tmp_path):
    """A folder for a SQLite file, and a function that makes the file read-only: a
    tmpfs remounted read-only for root (whom file permissions do not stop), the
    file's mode 444 for anyone else."""
    folder = tmp_path / "db"
    folder.mkdir()
    root = os.geteuid() == 0
    if root:
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=20m", "tmpfs", str(folder)],
                              capture_output=True, text=True)  # fmt: skip
        if done.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here to make a read-only file: {done.stderr}")

    def make_read_only(path: Path) -> None:
        if root:
            subprocess.run(["mount", "-o", "remount,ro", str(folder)], check=True)
        else:
            path.chmod(0o444)

    yield folder, make_read_only
    if root:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)


def test_a_read_only_sqlite_file_is_named_and_create_writes_nothing(read_only, results, capsys):
    folder, make_read_only = read_only
    path = folder / "sweeps.db"
    url = f"sqlite:///{path}"
    create_tables(url)  # a database that holds Optuna's tables, closed again
    make_read_only(path)
    other = results / "other"
    for args in (["create", "smoke", "--name", "other"], ["run", "smoke", "--name", "other"]):
        assert main([*args, "--results", str(results), "--storage", url]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"sweeper: error: --storage: {path} is read-only (")
        assert err.count("\n") == 1
        assert not other.exists()  # no sweep.json, no .driver.lock


@pytest.mark.parametrize("command", ["worker", "report"])
def test_a_missing_sqlite_file_is_named_and_never_created(command, tmp_path, results, capsys):
    missing = tmp_path / "missing.db"
    assert main([command, "smoke", "--storage", f"sqlite:///{missing}",
                 "--results", str(results)]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert err == (f"sweeper: error: --storage: {missing} does not exist (a SQLite "
                   "database is made by `sweeper create SPACE --storage URL` or `sweeper "
                   "run`)\n")  # fmt: skip
    assert not missing.exists() and list(results.iterdir()) == []


def test_a_create_that_fails_takes_back_every_file_it_made(tmp_path, monkeypatch):
    def refused(phases):
        raise sqlalchemy.exc.OperationalError("INSERT", {}, Exception("permission denied"))

    monkeypatch.setattr(driver, "create_studies", refused)
    results = tmp_path / "results"  # not there yet: create makes it, and takes it back
    with pytest.raises(sqlalchemy.exc.OperationalError):
        create_sweep(load_space("smoke"), results)
    assert not results.exists()
    kept = tmp_path / "kept"
    (kept / "smoke").mkdir(parents=True)
    (kept / "smoke" / "notes.txt").write_text("mine")
    with pytest.raises(sqlalchemy.exc.OperationalError):
        create_sweep(load_space("smoke"), kept)
    assert [p.name for p in (kept / "smoke").iterdir()] == ["notes.txt"]


@pytest.mark.parametrize("url", ["sqlite:///", "sqlite:///:memory:"])
def test_a_sqlite_database_in_memory_is_refused_before_anything_is_written(tmp_path, capsys, url):
    from sweeper import api
    from sweeper.results.study import StorageUrlError

    results = tmp_path / "results"
    assert main(["run", "smoke", "--storage", url, "--results", str(results)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a SQLite database in memory ends with its process" in err
    with pytest.raises(StorageUrlError, match="in memory ends with its process"):
        api.run("smoke", results, storage=url)
    assert not results.exists()

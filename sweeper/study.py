"""Optuna plumbing chosen by name: storages, samplers and pruners, in one place.

The default storage is an Optuna journal file inside the sweep's results
folder: several processes append to it safely (SQLite locks under parallel
writers). ``--storage URL`` takes any Optuna RDB URL, e.g. PostgreSQL.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
from pathlib import Path
from typing import Any

import optuna
from optuna.storages import BaseStorage, JournalStorage, RDBStorage
from optuna.storages.journal import JournalFileBackend, JournalFileSymlinkLock

JOURNAL_FILE = "journal.log"
SEARCH, RERUNS = "search", "reruns"

optuna.logging.set_verbosity(optuna.logging.WARNING)


class UndoableJournalFile(JournalFileBackend):
    """Optuna's journal file, except that an append that fails is taken back.

    On a full disk a write can land half a record. Optuna's reader skips a
    partial *last* line, but once any other process appends after it (a
    temporary file deleted frees a few blocks) every reader fails on it. So
    a failed append truncates the file back to where it began, under the
    journal's own lock, and the error goes on to the caller as before.
    """

    def __init__(self, path: str) -> None:
        self.path, self.lock = path, JournalFileSymlinkLock(path)
        super().__init__(path, lock_obj=self.lock)

    def append_logs(self, logs: list[dict[str, Any]]) -> None:
        data = "".join(json.dumps(log, separators=(",", ":")) + "\n" for log in logs).encode()
        self.lock.acquire()
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
            try:
                start = os.lseek(fd, 0, os.SEEK_END)
                try:
                    rest = memoryview(data)
                    while rest:  # unbuffered: a short write is seen, not left to close()
                        rest = rest[os.write(fd, rest) :]
                    os.fsync(fd)
                except OSError:
                    with contextlib.suppress(OSError):
                        os.ftruncate(fd, start)
                    raise
            finally:
                os.close(fd)
        finally:
            self.lock.release()


def open_storage(url: str | None, sweep_dir: Path) -> BaseStorage:
    """The sweep's storage: its journal file by default, or the RDB at ``url``."""
    if url is None:
        return JournalStorage(UndoableJournalFile(str(sweep_dir / JOURNAL_FILE)))
    return RDBStorage(url)


def redact(url: str | None) -> str:
    """A storage URL fit to print: the password replaced by ***.

    >>> redact("postgresql://me:secret@db:5432/sweeps")
    'postgresql://me:***@db:5432/sweeps'
    """
    if url is None:
        return f"journal file ({JOURNAL_FILE})"
    return re.sub(r"(//[^:/@]+:)[^@]*@", r"\1***@", url)


class StorageMismatch(ValueError):
    """A sweep opened with a storage other than the one it lives in."""


def storage_record(url: str | None) -> str | None:
    """What a sweep records of its storage: None for its journal file, else the
    URL with any password replaced by ***."""
    return None if url is None else redact(url)


def resolve_storage(recorded: str | None, given: str | None, where: Path) -> str | None:
    """The storage URL to open a sweep with, given what it recorded at creation.

    Without ``--storage``, a sweep on a password-free URL is reopened from the
    record; one whose password was redacted needs the URL again."""
    if given is None:
        if recorded is not None and "***" in recorded:
            raise StorageMismatch(f"{where} lives in {recorded}; pass --storage with the full URL")
        return recorded
    if storage_record(given) != recorded:
        raise StorageMismatch(
            f"{where} was created with storage {recorded or redact(None)}, not {redact(given)}"
        )
    return given


def study_name(sweep: str, phase: str) -> str:
    return sweep if phase == SEARCH else f"{sweep}:{phase}"


def make_sampler(
    name: str, seed: int, grid: dict[str, list] | None = None
) -> optuna.samplers.BaseSampler:
    """Sampler by name, seeded. TPE runs with ``constant_liar`` so that parallel
    workers treat each other's running trials as bad and do not pick the same point."""
    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if name == "grid":
        return optuna.samplers.GridSampler(grid or {}, seed=seed)
    if name == "tpe":
        return optuna.samplers.TPESampler(seed=seed, constant_liar=True)
    raise ValueError(f"unknown sampler {name!r}")


def make_pruner(name: str) -> optuna.pruners.BasePruner:
    if name == "none":
        return optuna.pruners.NopPruner()
    if name == "median":
        return optuna.pruners.MedianPruner(n_startup_trials=5, n_warmup_steps=0)
    raise ValueError(f"unknown pruner {name!r}")

"""The sweep's default storage: an Optuna journal file, kept readable whatever happens to it.

Optuna's journal is one JSON record per line, replayed in order by every
process that opens it. Two things can damage it:

- a write that failed half way (a full disk) or a crash mid-append leaves a
  partial last line. Optuna skips a partial *last* line, but once another
  record is appended behind it every reader fails. ``UndoableJournalFile``
  takes a failed append back at once; ``repair`` cuts what a crash left.
- anything else that wrote into the file (an editor, a stray ``echo >>``,
  a disk error) leaves lines that are not records. Optuna then fails on
  every open, and a run that appended behind them made it so for good.

``repair`` is what ``sweeper run`` does before anything opens the journal
(under the driver's lock, so no other run appends meanwhile): the lines that
are not records are set aside, with their line numbers, in
``journal.damaged.log`` beside the journal, nothing is ever deleted, and the
journal is rewritten atomically with the records alone. Readers (``report``,
``plot``, ``list``) never write: ``read_around`` gives them the records of a
damaged journal in memory, and they say so.

A line that is not a record was either inserted (then nothing is lost) or
took the place of a record (that record is lost; Optuna's replay ignores
what refers to a trial it does not know, so the rest still reads).
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from optuna.storages import JournalStorage
from optuna.storages.journal import BaseJournalBackend, JournalFileBackend

from sweeper.artifacts import DamagedFile, write_file_atomic
from sweeper.locks import FlockLock, locked

JOURNAL_FILE = "journal.log"
DAMAGED_FILE = "journal.damaged.log"


LOCK_FILE = ".journal.lock"


def journal_lock(path: Path) -> FlockLock:
    """The lock every process takes to append to (or repair) the journal at ``path``."""
    return FlockLock(path.with_name(LOCK_FILE))


class UndoableJournalFile(JournalFileBackend):
    """Optuna's journal file, except that an append that fails is taken back.

    On a full disk a write can land half a record; a failed append truncates
    the file back to where it began, under the journal's lock, and the error
    goes on to the caller as before.
    """

    def __init__(self, path: str) -> None:
        self.path, self.lock = path, journal_lock(Path(path))
        super().__init__(path, lock_obj=self.lock)

    def append_logs(self, logs: list[dict[str, Any]]) -> None:
        data = "".join(json.dumps(log, separators=(",", ":")) + "\n" for log in logs).encode()
        with locked(self.lock):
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


@dataclass
class Scan:
    """A journal read line by line: its records, and what is not one."""

    path: Path
    records: list[dict[str, Any]] = field(default_factory=list)
    good: list[bytes] = field(default_factory=list)  # the records' lines, as written
    bad: list[tuple[int, bytes]] = field(default_factory=list)  # (line number, line)
    partial: bytes = b""  # a last line without its newline: a write cut short

    @property
    def damaged(self) -> bool:
        return bool(self.bad or self.partial)

    def where(self) -> str:
        """What is wrong, for a message: 'line 6 is not a journal record',
        'lines 6, 9, 12 and 2 more are not journal records; the last line is cut short'."""
        parts = []
        if len(self.bad) == 1:
            parts.append(f"line {self.bad[0][0]} is not a journal record")
        elif self.bad:
            numbers = ", ".join(str(n) for n, _ in self.bad[:3])
            more = f" and {len(self.bad) - 3} more" if len(self.bad) > 3 else ""
            parts.append(f"lines {numbers}{more} are not journal records")
        if self.partial:
            parts.append("the last line is cut short")
        return "; ".join(parts)


def is_record(value: Any) -> bool:
    """What Optuna's replay needs of a line: an object with an integer op code."""
    return isinstance(value, dict) and type(value.get("op_code")) is int


def scan(path: Path) -> Scan:
    """Every line of the journal at ``path``, sorted into records and the rest."""
    result = Scan(path)
    try:
        handle = open(path, "rb")  # noqa: SIM115 - closed below; the error is the point
    except OSError as error:
        raise DamagedFile(path, f"cannot read the journal ({error.strerror or error})") from None
    with handle:
        for number, line in enumerate(handle, start=1):
            if not line.endswith(b"\n"):
                result.partial = line
                break
            try:
                value = json.loads(line)
            except ValueError:  # not JSON, or not UTF-8
                value = None
            if is_record(value):
                result.records.append(value)
                result.good.append(line)
            elif line.strip():
                result.bad.append((number, line))
    return result


def repair(path: Path) -> Scan | None:
    """Set aside what is not a record (see the module docstring); None if the
    journal is whole. Call with the sweep's driver lock held."""
    if not path.exists() or not scan(path).damaged:
        return None  # the common case, without waiting for anyone's lock
    with locked(journal_lock(path)):
        found = scan(path)
        if not found.damaged:
            return None
        aside = path.with_name(DAMAGED_FILE)
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        entry = [f"# {stamp}: set aside from {path.name}\n".encode()]
        entry += [f"# line {n}:\n".encode() + line for n, line in found.bad]
        if found.partial:
            entry.append(b"# partial last line (no newline):\n" + found.partial + b"\n")
        with open(aside, "ab") as handle:  # first, so that nothing is lost on a crash
            handle.write(b"".join(entry))
            handle.flush()
            os.fsync(handle.fileno())
        write_file_atomic(path, b"".join(found.good))
    return found


# Room kept on the results disk for the journal's last records. When the disk
# fills, the trials that were training must still be queued again as
# interrupted (no attempt spent); that takes a few journal appends, which a
# full disk refuses. The first process that meets the full disk frees this
# file, and the appends fit; the next run keeps the room again.
RESERVE_FILE = ".journal-reserve"
RESERVE_BYTES = 8 * 2**20


def keep_reserve(folder: Path) -> None:
    """Hold ``RESERVE_BYTES`` on the journal's disk (best effort: a disk that cannot
    spare it was refused before, by the driver's free-space check)."""
    path = folder / RESERVE_FILE
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o600)
        try:
            os.posix_fallocate(fd, 0, RESERVE_BYTES)
        finally:
            os.close(fd)


def release_reserve(folder: Path) -> bool:
    """Free the reserve, so that the journal can take its last records; whether
    there was one."""
    try:
        (folder / RESERVE_FILE).unlink()
    except OSError:
        return False
    return True


class _Records(BaseJournalBackend):
    """A journal's records held in memory, read-only: a damaged journal, read around."""

    def __init__(self, records: list[dict[str, Any]]) -> None:
        self.records = records

    def read_logs(self, log_number_from: int) -> Iterator[dict[str, Any]]:
        yield from self.records[log_number_from:]

    def append_logs(self, logs: list[dict[str, Any]]) -> None:
        raise OSError(f"{DAMAGED_FILE}: a damaged journal is read-only until `sweeper run`")


def open_journal(path: Path) -> JournalStorage:
    """The journal at ``path`` for running a sweep (``repair`` it first)."""
    return _replayed(path, lambda: UndoableJournalFile(str(path)))


def _replayed(path: Path, backend) -> JournalStorage:
    """A JournalStorage over ``backend()``; records Optuna cannot replay (objects with
    an op code but not its fields: a hand-made line) and a journal that cannot be
    read at all are a ``DamagedFile``, one line naming it."""
    try:
        return JournalStorage(backend())
    except OSError as error:
        raise DamagedFile(path, f"cannot read the journal ({error.strerror or error})") from None
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise DamagedFile(path, f"a record Optuna cannot replay ({type(error).__name__}: "
                                f"{str(error)[:80]})") from None  # fmt: skip


def read_around(path: Path) -> tuple[JournalStorage, Scan | None]:
    """The journal for reading: as it is if it is whole, else its records alone
    (in memory; nothing is written). The scan says what was left out."""
    if not path.exists():
        return open_journal(path), None
    found = scan(path)
    if not found.bad:  # a partial last line alone: Optuna skips it itself
        return open_journal(path), None
    return _replayed(path, lambda: _Records(found.records)), found

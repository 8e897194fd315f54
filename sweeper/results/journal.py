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

from sweeper.results.artifacts import DamagedFile, write_file_atomic
from sweeper.results.layout import DAMAGED_FILE, JOURNAL_LOCK, JOURNAL_RESERVE
from sweeper.results.locks import FlockLock, locked


def journal_lock(path: Path) -> FlockLock:
    """The lock every process takes to append to (or repair) the journal at ``path``."""
    return FlockLock(path.with_name(JOURNAL_LOCK))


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
    good: list[tuple[int, bytes, dict[str, Any]]] = field(default_factory=list)  # number, line
    bad: list[tuple[int, bytes]] = field(default_factory=list)  # (line number, line)
    partial: bytes = b""  # a last line without its newline: a write cut short, or under way

    @property
    def records(self) -> list[dict[str, Any]]:
        return [record for _, _, record in self.good]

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

    def replay(self) -> JournalStorage:
        """The records replayed in memory, once every record Optuna cannot replay
        (an unknown op code, a hand-made line without its fields) is moved to
        ``bad`` as well. Replay is in order and stops at the first such record,
        so a bisection over prefixes finds each in log2(n) replays."""
        while True:
            storage = _replay(self.records)
            if storage is not None:
                return storage
            records = self.records
            fits, fails = 0, len(records)  # records[:fits] replays, records[:fails] does not
            while fails - fits > 1:
                middle = (fits + fails) // 2
                if _replay(records[:middle]) is None:
                    fails = middle
                else:
                    fits = middle
            number, line, _ = self.good.pop(fails - 1)
            self.bad = sorted([*self.bad, (number, line)])


def is_record(value: Any) -> bool:
    """The least Optuna's replay needs of a line: an object with an integer op code."""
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
                result.good.append((number, line, value))
            elif line.strip():
                result.bad.append((number, line))
    return result


def checked(path: Path) -> Scan:
    """``scan``, with the records Optuna cannot replay sorted out too."""
    found = scan(path)
    found.replay()
    return found


def repair(path: Path) -> Scan | None:
    """Set aside what is not a record (see the module docstring); None if the
    journal is whole. Call with the sweep's driver lock held."""
    if not path.exists() or not checked(path).damaged:
        return None  # the common case, without waiting for anyone's lock
    with locked(journal_lock(path)):
        found = checked(path)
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
        write_file_atomic(path, b"".join(line for _, line, _ in found.good))
    return found


# Room kept on the results disk for the journal's last records. When the disk
# fills, the trials that were training must still be queued again as
# interrupted (no attempt spent); that takes a few journal appends, which a
# full disk refuses. The first process that meets the full disk frees this
# file, and the appends fit; the next run keeps the room again.
RESERVE_BYTES = 8 * 2**20


def keep_reserve(folder: Path) -> None:
    """Hold ``RESERVE_BYTES`` on the journal's disk (best effort: a disk that cannot
    spare it was refused before, by the driver's free-space check)."""
    path = folder / JOURNAL_RESERVE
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
        (folder / JOURNAL_RESERVE).unlink()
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
    try:
        return JournalStorage(UndoableJournalFile(str(path)))
    except OSError as error:
        raise DamagedFile(path, f"cannot read the journal ({error.strerror or error})") from None
    except Exception as error:  # a record Optuna cannot replay: `sweeper run` sets it aside
        problem = f"{type(error).__name__}: {str(error)[:80]}"
        raise DamagedFile(path, f"a record Optuna cannot replay ({problem})") from None


def _replay(records: list[dict[str, Any]]) -> JournalStorage | None:
    """``records`` replayed by Optuna in memory, or None if one of them cannot be."""
    try:
        return JournalStorage(_Records(records))
    except Exception:  # whatever a record without its fields raises in Optuna's replay
        return None


def read_around(path: Path) -> tuple[JournalStorage, Scan | None]:
    """The journal for reading, replayed in memory from its records alone (nothing is
    written), and what was left out, if anything. A partial last line is not
    damage here: a run may be writing it right now."""
    if not path.exists():
        return open_journal(path), None
    found = scan(path)
    storage = found.replay()
    return storage, (found if found.bad else None)

"""Locks that coordinate every process working on one sweep.

``sweep_lock`` serialises claiming trials, queueing retries and queueing the
leaderboard re-runs. With a PostgreSQL storage it is a PostgreSQL advisory
lock, so workers on any number of machines share it; otherwise it is a
``flock`` on a file in the sweep's folder (one machine). ``driver_lock``
marks a running ``sweeper run`` on this machine. Both are released by the
kernel or the server when their process dies, and so is ``FlockLock``, the
lock the journal file takes for each append (``sweeper.results.journal``).
"""

from __future__ import annotations

import fcntl
import functools
import hashlib
import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sweeper.results.layout import CLAIM_LOCK, DRIVER_LOCK


class FlockLock:
    """An exclusive ``flock`` on ``path``, which the kernel releases the moment its
    holder dies; with the acquire/release of Optuna's journal locks, so the
    journal file takes it too.

    Optuna's default lock is a symlink, which outlives a killed holder: every
    other process then waits its 30 s grace period and breaks it, and breaks it
    just the same from a live holder that was merely slow (a loaded disk), so
    two appends can interleave. The journal is a local file (one machine's
    workers; other machines share a sweep through PostgreSQL), where flock is
    exact. One object may serve several threads: each acquire opens its own
    descriptor, and a thread lock orders the threads that share it."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.guard = threading.Lock()
        self.fd: int | None = None

    def acquire(self) -> bool:
        self.guard.acquire()
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)  # less the umask
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)
            except BaseException:
                os.close(fd)
                raise
        except BaseException:
            self.guard.release()
            raise
        self.fd = fd
        return True

    def release(self) -> None:
        fd, self.fd = self.fd, None
        try:
            if fd is not None:
                os.close(fd)  # closing the only descriptor drops the flock
        finally:
            self.guard.release()


@contextmanager
def locked(lock: FlockLock) -> Iterator[None]:
    lock.acquire()
    try:
        yield
    finally:
        lock.release()


@contextmanager
def sweep_lock(sweep_dir: Path, storage_url: str | None = None, name: str = "") -> Iterator[None]:
    """Hold the sweep's claim lock for the duration of the block."""
    if storage_url is not None and storage_url.startswith("postgresql"):
        with _advisory_lock(storage_url, f"sweeper:{name}"):
            yield
        return
    sweep_dir.mkdir(parents=True, exist_ok=True)
    with locked(FlockLock(sweep_dir / CLAIM_LOCK)):
        yield


@contextmanager
def database_lock(storage_url: str, key: str) -> Iterator[None]:
    """Hold a lock named ``key`` on the database itself: a PostgreSQL advisory lock,
    shared by every machine. Other databases get none (SQLite serialises its
    writers itself; a MySQL server shared by many machines is not supported)."""
    if not storage_url.startswith("postgresql"):
        yield
        return
    with _advisory_lock(storage_url, key):
        yield


@functools.cache
def unpooled_engine(url: str):
    """One engine per database URL and process, for short single connections
    (a lock, a look at the tables): each opens its own and closes it after."""
    import sqlalchemy

    from sweeper.results import connections  # noqa: F401 - it waits for a free slot

    return sqlalchemy.create_engine(url, poolclass=sqlalchemy.pool.NullPool)


@contextmanager
def _advisory_lock(url: str, key: str) -> Iterator[None]:
    import sqlalchemy

    number = int.from_bytes(hashlib.sha256(key.encode()).digest()[:8], "big", signed=True)
    with unpooled_engine(url).connect() as connection:
        connection.execute(sqlalchemy.text("SELECT pg_advisory_lock(:k)"), {"k": number})
        try:
            yield
        finally:
            connection.execute(sqlalchemy.text("SELECT pg_advisory_unlock(:k)"), {"k": number})


class DriverBusy(RuntimeError):
    """Another driver process holds the sweep."""


@contextmanager
def driver_lock(sweep_dir: Path) -> Iterator[None]:
    """Hold the sweep's driver lock, or raise DriverBusy if another process has it."""
    path = sweep_dir / DRIVER_LOCK
    with open(path, "a+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            raise DriverBusy(f"{sweep_dir} is being run by {holder}") from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()}")
        handle.flush()
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)

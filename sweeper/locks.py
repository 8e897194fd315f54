"""File locks that coordinate the processes of one sweep on one machine.

``sweep_lock`` serialises claiming trials and queueing retries and re-runs.
``driver_lock`` marks a running ``sweeper run``: while it is held, trials left
RUNNING by an earlier, dead run can be recognised as orphans. Both are
``flock`` locks, released by the kernel when their process dies.
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

CLAIM_LOCK = ".claim.lock"
DRIVER_LOCK = ".driver.lock"


@contextmanager
def sweep_lock(sweep_dir: Path) -> Iterator[None]:
    """Hold the sweep's claim lock for the duration of the block."""
    with open(sweep_dir / CLAIM_LOCK, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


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

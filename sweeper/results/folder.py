"""A sweep's folder made and kept sound: created with its record, checked
against the space, probed for room, its journal repaired before use.

What is where in it is ``sweeper.results.layout``; this is what ``sweeper run``
and ``sweeper worker`` do to the folder before any trial runs.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from sweeper.results import artifacts, journal
from sweeper.results.layout import (
    DAMAGED_FILE,
    JOURNAL_FILE,
    RUN_DIRS,
    RUN_WRITES,
    SWEEP_RECORD,
    sweep_dir,
)
from sweeper.results.study import create_tables, resolve_storage, storage_record
from sweeper.space import Space


class SweepMismatch(ValueError):
    """The results folder holds a sweep made from a different space."""


class ResultsUnwritable(ValueError):
    """The results folder cannot take the sweep's files."""


MIN_FREE_BYTES = 200 * 2**20


def check_writable(folder: Path) -> None:
    """Fail before any training if ``folder`` cannot be written or is nearly full."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        # A probe of its own: workers started together probe the same folder at once.
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".write-test-")
        try:
            os.write(fd, b"ok")
            os.fsync(fd)
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as error:
        raise ResultsUnwritable(
            f"{folder}: cannot write results there ({error.strerror or error})"
        ) from None
    free = shutil.disk_usage(folder).free
    if free < MIN_FREE_BYTES:
        raise ResultsUnwritable(
            f"{folder}: only {free / 2**20:.0f} MiB free, {MIN_FREE_BYTES / 2**20:.0f} MiB needed"
        )


# File systems that several machines mount at once (Linux's names in /proc/mounts).
NETWORK_FILE_SYSTEMS = frozenset({
    "nfs", "nfs4", "cifs", "smb3", "smbfs", "9p", "afs", "ceph", "glusterfs", "lustre",
    "gpfs", "beegfs", "panfs", "pvfs2", "orangefs", "wekafs", "fuse.sshfs",
    "fuse.glusterfs", "fuse.ceph", "fuse.juicefs", "fuse.s3fs", "fuse.gcsfuse",
})  # fmt: skip
MOUNTS = Path("/proc/self/mounts")


def network_file_system(path: Path, mounts: Path = MOUNTS) -> str | None:
    """The type of the network file system ``path`` lies on, or None: a local one,
    or a system without ``/proc/self/mounts`` (then nothing can be told)."""
    try:
        lines = mounts.read_text().splitlines()
    except OSError:
        return None
    where = os.path.realpath(path)
    best, kind = "", None
    for line in lines:
        fields = line.split()
        if len(fields) < 3:
            continue
        # the kernel writes a space in a mount point as \040, a tab as \011...
        point = re.sub(r"\\([0-7]{3})", lambda m: chr(int(m.group(1), 8)), fields[1])
        inside = where == point or where.startswith(point.rstrip("/") + "/")
        if inside and len(point) >= len(best):
            best, kind = point, fields[2]
    return kind if kind in NETWORK_FILE_SYSTEMS else None


def prepare_sweep(
    space: Space, results_root: Path, storage_url: str | None
) -> tuple[Path, str | None]:
    """Create the sweep's folder and record, or check that an existing one matches
    (same space, same storage). Returns the folder and the storage URL to use.

    Nothing is written before every check has passed and a storage URL has
    answered: a sweep refused, or one whose database is down, leaves no folder
    behind that a later run would have to be told about."""
    folder = sweep_dir(results_root, space.name)
    for part in RUN_WRITES:  # a symlink in the sweep's folder must not take a write elsewhere
        artifacts.sweep_path(folder, part)
    for part in RUN_DIRS:
        path = artifacts.sweep_path(folder, *part.split("/"))
        if path.exists() and not path.is_dir():
            raise ResultsUnwritable(f"{path}: expected a folder of the sweep, found a file")
    resolved = json.loads(json.dumps(space.to_dict()))
    record_path = folder / SWEEP_RECORD
    record = artifacts.read_json(record_path) if record_path.exists() else None
    if record is not None:
        storage_url = resolve_storage(record["storage"], storage_url, folder)
        recorded = record["space"]
        if recorded != resolved:
            changed = sorted(
                k for k in set(recorded) | set(resolved) if recorded.get(k) != resolved.get(k)
            )
            raise SweepMismatch(
                f"{folder} holds a sweep of a different space ({', '.join(changed)} changed); "
                "use --name to start a new sweep"
            )
    if storage_url is not None:
        create_tables(storage_url)  # connects: a storage that does not answer stops here
    check_writable(folder)
    shared = None if storage_url is not None else network_file_system(folder)
    if shared is not None:
        warn(
            f"{folder / JOURNAL_FILE} is on a network file system ({shared}): its file "
            "locks hold between the processes of one machine only, so run every worker of "
            "this sweep on this machine, or give it --storage postgresql://... to share it"
        )
    if record is None:
        artifacts.write_json_atomic(
            record_path,
            {
                "space": resolved,
                "source_file": space.source_file,
                "storage": storage_record(storage_url),
            },
        )
    return folder, storage_url


def warn(message: str) -> None:
    print(f"sweeper: warning: {message}", file=sys.stderr)


def repair_storage(folder: Path, storage_url: str | None, log: Callable[[str], None]) -> None:
    """Set aside what damaged the sweep's journal before anything appends to it
    (``sweeper.results.journal``). Under the driver lock."""
    if storage_url is not None:
        return
    found = journal.repair(folder / JOURNAL_FILE)
    if found is not None:
        aside = found.path.with_name(DAMAGED_FILE)
        log(f"{found.path}: {found.where()} (damaged); set aside in {aside}, "
            f"{len(found.records)} records kept")  # fmt: skip

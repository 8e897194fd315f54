"""Files a sweep leaves behind, always written atomically.

A trial's folder is assembled under a temporary name and renamed into place,
so ``trials/<number>/`` either holds every file of a finished trial or does
not exist; single files (the leaderboard, sweep.json) go through a temporary
file and ``os.replace``. A crash mid-write never leaves half a result.

The folder's layout (what is where) is ``sweeper.results.layout``; a trial's
files (their names, their writing and reading) are ``sweeper.results.trial_files``.

Reading goes through here too (``read_json``, ``read_array``, ``load_weights``),
so a file that is damaged or was tampered with gives one ``DamagedFile`` error
naming it and what is wrong, whichever command read it. And every path a
command writes into a sweep comes from ``sweep_path`` (``trial_dir`` included):
a sweep name such as ``../elsewhere`` or a ``trials/`` that is a symlink never
makes a command write outside its results folder (``OutsideResults``).
"""

from __future__ import annotations

import contextlib
import errno
import glob
import io
import json
import os
import pickle
import re
import shutil
import socket
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch


class ResultsError(ValueError):
    """A results folder that cannot be used as it is; one line that names the path."""


class DamagedFile(ResultsError):
    """A file of a results folder that is not what the layout says (truncated,
    damaged, tampered with): the message names the file and what is wrong."""

    def __init__(self, path: Path, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path, self.problem = path, problem


class Unwritable(ResultsError):
    """A command's files cannot be written into a results folder (read-only, full)."""


class OutsideResults(ResultsError):
    """A path of a sweep that leads, through ``..`` or a symlink, out of its results folder."""


# The errors of a results folder that is full or cannot be written: no trial's fault.
DISK_ERRORS = {errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EROFS, errno.EPERM}


def is_disk_error(error: BaseException) -> bool:
    return isinstance(error, OSError) and error.errno in DISK_ERRORS


def _umask() -> int:
    current = os.umask(0)
    os.umask(current)
    return current


# mkstemp/mkdtemp create private (0600/0700) entries; results are meant to be
# shared, so they get the permissions a plain open() would have given them.
FILE_MODE = 0o666 & ~_umask()
DIR_MODE = 0o777 & ~_umask()


def _temp_prefix(path: Path) -> str:
    """How a temporary file or folder for ``path`` begins: hidden, and naming the
    process that writes it, so that what a killed process left can be found."""
    return f".{path.name}.{_writer_tag()}{os.getpid()}."


def _writer_tag() -> str:
    """This machine, in temporary names (results may be shared between machines)."""
    return f"{socket.gethostname()}-pid"


def remove_leftovers(folder: Path, pid: int) -> int:
    """Remove the temporary files and folders that process ``pid`` of this machine
    left under ``folder`` (killed mid-write: nothing else will ever finish them).
    Returns how many."""
    found = list(folder.glob(f"**/.*.{glob.escape(_writer_tag())}{pid}.*.tmp"))
    for path in found:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)
    return len(found)


def leftover_writers(folder: Path) -> set[int]:
    """The pids of this machine's processes whose temporary files are under ``folder``."""
    tag = _writer_tag()
    pattern = re.compile(rf"\.{re.escape(tag)}(\d+)\.[^.]+\.tmp$")
    matches = (pattern.search(p.name) for p in folder.glob(f"**/.*.{glob.escape(tag)}*.tmp"))
    return {int(m.group(1)) for m in matches if m}


def write_file_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=_temp_prefix(path), suffix=".tmp")
    try:
        os.fchmod(fd, FILE_MODE)
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json_atomic(path: Path, payload: Any) -> None:
    """JSON with keys in their given order (a space's parameters keep the file's order)."""
    write_file_atomic(path, (json.dumps(payload, indent=2) + "\n").encode())


def npy_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def torch_bytes(obj: Any) -> bytes:
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getvalue()


def write_dir_atomic(final: Path, fill: Callable[[Path], None]) -> None:
    """Let ``fill`` populate a temporary sibling folder, then rename it to ``final``."""
    final.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=final.parent, prefix=_temp_prefix(final), suffix=".tmp"))
    try:
        staging.chmod(DIR_MODE)
        fill(staging)
        if final.exists():  # never expected; kept aside rather than deleted
            final.rename(final.with_name(f"{final.name}.replaced-{time.time_ns()}"))
        os.replace(staging, final)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def inside(root: Path, path: Path) -> Path:
    """``path``, once checked that it lies under ``root`` with every symlink resolved.

    ``root`` may itself be a symlink (results kept on another disk); what is
    refused is a path that ``..`` or a symlink below ``root`` takes elsewhere."""
    real_root, real = root.resolve(), path.resolve()
    if real != real_root and real_root not in real.parents:
        raise OutsideResults(f"{path} leads outside {root} (to {real})")
    return path


def sweep_path(sweep_dir: Path, *parts: str) -> Path:
    """A path of the sweep's layout, confined to its results folder.

    A sweep folder is always a direct child of its results folder
    (``report.resolve_sweep`` takes names only, ``layout.sweep_dir`` checks
    them), so that parent is the root every write must stay under."""
    return inside(sweep_dir.parent, sweep_dir.joinpath(*parts))


def set_aside(path: Path, tag: str) -> Path:
    """Rename ``path`` to ``<name>.<tag>`` (``<name>.<tag>-2``... if taken): a file a
    command cannot use is kept for whoever wants it, never deleted."""
    target, n = path.with_name(f"{path.name}.{tag}"), 1
    while target.exists():
        n += 1
        target = path.with_name(f"{path.name}.{tag}-{n}")
    path.rename(target)
    return target


@contextlib.contextmanager
def writing(folder: Path, what: str) -> Iterator[None]:
    """Turn a failed write of ``what`` into ``folder`` (read-only, full) into one line."""
    try:
        yield
    except OSError as error:
        raise Unwritable(
            f"{folder}: cannot write {what} there ({error.strerror or error})"
        ) from None


def error_text(error: BaseException) -> str:
    """The first sentence of a library's error, enough for a one-line message."""
    text = (str(error).strip().splitlines() or [""])[0]
    return text.split(". ", 1)[0] or type(error).__name__


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as error:
        raise DamagedFile(path, f"cannot read it ({error.strerror or error})") from None


JSON_NAMES = {dict: "an object", list: "an array", str: "a string", bool: "true or false",
              int: "an integer", float: "a number", type(None): "null"}  # fmt: skip
NUMBER = (int, float)
# What a JSON file holds, checked as it is read: its top-level type and the keys
# its readers use, with their types.
JsonShape = tuple[type, dict[str, tuple[type, ...]]]
# The shapes of the sweep's own JSON files; a trial's are sweeper.results.trial_files'
# (JSON_SHAPES), which passes them in. Other files: any JSON.
JSON_FILES: dict[str, JsonShape] = {
    "sweep.json": (dict, {"space": (dict,), "storage": (str, type(None))}),
    "runs.json": (list, {}),
}  # fmt: skip


def _kind(types: tuple[type, ...]) -> str:
    return " or ".join(JSON_NAMES.get(t, t.__name__) for t in types)


def read_json(path: Path, shape: JsonShape | None = None) -> Any:
    """A JSON file of the layout, checked against ``shape`` (None: its name's in
    ``JSON_FILES``): DamagedFile if it is not JSON or not the shape its readers
    rely on."""
    try:
        payload = json.loads(_read_bytes(path))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise DamagedFile(path, f"not JSON ({error})") from None
    top, keys = shape or JSON_FILES.get(path.name, (object, {}))
    if not isinstance(payload, top):
        raise DamagedFile(path, f"expected {_kind((top,))}, got {_kind((type(payload),))}")
    for key, types in keys.items():
        if key not in payload:
            raise DamagedFile(path, f"no {key!r} in it")
        got = type(payload[key])  # exact: JSON's true and false are no integers
        if got not in types:
            raise DamagedFile(path, f"{key}: expected {_kind(types)}, got {_kind((got,))}")
    return payload


def read_array(path: Path) -> np.ndarray:
    """A one-dimensional array of numbers from a ``.npy`` file of the layout.

    Read with ``allow_pickle=False`` and as ``.npy`` only (never an ``.npz``
    archive), so a results folder can never run code; DamagedFile otherwise."""
    try:
        array = np.lib.format.read_array(io.BytesIO(_read_bytes(path)), allow_pickle=False)
    except ValueError as error:  # bad magic, a truncated header or body, an object array
        raise DamagedFile(path, f"not an array file ({error_text(error)})") from None
    if array.ndim != 1 or array.dtype.kind not in "biuf":
        raise DamagedFile(path, f"expected a 1-d array of numbers, got {array.dtype} of "
                                f"shape {array.shape}")  # fmt: skip
    return array


def _archive_problem(data: bytes) -> str | None:
    """Why ``data`` cannot be the zip archive torch.save writes (``torch_bytes``), or None:
    torch's own errors for these say little ("negative seek value")."""
    if not data.startswith(b"PK\x03\x04"):
        return "not an archive of torch.save"
    if b"PK\x05\x06" not in data[-(22 + 0xFFFF) :]:  # a zip ends with this record
        return "truncated: the archive has no end"
    return None


def load_plain(path: Path, expected: str = "plain data") -> Any:
    """What ``torch_bytes`` wrote, if it is plain data (dicts, lists, numbers,
    strings, tensors): read with ``weights_only``, so that a results folder can
    never run code. DamagedFile for anything else."""
    data = _read_bytes(path)
    problem = _archive_problem(data)
    if problem:
        raise DamagedFile(path, problem)
    try:
        with warnings.catch_warnings():  # e.g. "Detected pickle protocol 4": not a second line
            warnings.simplefilter("ignore")
            return torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:  # weights_only refused an object
        raise DamagedFile(path, f"it holds objects other than {expected}; not loaded") from None
    except Exception as error:  # torch.load's many ways to fail: zip, EOF, KeyError...
        raise DamagedFile(path, error_text(error)) from None


def load_weights(path: Path) -> dict[str, torch.Tensor]:
    """Trained weights, as names -> tensors (``load_plain``: a results folder can never
    run code). DamagedFile for anything else (whether the tensors fit the trial's
    network is the agent's ``load_policy`` to say)."""
    try:
        weights = load_plain(path, "tensors")
    except DamagedFile as error:
        raise DamagedFile(path, f"not a weights file ({error.problem})") from None
    if not isinstance(weights, dict) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in weights.items()
    ):
        raise DamagedFile(path, f"not a weights file (expected names -> tensors, got "
                                f"{type(weights).__name__})")  # fmt: skip
    return weights

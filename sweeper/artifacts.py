"""Files a sweep leaves behind, always written atomically.

A trial's folder is assembled under a temporary name and renamed into place,
so ``trials/<number>/`` either holds every file of a finished trial or does
not exist; single files (the leaderboard, sweep.json) go through a temporary
file and ``os.replace``. A crash mid-write never leaves half a result.

Layout of ``results/<sweep>/``::

    sweep.json                 the resolved space the sweep was created from
    journal.log                Optuna journal storage (default storage)
    trials/<number>/           one search trial
        scores.npy             return of every training episode
        losses.npy             mean TD loss of every episode (NaN: no update)
        eval.npy               returns of the greedy evaluation episodes
        config.json            resolved config, params, seed, env, budget
        result.json            objective, stop reason, steps, wall time
        weights.pt             trained weights (a state_dict)
    reruns/<number>/           one leaderboard re-run, same files
    leaderboard.csv            the top configurations over several seeds
    runs.json                  every `sweeper run` of the sweep: its wall time (sweeper.history)
    plots/                     PNGs (sweeper.plots); report.html (sweeper.html)
    videos/                    MP4s of `sweeper replay --video`
    live/<worker>.json         what each running worker trains now (sweeper.progress)
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

TRIALS_DIR = {"search": "trials", "reruns": "reruns"}
PLOTS_DIR = "plots"


def _umask() -> int:
    current = os.umask(0)
    os.umask(current)
    return current


# mkstemp/mkdtemp create private (0600/0700) entries; results are meant to be
# shared, so they get the permissions a plain open() would have given them.
FILE_MODE = 0o666 & ~_umask()
DIR_MODE = 0o777 & ~_umask()


def write_file_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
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
    staging = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}.", suffix=".tmp"))
    try:
        staging.chmod(DIR_MODE)
        fill(staging)
        if final.exists():  # never expected; kept aside rather than deleted
            final.rename(final.with_name(f"{final.name}.replaced-{time.time_ns()}"))
        os.replace(staging, final)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def trial_dir(sweep_dir: Path, phase: str, number: int) -> Path:
    return sweep_dir / TRIALS_DIR[phase] / str(number)


def read_json(path: Path) -> Any:
    return json.loads(path.read_text())


def load_weights(path: Path) -> dict[str, torch.Tensor]:
    """Trained weights; ``weights_only`` so a results folder can never run code."""
    return torch.load(path, map_location="cpu", weights_only=True)

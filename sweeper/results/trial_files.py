"""A trial's files: their names, their writing and their reading.

The one place that says what a trial's folder holds, whether it is a sweep's
(``trials/<number>/``, ``reruns/<number>/``: ``sweeper.results.layout``), a PBT
member's inside it (``members/<k>/``) or ``sweeper train --out``'s::

    scores.npy      return of every training episode
    losses.npy      mean TD loss of every episode (NaN: no update); learners only
    eval.npy        returns of the greedy evaluation episodes
    config.json     resolved config, params, seed, env, budget
    result.json     objective, stop reason, steps, wall time
    weights.pt      trained weights (a state_dict); learners only
    lineage.json    a PBT population's lineage (sampler: pbt; its own files are
                    its best member's)
    members/<k>/    each member of a PBT population: the same files
    seeds/<i>/      each seed of a trial trained on several (``seeds_per_trial``):
                    the same files; the trial's own are its first seed's, but its
                    result.json holds the score of all of them and each one's
    curves.png      ``sweeper train``'s picture of its curves (a sweep's are in plots/)

``write_trial`` writes one run's files, each atomically, into the folder that
``artifacts.write_dir_atomic`` assembles. Every reader here goes through
``sweeper.results.artifacts``'s checked reads, so a damaged file is one
``DamagedFile`` naming it; the JSON files are checked against ``JSON_SHAPES``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from agents import RunResult
from sweeper.results import artifacts
from sweeper.results.artifacts import NUMBER, DamagedFile

SCORES = "scores.npy"
LOSSES = "losses.npy"
EVAL = "eval.npy"
CONFIG = "config.json"
RESULT = "result.json"
WEIGHTS = "weights.pt"
LINEAGE = "lineage.json"
MEMBERS_DIR = "members"
SEEDS_DIR = "seeds"
CURVES = "curves.png"

# A trial's arrays by the names the API gives them (``Sweep.curves``).
ARRAYS = {"scores": SCORES, "losses": LOSSES, "eval": EVAL}

# What each JSON file of a trial holds, checked as it is read: its top-level type
# and the keys its readers use, with their types (``artifacts.read_json``).
JSON_SHAPES: dict[str, artifacts.JsonShape] = {
    CONFIG: (dict, {"agent": (str,), "config": (dict,), "env": (dict,), "seed": (int,),
                    "eval_seed": (int,)}),
    RESULT: (dict, {"stop_reason": (str,), "steps": (int,), "episodes": (int,),
                    "train_last100": NUMBER, "eval_mean": (*NUMBER, type(None)),
                    "wall_time_s": NUMBER}),
    LINEAGE: (list, {}),  # its entries: agents.pbt.lineage_problem
}  # fmt: skip


def member_dir(trial: Path, member: int) -> Path:
    """Member ``member``'s files inside a PBT population's trial folder."""
    return trial / MEMBERS_DIR / str(member)


def seed_dir(trial: Path, index: int) -> Path:
    """Seed ``index``'s files (0 first) inside the folder of a trial trained on several."""
    return trial / SEEDS_DIR / str(index)


def seed_dirs(trial: Path) -> list[Path]:
    """The seeds' folders of a trial trained on several, in seed order (none: one seed)."""
    seeds = trial / SEEDS_DIR
    if not seeds.is_dir():
        return []
    return sorted((p for p in seeds.iterdir() if p.name.isdigit()), key=lambda p: int(p.name))


def write_trial(folder: Path, record: dict[str, Any], result: RunResult, returns: np.ndarray,
                outcome: dict[str, Any]) -> None:  # fmt: skip
    """One run's files in ``folder``: ``record`` as its config.json, ``outcome`` as
    its result.json, ``returns`` (its greedy evaluation) as its eval.npy."""
    folder.mkdir(parents=True, exist_ok=True)
    artifacts.write_file_atomic(folder / SCORES, artifacts.npy_bytes(result.scores))
    if result.losses is not None:
        artifacts.write_file_atomic(folder / LOSSES, artifacts.npy_bytes(result.losses))
    artifacts.write_file_atomic(folder / EVAL, artifacts.npy_bytes(returns))
    if result.weights is not None:
        artifacts.write_file_atomic(folder / WEIGHTS, artifacts.torch_bytes(result.weights))
    artifacts.write_json_atomic(folder / CONFIG, record)
    artifacts.write_json_atomic(folder / RESULT, outcome)


def write_lineage(folder: Path, lineage: list[dict[str, Any]]) -> None:
    """A PBT population's lineage in its trial folder."""
    artifacts.write_json_atomic(folder / LINEAGE, lineage)


def _read_json(folder: Path, name: str) -> Any:
    return artifacts.read_json(folder / name, JSON_SHAPES[name])


def read_config(folder: Path) -> dict[str, Any]:
    """The trial's config.json: what it trained, with what, how long."""
    return _read_json(folder, CONFIG)


def read_result(folder: Path) -> dict[str, Any]:
    """The trial's result.json: its outcome."""
    return _read_json(folder, RESULT)


def read_lineage(folder: Path) -> list[Any]:
    """A PBT population's lineage.json (whether its entries are a lineage is
    ``agents.pbt.lineage_problem``'s to say)."""
    return _read_json(folder, LINEAGE)


def read_weights(folder: Path) -> dict[str, torch.Tensor]:
    """The trial's trained weights, names -> tensors (``artifacts.load_weights``)."""
    return artifacts.load_weights(folder / WEIGHTS)


def read_curves(folder: Path, keys: tuple[str, ...] = tuple(ARRAYS)) -> dict[str, np.ndarray]:
    """The arrays among ``keys`` (of ``ARRAYS``) that the trial's folder has."""
    paths = {key: folder / ARRAYS[key] for key in keys}
    return {key: artifacts.read_array(path) for key, path in paths.items() if path.exists()}


def read_eval(folder: Path) -> np.ndarray | None:
    """The returns of the trial's greedy evaluation; None where it has no eval.npy."""
    return read_curves(folder, ("eval",)).get("eval")


def read_scores(folder: Path) -> np.ndarray:
    """The return of every training episode of the trial (DamagedFile when missing)."""
    return artifacts.read_array(folder / SCORES)


def read_training(folder: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """The trial's episode returns and, for learners, its losses, one per episode:
    DamagedFile where they do not match."""
    scores = read_scores(folder)
    losses = read_curves(folder, ("losses",)).get("losses")
    if losses is not None and len(losses) != len(scores):
        problem = f"{len(losses)} losses for the {len(scores)} episodes of {SCORES}"
        raise DamagedFile(folder / LOSSES, problem)
    return scores, losses

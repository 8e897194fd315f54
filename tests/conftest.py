"""Shared test set-up: one thread (torch and BLAS), deterministic and quiet."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from agents.base import use_one_core

use_one_core()
ROOT = Path(__file__).resolve().parent.parent
SWEEPER = str(Path(sys.executable).parent / "sweeper")
# A storage URL in the developer's own environment must not send the tests' sweeps there.
os.environ.pop("SWEEPER_STORAGE", None)


@pytest.fixture
def results(tmp_path: Path) -> Path:
    folder = tmp_path / "results"
    folder.mkdir()
    return folder


@pytest.fixture
def write_space(tmp_path: Path):
    """Write a YAML space into a temporary folder; returns its path."""

    def write(text: str, name: str = "space") -> Path:
        path = tmp_path / f"{name}.yaml"
        path.write_text(text)
        return path

    return write


@pytest.fixture(scope="session")
def smoke(tmp_path_factory) -> Path:
    """The shipped smoke sweep, run once with 2 workers (its output is progress lines:
    pytest's stdout is no terminal)."""
    from sweeper.cli import main

    results = tmp_path_factory.mktemp("smoke") / "results"
    assert main(["run", "smoke", "--results", str(results), "--workers", "2"]) == 0
    return results / "smoke"


def run_env() -> dict[str, str]:
    """Environment for sweeper subprocesses: one thread per process."""
    return {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}

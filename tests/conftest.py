"""Shared test fixtures: repository paths and the bundled dataset."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "data" / "synthetic_arm"
VENV_BIN = Path(sys.executable).parent


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


@pytest.fixture(scope="session")
def ground_truth() -> dict:
    import json

    path = DATA / "ground_truth.json"
    if not path.is_file():
        pytest.skip(f"bundled dataset missing: {path} (run `make dataset`)")
    return json.loads(path.read_text())


def env_with_venv() -> dict:
    """Environment whose PATH finds this interpreter's console scripts (orthosis, snakemake)."""
    env = dict(os.environ)
    env["PATH"] = str(VENV_BIN) + os.pathsep + env.get("PATH", "")
    return env

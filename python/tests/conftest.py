"""Shared helpers: the recorded reference games (tests/fixtures/conformance) and an
observation dict in the recordings' plain JSON form."""

import gzip
import json
import pathlib

import numpy as np
import pytest

FIXTURES = pathlib.Path(__file__).resolve().parents[2] / "tests" / "fixtures" / "conformance"


def recorded_games(name):
    """The games of fixture file ``name`` (without .jsonl.gz), one dict each."""
    with gzip.open(FIXTURES / f"{name}.jsonl.gz", "rt") as f:
        return [json.loads(line) for line in f]


def plain(value):
    """``value`` with numpy arrays as lists, enums as their values, tuples as lists."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if hasattr(value, "value") and not isinstance(value, (int, float, bool, str)):
        return value.value
    return value


@pytest.fixture
def team_game():
    return recorded_games("team_simple")[0]

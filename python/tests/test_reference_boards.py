"""The reference's own boards through the Python API: ``env.reset_reference(seed)`` gives
the state that ``random.seed(seed); env.reset()`` gives in the reference, byte for byte in
``get_json_info()`` (the bytes recorded in tests/fixtures/reference_boards/json_info.jsonl
by tools/reference_boards.py)."""

import json
import pathlib

import pommer
from pommer import agents

RECORDED = (pathlib.Path(__file__).resolve().parents[2] / "tests" / "fixtures"
            / "reference_boards" / "json_info.jsonl")


def test_reset_reference_makes_the_references_state():
    lines = [json.loads(line) for line in RECORDED.read_text().splitlines()]
    assert len(lines) >= 20
    for line in lines:
        seats = 2 if line["env"] == "OneVsOne-v0" else 4
        env = pommer.make(line["env"], [agents.StaticAgent() for _ in range(seats)])
        obs = env.reset_reference(line["seed"])
        assert json.dumps(env.get_json_info()) == line["json"], (line["env"], line["seed"])
        assert len(obs) == seats


def test_negative_seeds_are_their_absolute_value_as_in_python():
    env = pommer.make("OneVsOne-v0", [agents.StaticAgent() for _ in range(2)])
    env.reset_reference(-7)
    negative = env.get_json_info()
    env.reset_reference(7)
    assert env.get_json_info() == negative

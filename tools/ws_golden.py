#!/usr/bin/env python3
"""The observation frames the reference's WebSocket server writes for the states of
tests/fixtures/reference_json.jsonl, and the length and FNV-1a hash of them joined by
newlines that tests/tests/suite/ws_protocol.rs pins. Python standard library only:

    python3 tools/ws_golden.py        # frames 62, dead 5, bytes 138679, fnv1a 0x64416f6df6d4910c

What the reference's `pommerman/network/server/match.py` does each step, applied to the
reference's own observations (each fixture line holds every seat's observation as its
`PommermanJSONEncoder` wrote it, items as ids):
- a seat whose agent id (10 + seat) is not in the first seat's `alive` gets `{"d": True}`;
- any other seat gets `{"o": obs, "i": turn_id, "d": False}`, where `resolve_classes` has
  turned the observation's enums (`teammate`, `enemies`) into their names;
- `rapidjson.dumps` writes it compactly, floats as Python writes them (`0.0`), keys in the
  observation's order, which `json.dumps` with `(",", ":")` separators reproduces.
The turn id is fixed to `ab12c` (the reference draws it from a UUID). The frames are
gzipped on the wire; the pinned bytes are the JSON before compression.
"""
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fnv1a import fnv1a  # noqa: E402

FIXTURE = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "reference_json.jsonl"
TURN_ID = "ab12c"
# pommerman.constants.Item, by value.
ITEM_NAMES = ["Passage", "Rigid", "Wood", "Bomb", "Flames", "Fog", "ExtraBomb", "IncrRange",
              "Kick", "AgentDummy", "Agent0", "Agent1", "Agent2", "Agent3"]


def compact(value):
    return json.dumps(value, separators=(",", ":"))


def frames(lines):
    for line in lines:
        seats = [json.loads(o) for o in json.loads(line)["obs_json"]]
        for seat, obs in enumerate(seats):
            if 10 + seat not in seats[0]["alive"]:
                yield compact({"d": True})
                continue
            obs["teammate"] = ITEM_NAMES[obs["teammate"]]
            obs["enemies"] = [ITEM_NAMES[e] for e in obs["enemies"]]
            yield compact({"o": obs, "i": TURN_ID, "d": False})


def main():
    out = list(frames(FIXTURE.read_text().splitlines()))
    joined = "\n".join(out).encode()
    dead = sum(f == compact({"d": True}) for f in out)
    print("frames %d, dead %d, bytes %d, fnv1a 0x%016x" % (len(out), dead, len(joined), fnv1a(joined)))


if __name__ == "__main__":
    main()

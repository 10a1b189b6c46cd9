"""Plays a local agent against three hosted SmartSimple agents.

    python clients/python/examples/play_vs_smart_simple.py 127.0.0.1:5050 [matches]
"""
import random
import sys

from pommer_client import play


class CautiousRandom:
    """Moves at random, never lays bombs."""

    def act(self, obs, action_space):
        return random.choice([0, 1, 2, 3, 4])


if __name__ == "__main__":
    address = sys.argv[1] if len(sys.argv) > 1 else "127.0.0.1:5050"
    matches = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    for r in play(address, CautiousRandom(), matches=matches, room="vs:smart_simple"):
        print("match %s: seat %d, reward %d after %d steps" % (r.match_id, r.seat, r.reward, r.steps))

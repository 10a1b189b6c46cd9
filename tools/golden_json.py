#!/usr/bin/env python3
"""Write golden JSON produced by the reference Pommerman package, for byte-exact tests.

Run with the reference importable (see ../shared/tools/setup_ref.sh):
    python tools/golden_json.py tests/fixtures/conformance/team_kickers.jsonl.gz ... > tests/fixtures/reference_json.jsonl

For a few steps of each game given, the reference env is put in the recorded state and
stepped with the recorded actions; each output line holds the env id, the step, the
`get_json_info()` dict (values are JSON strings, as the reference makes them) and each
seat's observation serialized with `PommermanJSONEncoder`, the bytes an HttpAgent sends.
"""
import gzip, json, sys

import pommerman
from pommerman import agents, utility

STEPS = (0, 1, 12, 25, 40)


def main(paths):
    for path in paths:
        with gzip.open(path, 'rt') as f:
            game = json.loads(f.readline())
        n = 2 if game['game_type'] == 4 else 4
        env = pommerman.make(game['env'], [agents.RandomAgent() for _ in range(n)])
        env._init_game_state = {k: json.dumps(v) for k, v in game['initial_state'].items()}
        obs = env.reset()
        for i, step in enumerate(game['steps']):
            if i in STEPS:
                print(json.dumps({
                    'env': game['env'], 'game': game['id'], 'step': i,
                    'state_info': env.get_json_info(),
                    'obs_json': [json.dumps(o, cls=utility.PommermanJSONEncoder) for o in obs],
                }))
            if i >= max(STEPS):
                break
            obs, _, done, _ = env.step(step['actions'])
            if done:
                break


if __name__ == '__main__':
    main(sys.argv[1:])

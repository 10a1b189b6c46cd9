#!/usr/bin/env python3
"""Plays our games again in the reference: the other direction of state compatibility.

Reads replays written by `pommer battle --replays DIR` (initial state in get_json_info form
plus every step's actions), loads each initial state into the reference env, steps it with
the recorded actions and writes what the reference did, in the conformance trace format
(tests/fixtures/conformance/README.md), so that `pommer conform` compares our engine with it.

    python tools/reference_replays_ours.py DIR... > tests/fixtures/ours_in_reference.jsonl
"""
import glob, json, os, sys

import numpy as np
import pommerman
from pommerman import agents, constants


def plain(x):
    if isinstance(x, np.ndarray):
        x = x.tolist()
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, dict):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, (constants.Item, constants.Action, constants.GameType, constants.Result)):
        return x.value
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (float, np.floating)):
        f = float(x)
        return int(f) if f.is_integer() else f
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    return x


def state_of(env):
    info = env.get_json_info()
    return plain({k: json.loads(v) for k, v in info.items() if k != 'intended_actions'})


def main(dirs):
    for path in sorted(p for d in dirs for p in glob.glob(os.path.join(d, '*.json'))):
        with open(path) as f:
            replay = json.load(f)
        n = len(replay['agents'])
        env = pommerman.make(replay['mode'], [agents.BaseAgent() for _ in range(n)])
        env._init_game_state = replay['initial_state']
        obs = env.reset()
        rec = {
            'id': 'ours-' + os.path.basename(os.path.dirname(path)) + '-' + os.path.basename(path)[:-5],
            'scenario': 'ours_in_reference', 'env': replay['mode'],
            'game_type': env._game_type.value, 'board_size': env._board_size,
            'agent_view_size': env._agent_view_size,
            'partially_observable': bool(env._is_partially_observable),
            'max_steps': env._max_steps, 'agents': replay['agents'],
            'initial_state': state_of(env), 'initial_obs': [plain(o) for o in obs], 'steps': [],
        }
        for actions in replay['actions']:
            obs, rewards, done, info = env.step(actions)
            rec['steps'].append({'actions': actions, 'rng_seeds': [None] * n, 'state': state_of(env),
                                 'rewards': plain(rewards), 'done': bool(done), 'info': plain(info),
                                 'obs': [plain(o) for o in obs]})
            if done:
                break
        print(json.dumps(rec, separators=(',', ':')))


if __name__ == '__main__':
    main(sys.argv[1:])

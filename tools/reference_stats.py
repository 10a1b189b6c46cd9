#!/usr/bin/env python3
"""Win/tie rates and mean length of 4 reference SimpleAgents, to compare with `pommer battle`.

Run with the reference importable (see ../shared/tools/setup_ref.sh):
    python tools/reference_stats.py --env PommeFFACompetition-v0 --games 400 --seed 1
Prints one JSON object: games, wins per team (Team) or seat, ties, mean steps.
"""
import argparse, json, random

import numpy as np
import pommerman
from pommerman import agents


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--env', default='PommeTeamCompetition-v0')
    ap.add_argument('--games', type=int, default=100)
    ap.add_argument('--seed', type=int, default=1)
    args = ap.parse_args()
    random.seed(args.seed)
    np.random.seed(args.seed)
    team = 'Team' in args.env
    wins = [0, 0] if team else [0, 0, 0, 0]
    ties, steps = 0, 0
    for _ in range(args.games):
        env = pommerman.make(args.env, [agents.SimpleAgent() for _ in range(4)])
        env.reset()
        done = False
        while not done:
            _, _, done, info = env.step(env.act(env.get_observations()))
        steps += env._step_count
        if info['result'].name == 'Tie':
            ties += 1
        else:
            wins[info['winners'][0] % 2 if team else info['winners'][0]] += 1
        env.close()
    print(json.dumps({'env': args.env, 'games': args.games, 'wins': wins, 'ties': ties,
                      'mean_steps': steps / args.games}))


if __name__ == '__main__':
    main()

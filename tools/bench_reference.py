#!/usr/bin/env python3
"""Speed of the reference Python Pommerman (MultiAgentLearning/playground) on this machine.

Baseline figures for comparing our own Python package against. Everything runs in this one
process, pinned to one CPU core (os.sched_setaffinity), with BLAS threads limited to one and
a fixed seed (random.seed, np.random.seed, gym's space sampler, env.seed).

What it measures, timing each call with time.perf_counter:

  PommeTeamCompetition-v0, 4 SimpleAgents, over --games whole games:
    env.step(actions)       the actions come from env.act(obs), called outside the timed part.
                            The reference's step also builds the next observations, so this
                            figure includes one get_observations.
    env.get_observations()  timed on its own, called once more after every step (it only reads
                            the state, so the extra call does not change the game).
    env.act(obs)            the four SimpleAgents choosing their actions.
  Full game loop, `actions = env.act(obs); obs, r, done, info = env.step(actions)` over
  --games whole games, each timed from env.reset() to done (pommerman.make and the agents'
  construction are outside the timing), for 4 SimpleAgents, 4 RandomAgents and 4
  StaticAgents (a BaseAgent that always answers 0, Stop; the reference has none of its own).
  Reported as µs per step, steps/s and games/s.
  PommeFFACompetition-v0, 4 SimpleAgents: env.step and env.get_observations as above. (The
  team competition env is partially observable, the FFA one is not, so their observations
  cost differently.)

Run with the reference importable (lay it out with ../shared/tools/setup_ref.sh, which prints
the activation line):
    . $HOME/.cache/pommerman-ref/venv/bin/activate; export PYTHONPATH=$HOME/.cache/pommerman-ref
    python tools/bench_reference.py --games 20 --json /tmp/bench_reference.json
Flags: --games N (games per measurement, default 20), --seed S (default 1), --cpu C (the core
to pin to, default the last one allowed), --json PATH (also write the figures there).
Prints a table: what, mean µs per call, median µs per call, calls measured.
"""
import os

# Before numpy is imported: keep any BLAS pool to the one core we pin to.
for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

import argparse
import json
import platform
import random
import statistics
import sys
import time
import warnings

import numpy as np

warnings.filterwarnings('ignore', category=SyntaxWarning)  # the reference's `is 0` in network/

import gym  # noqa: E402
import pommerman  # noqa: E402
from pommerman import agents  # noqa: E402

TEAM = 'PommeTeamCompetition-v0'
FFA = 'PommeFFACompetition-v0'


class StaticAgent(agents.BaseAgent):
    """Always stops (action 0)."""

    def act(self, obs, action_space):
        return 0


AGENT_KINDS = {'simple': agents.SimpleAgent, 'random': agents.RandomAgent, 'static': StaticAgent}


def seed_all(seed):
    random.seed(seed)
    np.random.seed(seed)
    gym.spaces.prng.seed(seed)


def make_env(env_id, kind, seed):
    env = pommerman.make(env_id, [AGENT_KINDS[kind]() for _ in range(4)])
    env.seed(seed)
    return env


def per_call_parts(env_id, games, seed):
    """Times env.step, env.get_observations and env.act separately, over whole games."""
    seed_all(seed)
    step_t, obs_t, act_t = [], [], []
    pc = time.perf_counter
    for g in range(games):
        env = make_env(env_id, 'simple', seed + g)
        obs = env.reset()
        done = False
        while not done:
            t0 = pc()
            actions = env.act(obs)
            t1 = pc()
            obs, _, done, _ = env.step(actions)
            t2 = pc()
            env.get_observations()
            t3 = pc()
            act_t.append(t1 - t0)
            step_t.append(t2 - t1)
            obs_t.append(t3 - t2)
        env.close()
    return step_t, obs_t, act_t


def full_loop(env_id, kind, games, seed):
    """Times whole games of `actions = env.act(obs); obs, r, done, info = env.step(actions)`."""
    seed_all(seed)
    game_t, steps = [], []
    pc = time.perf_counter
    for g in range(games):
        env = make_env(env_id, kind, seed + g)
        t0 = pc()
        obs = env.reset()
        done = False
        n = 0
        while not done:
            actions = env.act(obs)
            obs, r, done, info = env.step(actions)
            n += 1
        t1 = pc()
        env.close()
        game_t.append(t1 - t0)
        steps.append(n)
    return game_t, steps


def summary(what, times):
    us = [t * 1e6 for t in times]
    return {'what': what, 'us_per_call': statistics.fmean(us), 'median_us': statistics.median(us),
            'calls': len(us)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--games', type=int, default=20)
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--cpu', type=int, default=None)
    ap.add_argument('--json', metavar='PATH')
    args = ap.parse_args()

    allowed = sorted(os.sched_getaffinity(0))
    cpu = allowed[-1] if args.cpu is None else args.cpu
    os.sched_setaffinity(0, {cpu})

    rows, loops = [], []
    started = time.perf_counter()

    step_t, obs_t, act_t = per_call_parts(TEAM, args.games, args.seed)
    rows.append(summary(f'{TEAM} env.step (4 SimpleAgents)', step_t))
    rows.append(summary(f'{TEAM} env.get_observations', obs_t))
    rows.append(summary(f'{TEAM} env.act (4 SimpleAgents)', act_t))

    for kind in ('simple', 'random', 'static'):
        game_t, steps = full_loop(TEAM, kind, args.games, args.seed)
        total_t, total_steps = sum(game_t), sum(steps)
        row = {'what': f'{TEAM} full loop act+step (4 {kind})',
               'us_per_call': total_t / total_steps * 1e6,
               'median_us': None, 'calls': total_steps,
               'steps_per_s': total_steps / total_t, 'games_per_s': len(game_t) / total_t,
               'games': len(game_t), 'mean_steps_per_game': total_steps / len(game_t)}
        rows.append(row)
        loops.append(row)

    step_t, obs_t, _ = per_call_parts(FFA, args.games, args.seed)
    rows.append(summary(f'{FFA} env.step (4 SimpleAgents)', step_t))
    rows.append(summary(f'{FFA} env.get_observations', obs_t))

    elapsed = time.perf_counter() - started
    w = max(len(r['what']) for r in rows)
    print(f"{'what':<{w}}  {'us/call':>9}  {'median':>9}  {'calls':>7}")
    for r in rows:
        med = '' if r['median_us'] is None else f"{r['median_us']:9.1f}"
        print(f"{r['what']:<{w}}  {r['us_per_call']:9.1f}  {med:>9}  {r['calls']:>7}")
    print()
    print(f"{'full loop':<{w}}  {'steps/s':>9}  {'games/s':>9}  {'games':>7}  steps/game")
    for r in loops:
        print(f"{r['what']:<{w}}  {r['steps_per_s']:9.1f}  {r['games_per_s']:9.3f}  "
              f"{r['games']:>7}  {r['mean_steps_per_game']:.1f}")
    env_info = {'python': sys.version.split()[0], 'numpy': np.__version__, 'gym': gym.__version__,
                'machine': platform.machine(), 'processor': platform.processor(), 'cpu': cpu,
                'games': args.games, 'seed': args.seed, 'elapsed_s': elapsed}
    print(f"\npython {env_info['python']}, numpy {env_info['numpy']}, gym {env_info['gym']}, "
          f"pinned to cpu {cpu}, {elapsed:.1f} s in all")
    if args.json:
        with open(args.json, 'w') as f:
            json.dump({'env': env_info, 'rows': rows}, f, indent=2)


if __name__ == '__main__':
    main()

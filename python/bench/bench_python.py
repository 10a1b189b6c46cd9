#!/usr/bin/env python3
"""Speed of the Python package ``pommer`` on this machine, beside the reference's figures.

Every figure is timed with time.perf_counter, from fixed seeds, after a warm-up. The
single-game parts run pinned to one CPU core (os.sched_setaffinity, as
tools/bench_reference.py pins the reference); the VecEnv part uses every core allowed.

  a. PommeTeamCompetition-v0, 4 SimpleAgents, over --games whole games:
       env.step(actions)       with its four observation dicts (and info); the actions come
                               from env.act(obs), timed on its own;
       env.get_observations()  timed on its own after every step;
       env.act(obs)            the four SimpleAgents (they act inside Rust).
     A profile of env.step and env.reset over a quarter of those games: env._game.step
     (the rules, no dicts), env._game.observations() (the four dicts), one dict,
     env._game.info(), env.act against one call per seat, env._game.reset().
  b. The full loop `actions = env.act(obs); obs, r, done, info = env.step(actions)`, each
     game timed from env.reset() to done (pommer.make and the agents outside the timing),
     for 4 SimpleAgents, 4 RandomAgents and 4 StaticAgents: µs per step, steps/s, games/s.
     (RandomAgents play 10 x --games games: theirs last ~15 steps, so that the loop runs
     long enough to time.)
  c. PommeFFACompetition-v0, 4 SimpleAgents: env.step and env.get_observations.
  d. pommer.VecEnv(num_envs, "team", opponents=OPP, features="egocentric", reward=R,
     threads=T) stepping precomputed random actions (seats 0 and 2 learn) after a reset and
     a warm-up, the fastest of --repeat windows of --steps steps: learner-steps/s
     (num_envs x 2 learners x steps / s) and agent-steps/s (num_envs x 4 seats x steps /
     s), for OPP static, random, simple, smart_simple, num_envs 64 and 256, threads 1 and
     2, reward "env" (and "shaped" for simple at 256).

Run with the package's venv:
    target/py-venv/bin/python python/bench/bench_python.py \\
        --reference /tmp/ref.json --json /tmp/ours.json
Flags: --games N (games per single-game measurement, default 200), --steps N (VecEnv steps
per timed window, default 500), --repeat R (VecEnv timed windows per row, the fastest
kept, default 3), --seed S (default 1), --cpu C (the core for the single-game parts,
default the last one allowed), --json PATH (write the figures), --reference PATH (the JSON
of `tools/bench_reference.py --json`: prints the speed-up of each comparable row),
--skip-vec (leave out part d).
"""

import argparse
import json
import os
import platform
import statistics
import sys
import time

import numpy as np

import pommer
from pommer import agents

TEAM = "PommeTeamCompetition-v0"
FFA = "PommeFFACompetition-v0"
AGENT_KINDS = {"simple": agents.SimpleAgent, "random": agents.RandomAgent,
               "static": agents.StaticAgent}
pc = time.perf_counter


def make_env(env_id, kind, seed):
    env = pommer.make(env_id, [AGENT_KINDS[kind](seed * 4 + i) for i in range(4)])
    env.seed(seed)
    return env


def summary(what, times):
    us = [t * 1e6 for t in times]
    return {"what": what, "us_per_call": statistics.fmean(us),
            "median_us": statistics.median(us), "calls": len(us)}


def per_call_parts(env_id, games, seed):
    """env.step, env.get_observations and env.act timed separately, over whole games."""
    step_t, obs_t, act_t = [], [], []
    for g in range(-1, games):  # game -1 is the warm-up
        env = make_env(env_id, "simple", seed + g)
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
            if g >= 0:
                act_t.append(t1 - t0)
                step_t.append(t2 - t1)
                obs_t.append(t3 - t2)
        env.close()
    return step_t, obs_t, act_t


def profile_step(env_id, games, seed):
    """Where env.step's time goes: the parts Pomme.step calls, each timed alone, over
    whole SimpleAgent games. Pass 1 plays as env.act and env.step do and times, after each
    step, the dict builders once more (they only read the state). Pass 2 plays the same
    games through the raw calls: each seat's action by its own call, then the rules'
    step without any dict."""
    names = ["env.step (all of it)", "_game.step (rules + observe, no dicts)",
             "_game.observations() (4 dicts)", "_game.observation(0) (1 dict)",
             "_game.info()", "env.act (4 SimpleAgents, one call into Rust)",
             "_game.act(seat, agent) x4 (a call per seat)",
             "env.reset() (new board + 4 dicts)", "_game.reset() (new board, no dicts)"]
    parts = {k: [] for k in names}
    for g in range(-1, games):  # game -1 is the warm-up
        env = make_env(env_id, "simple", seed + g)
        game = env._game
        t0 = pc()
        obs = env.reset()
        if g >= 0:
            parts[names[7]].append(pc() - t0)
        done = False
        while not done:
            t0 = pc()
            actions = env.act(obs)
            t1 = pc()
            obs, _, done, _ = env.step(actions)
            t2 = pc()
            game.observations()
            t3 = pc()
            game.observation(0)
            t4 = pc()
            game.info()
            t5 = pc()
            if g >= 0:
                for k, t in zip([5, 0, 2, 3, 4], [t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4]):
                    parts[names[k]].append(t)
        env.close()
    for g in range(-1, games):
        env = make_env(env_id, "simple", seed + g)
        natives = [a._native for a in env._agents]
        game = env._game
        t0 = pc()
        game.reset()
        if g >= 0:
            parts[names[8]].append(pc() - t0)
        done = False
        while not done:
            t0 = pc()
            actions = [game.act(s, natives[s]) if game.alive(s) else 0 for s in range(4)]
            t1 = pc()
            _, done = game.step(actions)
            t2 = pc()
            if g >= 0:
                parts[names[6]].append(t1 - t0)
                parts[names[1]].append(t2 - t1)
        env.close()
    return [summary(f"{env_id} profile: {k}", v) for k, v in parts.items()]


def full_loop(env_id, kind, games, seed):
    """Whole games of `actions = env.act(obs); obs, r, done, info = env.step(actions)`."""
    game_t, steps = [], []
    for g in range(-1, games):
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
        if g >= 0:
            game_t.append(t1 - t0)
            steps.append(n)
    total_t, total_steps = sum(game_t), sum(steps)
    return {"what": f"{env_id} full loop act+step (4 {kind})",
            "us_per_call": total_t / total_steps * 1e6, "median_us": None,
            "calls": total_steps, "steps_per_s": total_steps / total_t,
            "games_per_s": len(game_t) / total_t, "games": len(game_t),
            "mean_steps_per_game": total_steps / len(game_t)}


def vec_row(num_envs, opponents, reward, threads, steps, seed, repeat=1):
    env = pommer.VecEnv(num_envs, "team", opponents=opponents, features="egocentric",
                        reward=reward, threads=threads, seed=seed)
    learners = len(env.learners)
    rng = np.random.default_rng(seed)
    warm = max(steps // 10, 5)
    actions = rng.integers(0, 6, size=(warm + steps, num_envs, learners), dtype=np.int64)
    env.reset(seed)
    for i in range(warm):
        env.step(actions[i])
    # The fastest of `repeat` windows of `steps` steps (the machine is shared), each
    # window replaying the same actions on the games as they stand.
    dt, ended = float("inf"), 0
    for _ in range(repeat):
        n_ended = 0
        c0, t0 = time.process_time(), pc()
        for i in range(warm, warm + steps):
            _, _, terms, truncs = env.step(actions[i])
            n_ended += int((terms[:, 0] | truncs[:, 0]).sum())
        t = pc() - t0
        if t < dt:
            dt, ended, cpu = t, n_ended, (time.process_time() - c0) / t
    return {"what": f"VecEnv team {opponents} envs={num_envs} reward={reward} "
                    f"threads={env.threads}",
            "opponents": opponents, "num_envs": num_envs, "reward": reward,
            "threads": env.threads, "steps": steps, "repeat": repeat, "us_per_step": dt / steps * 1e6,
            "learner_steps_per_s": num_envs * learners * steps / dt,
            "agent_steps_per_s": num_envs * 4 * steps / dt, "games_ended": ended,
            "cpu_share": cpu}


def print_rows(rows, loops):
    w = max(len(r["what"]) for r in rows)
    print(f"{'what':<{w}}  {'us/call':>9}  {'median':>9}  {'calls':>7}")
    for r in rows:
        med = "" if r["median_us"] is None else f"{r['median_us']:9.2f}"
        print(f"{r['what']:<{w}}  {r['us_per_call']:9.2f}  {med:>9}  {r['calls']:>7}")
    print()
    print(f"{'full loop':<{w}}  {'steps/s':>9}  {'games/s':>9}  {'games':>7}  steps/game")
    for r in loops:
        print(f"{r['what']:<{w}}  {r['steps_per_s']:9.0f}  {r['games_per_s']:9.2f}  "
              f"{r['games']:>7}  {r['mean_steps_per_game']:.1f}")


def print_vec(vec):
    if not vec:
        return
    w = max(len(r["what"]) for r in vec)
    print()
    print(f"{'VecEnv (egocentric features)':<{w}}  {'us/step':>9}  {'learner-steps/s':>15}  "
          f"{'agent-steps/s':>13}  {'cpu/wall':>8}  games ended")
    for r in vec:
        print(f"{r['what']:<{w}}  {r['us_per_step']:9.1f}  {r['learner_steps_per_s']:15,.0f}  "
              f"{r['agent_steps_per_s']:13,.0f}  {r['cpu_share']:8.2f}  {r['games_ended']}")


def print_reference(rows, path):
    with open(path) as f:
        ref = json.load(f)
    theirs = {r["what"]: r for r in ref["rows"]}
    print()
    print(f"against the reference ({path}: python {ref['env'].get('python')}, "
          f"{ref['env'].get('games')} games, pinned to cpu {ref['env'].get('cpu')})")
    w = max(len(r["what"]) for r in rows)
    print(f"{'what':<{w}}  {'ref us':>9}  {'ours us':>9}  {'speed-up':>9}  {'games/s':>16}")
    out = []
    for r in rows:
        t = theirs.get(r["what"])
        if t is None:
            continue
        ratio = t["us_per_call"] / r["us_per_call"]
        extra = ""
        entry = {"what": r["what"], "reference_us": t["us_per_call"],
                 "ours_us": r["us_per_call"], "speedup": ratio}
        if "games_per_s" in r and "games_per_s" in t:
            g = r["games_per_s"] / t["games_per_s"]
            extra = f"{g:9.1f}x"
            entry["games_speedup"] = g
            entry["reference_steps_per_game"] = t["mean_steps_per_game"]
            entry["ours_steps_per_game"] = r["mean_steps_per_game"]
        print(f"{r['what']:<{w}}  {t['us_per_call']:9.1f}  {r['us_per_call']:9.2f}  "
              f"{ratio:8.1f}x  {extra:>16}")
        out.append(entry)
    print("(games/s depends on game length too: the boards and so the games differ from"
          " the reference's)")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--games", type=int, default=200)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--cpu", type=int, default=None)
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--reference", metavar="PATH")
    ap.add_argument("--skip-vec", action="store_true")
    args = ap.parse_args()

    allowed = sorted(os.sched_getaffinity(0))
    cpu = allowed[-1] if args.cpu is None else args.cpu
    started = pc()
    load_before = os.getloadavg()

    os.sched_setaffinity(0, {cpu})
    # This process's CPU time over its wall time: below 1 where other work took the core.
    cpu0, wall0 = time.process_time(), pc()
    rows, loops = [], []
    step_t, obs_t, act_t = per_call_parts(TEAM, args.games, args.seed)
    rows.append(summary(f"{TEAM} env.step (4 SimpleAgents)", step_t))
    rows.append(summary(f"{TEAM} env.get_observations", obs_t))
    rows.append(summary(f"{TEAM} env.act (4 SimpleAgents)", act_t))
    for kind in ("simple", "random", "static"):
        row = full_loop(TEAM, kind, args.games * (10 if kind == "random" else 1), args.seed)
        rows.append(row)
        loops.append(row)
    step_t, obs_t, _ = per_call_parts(FFA, args.games, args.seed)
    rows.append(summary(f"{FFA} env.step (4 SimpleAgents)", step_t))
    rows.append(summary(f"{FFA} env.get_observations", obs_t))
    profile = profile_step(TEAM, max(args.games // 4, 5), args.seed)
    single_cpu_share = (time.process_time() - cpu0) / (pc() - wall0)
    os.sched_setaffinity(0, set(allowed))
    cpu0, wall0 = time.process_time(), pc()

    vec = []
    if not args.skip_vec:
        for threads in (1, 2):
            for opp in ("static", "random", "simple", "smart_simple"):
                for n in (64, 256):
                    vec.append(vec_row(n, opp, "env", threads, args.steps, args.seed, args.repeat))
            vec.append(vec_row(256, "simple", "shaped", threads, args.steps, args.seed,
                                  args.repeat))

    vec_cpu_share = (time.process_time() - cpu0) / (pc() - wall0)
    elapsed = pc() - started
    print_rows(rows, loops)
    print()
    w = max(len(r["what"]) for r in profile)
    print(f"{'profile of env.step (same games)':<{w}}  {'us/call':>9}  {'median':>9}  {'calls':>7}")
    for r in profile:
        print(f"{r['what']:<{w}}  {r['us_per_call']:9.2f}  {r['median_us']:9.2f}  {r['calls']:>7}")
    print_vec(vec)
    compared = print_reference(rows, args.reference) if args.reference else None
    env_info = {"python": sys.version.split()[0], "numpy": np.__version__,
                "machine": platform.machine(), "cpu": cpu, "cpus_allowed": len(allowed),
                "games": args.games, "steps": args.steps, "seed": args.seed,
                "elapsed_s": elapsed, "loadavg_before": load_before,
                "loadavg_after": os.getloadavg(), "single_game_cpu_share": single_cpu_share,
                "vec_cpu_share": vec_cpu_share}
    print(f"\npython {env_info['python']}, numpy {env_info['numpy']}, single-game parts pinned "
          f"to cpu {cpu}, {len(allowed)} cpus for VecEnv, {elapsed:.1f} s in all; load average "
          f"before {load_before[0]:.2f}, after {env_info['loadavg_after'][0]:.2f}")
    print(f"CPU time / wall time: single-game parts {single_cpu_share:.2f} (1 = the core was "
          f"ours), VecEnv {vec_cpu_share:.2f} (up to 2 with threads=2)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"env": env_info, "rows": rows, "profile": profile, "vec": vec,
                       "reference": compared}, f, indent=2)


if __name__ == "__main__":
    main()

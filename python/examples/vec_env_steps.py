"""Steps a ``pommer.VecEnv`` with random actions, as a training loop would (no
learning): prints steps per second and how the games ended.

    python python/examples/vec_env_steps.py --steps 5000 --envs 64
"""

import argparse
import time

import numpy as np

import pommer

STATS = {}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=5000, help="vectorised steps")
    p.add_argument("--envs", type=int, default=64)
    p.add_argument("--opponents", default="simple")
    p.add_argument("--features", default="egocentric")
    args = p.parse_args()
    env = pommer.VecEnv(args.envs, "team", opponents=args.opponents,
                        features=args.features, reward="shaped", seed=0)
    rng = np.random.default_rng(0)
    obs = env.reset()
    results = np.zeros(4, dtype=np.int64)
    start = time.perf_counter()
    for _ in range(args.steps):
        actions = rng.integers(0, 6, (env.num_envs, len(env.learners)))
        obs, rewards, terminations, truncations = env.step(actions)
        results += np.bincount(env.result, minlength=4)
    seconds = time.perf_counter() - start
    STATS.update(steps=args.steps, games_ended=int(results[:3].sum()),
                 wins=int(results[0]), losses=int(results[1]), ties=int(results[2]))
    rate = args.steps * env.num_envs * len(env.learners) / seconds
    print(f"{args.steps} steps of {env.num_envs} games: {rate:,.0f} learner-steps/s; "
          f"games ended {STATS['games_ended']} (won {STATS['wins']}, lost "
          f"{STATS['losses']}, tied {STATS['ties']})")


if __name__ == "__main__":
    main()

"""Gymnasium: ``SingleAgentEnv`` passes Gymnasium's ``check_env``; an episode is the
learner's game, ended with the game's outcome."""

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from pommer.gym import SingleAgentEnv


@pytest.mark.parametrize("kwargs", [
    dict(mode="team", opponents="smart_simple", teammate="simple", features="egocentric"),
    dict(mode="ffa", opponents="random", features="board", reward="shaped"),
    dict(mode="1v1", opponents="static", features="egocentric_memory"),
])
def test_passes_gymnasiums_check_env(kwargs):
    check_env(SingleAgentEnv(**kwargs), skip_render_check=True)


def test_an_episode_ends_with_the_games_outcome():
    env = SingleAgentEnv(mode="ffa", opponents="static", features="egocentric", seed=5)
    obs, _ = env.reset(seed=5)
    assert env.observation_space.contains(obs)
    total, steps = 0.0, 0
    while True:
        # Bomb, then stand still: the learner kills itself in its own flames.
        obs, reward, terminated, truncated, info = env.step(5 if steps == 0 else 0)
        total += reward
        steps += 1
        assert env.observation_space.contains(obs)
        if terminated or truncated:
            break
    # Dead, the rest of the game played out in that step: static opponents never die,
    # so the game ran to the step limit (a tie), paid -1.
    assert steps < 20 and total == -1.0
    assert truncated and not terminated and info["result"] == 2
    again, _ = env.reset(seed=5)
    assert np.array_equal(again, env.reset(seed=5)[0])

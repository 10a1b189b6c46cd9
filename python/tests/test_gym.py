"""Gymnasium: ``SingleAgentEnv`` passes Gymnasium's ``check_env``; an episode is the
learner's game, ended with the game's outcome; in the radio game words reach the
teammate both ways."""

import numpy as np
import pytest
from gymnasium import spaces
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


# -- the radio game -------------------------------------------------------------------------

def test_radio_passes_gymnasiums_check_env_with_the_reference_action_space():
    env = SingleAgentEnv(mode="radio", opponents="simple", teammate="talker")
    assert env.action_space == spaces.Tuple((spaces.Discrete(6), spaces.Discrete(8),
                                             spaces.Discrete(8)))
    assert env.observation_space.shape == (1659,)   # egocentric_memory_message
    check_env(env, skip_render_check=True)


def test_radio_words_of_the_learner_reach_its_engine_teammate():
    env = SingleAgentEnv(mode="radio", opponents="static", teammate="static", seat=1)
    env.reset(seed=3)
    env.step((0, 4, 7))
    assert env._vec.observation(0, 3)["message"] == (4, 7)   # seat 3, the teammate
    assert env._vec.observation(0, 0)["message"] == (0, 0)   # the enemies hear nothing
    env.step(np.array([0, 0, 2]))
    assert env._vec.observation(0, 3)["message"] == (0, 2)
    env.step(0)                                                # an action id: silence
    assert env._vec.observation(0, 3)["message"] == (0, 0)


def test_radio_words_of_a_talking_teammate_reach_the_learner():
    env = SingleAgentEnv(mode="radio", opponents="static", teammate="talker", seed=2)
    obs, _ = env.reset(seed=2)
    assert not obs[-16:].any()
    heard = set()
    for _ in range(10):
        obs, reward, terminated, truncated, _ = env.step((0, 0, 0))
        if terminated or truncated:
            break
        words = env._vec.observation(0, 0)["message"]
        expected = np.zeros(16, np.float32)
        if words != (0, 0):
            expected[words[0]] = expected[8 + words[1]] = 1
        assert np.array_equal(obs[-16:], expected)
        assert words == tuple(env._vec.messages[0, 0])
        heard.add(words)
    assert len(heard) > 3


def test_radio_actions_are_checked():
    env = SingleAgentEnv(mode="radio", opponents="static", teammate="static")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action\[2\]: word 8 is outside 0\.\.=7"):
        env.step((0, 0, 8))
    with pytest.raises(ValueError, match=r"action: a radio action is \(action, word, word\), "
                                         r"4 values given"):
        env.step((0, 0, 1, 1))
    with pytest.raises(ValueError, match=r"action\[0\]: 6 is not an action id"):
        env.step((6, 0, 0))

"""PettingZoo: the package's ParallelEnv passes PettingZoo's own API and seed tests, in
every mode and with dict or feature observations; dead agents leave ``agents``; in the
radio game words reach the teammate, from the caller's agents and from hosted ones."""

import json

import numpy as np
import pytest
from gymnasium.spaces import Discrete, Tuple
from pettingzoo.test import parallel_api_test, parallel_seed_test

from pommer import constants
from pommer.pettingzoo import parallel_env

CASES = [("team", None), ("ffa", None), ("1v1", None), ("team", "egocentric"),
         ("ffa", "egocentric_memory"), ("1v1", "board")]


@pytest.mark.parametrize("mode,features", CASES)
def test_passes_pettingzoos_api_test(mode, features):
    parallel_api_test(parallel_env(mode=mode, features=features), num_cycles=1000)


@pytest.mark.parametrize("mode,features", CASES[:4])
def test_passes_pettingzoos_seed_test(mode, features):
    parallel_seed_test(lambda: parallel_env(mode=mode, features=features), num_cycles=200)


def test_dead_agents_leave_and_observations_fit_their_spaces():
    env = parallel_env(mode="ffa")
    obs, _ = env.reset(seed=3)
    space = env.observation_space("agent_0")
    assert space is env.observation_space("agent_0")
    assert all(env.observation_space(a).contains(o) for a, o in obs.items())
    left, steps = [], 0
    while env.agents:
        # Everyone lays bombs and walks: agents die before the step limit.
        actions = {a: (5 if steps % 4 == 0 else int(np.random.default_rng(steps).integers(1, 5)))
                   for a in env.agents}
        before = list(env.agents)
        obs, rewards, terms, truncs, infos = env.step(actions)
        steps += 1
        assert set(obs) == set(rewards) == set(terms) == set(before)
        for a in before:
            assert env.observation_space(a).contains(obs[a])
            if terms[a] or truncs[a]:
                assert a not in env.agents
                left.append(a)
            else:
                assert a in env.agents
    assert sorted(left) == env.possible_agents
    assert steps <= 800
    assert infos[left[-1]]["result"] in (constants.Result.Win.value, constants.Result.Tie.value)


def test_feature_observations_are_rows_of_the_layout():
    env = parallel_env(mode="team", features="egocentric")
    obs, _ = env.reset(seed=1)
    space = env.observation_space("agent_2")
    assert space.shape == (1631,) and space.dtype == np.float32
    for _ in range(50):
        obs, *_ = env.step({a: 0 for a in env.agents})
        assert all(space.contains(o) for o in obs.values())


# -- the radio game -------------------------------------------------------------------------

RADIO_SPACE = Tuple((Discrete(6), Discrete(8), Discrete(8)))


@pytest.mark.parametrize("features,hosted", [(None, None), ("egocentric_memory_message", None),
                                             (None, {1: "talker", 3: "simple"})])
def test_radio_passes_pettingzoos_api_and_seed_tests(features, hosted):
    make = lambda: parallel_env(mode="radio", features=features, hosted=hosted)  # noqa: E731
    parallel_api_test(make(), num_cycles=1000)
    parallel_seed_test(make, num_cycles=200)


def test_radio_words_of_an_agent_reach_its_teammates_next_observation():
    env = parallel_env(mode="radio")
    assert env.env_id == "PommeRadioCompetition-v2"
    assert all(env.action_space(a) == RADIO_SPACE for a in env.possible_agents)
    obs, _ = env.reset(seed=2)
    assert all(o["message"] == (0, 0) for o in obs.values())
    assert all(env.observation_space(a).contains(o) for a, o in obs.items())
    obs, *_ = env.step({"agent_0": (0, 3, 6), "agent_1": np.array([0, 7, 1]),
                        "agent_2": [0, 0, 5], "agent_3": 0})
    # Each agent hears its teammate (seat + 2); an action id alone is silence.
    assert {a: o["message"] for a, o in obs.items()} == {
        "agent_0": (0, 5), "agent_1": (0, 0), "agent_2": (3, 6), "agent_3": (7, 1)}
    assert all(env.observation_space(a).contains(o) for a, o in obs.items())
    obs, *_ = env.step({a: 0 for a in env.agents})
    assert all(o["message"] == (0, 0) for o in obs.values())
    # As rows: the layout's last 16 values, each word one-hot over the 8.
    rows = parallel_env(mode="radio", features="egocentric_memory_message")
    assert rows.observation_space("agent_2").shape == (1659,)
    rows.reset(seed=2)
    obs, *_ = rows.step({"agent_0": (1, 3, 6), "agent_1": 0, "agent_2": 0, "agent_3": 0})
    expected = np.zeros(16, np.float32)
    expected[3] = expected[8 + 6] = 1
    assert np.array_equal(obs["agent_2"][-16:], expected)
    assert not obs["agent_0"][-16:].any()
    # A new game starts silent.
    obs, _ = env.reset(seed=3)
    assert all(o["message"] == (0, 0) for o in obs.values())


def test_radio_words_of_a_hosted_talker_reach_the_agents():
    env = parallel_env(mode="radio", hosted={2: "talker", 3: "simple"})
    assert env.possible_agents == ["agent_0", "agent_1"]
    obs, _ = env.reset(seed=4)
    heard = set()
    for _ in range(30):
        if "agent_0" not in env.agents or "agent_1" not in env.agents:
            break
        obs, *_ = env.step({a: 0 for a in env.agents})
        sent = json.loads(env._game.get_json_info()["radio_from_agent"])
        if env._game.alive(2):
            # agent_0 hears seat 2's talker; agent_1 seat 3's SimpleAgent, which is silent.
            assert obs["agent_0"]["message"] == tuple(sent["Agent2"])
            heard.add(obs["agent_0"]["message"])
        assert obs["agent_1"]["message"] == (0, 0) and sent["Agent3"] == [0, 0]
    assert len(heard) > 3   # random words (the talker, random too, dies soon)


def test_hosted_seats_play_the_game_out_when_the_callers_agents_are_dead():
    env = parallel_env(mode="team", hosted={1: "static", 2: "static", 3: "static"})
    env.reset(seed=1)
    obs, rewards, terms, truncs, infos = env.step({"agent_0": 5})   # bomb, then stand
    while env.agents:
        obs, rewards, terms, truncs, infos = env.step({"agent_0": 0})
    # Static agents never die: the step of agent_0's death ran on to the step limit.
    assert env._game.step_count == 800 and terms["agent_0"] and not truncs["agent_0"]
    assert rewards["agent_0"] == -1.0 and infos["agent_0"]["result"] == constants.Result.Tie.value
    with pytest.raises(ValueError, match="every seat is hosted"):
        parallel_env(mode="ffa", hosted={s: "static" for s in range(4)})
    with pytest.raises(ValueError, match="hosted: 4 is not a seat"):
        parallel_env(mode="ffa", hosted={4: "static"})
    with pytest.raises(ValueError, match="unknown agent 'simpel'"):
        parallel_env(mode="ffa", hosted={1: "simpel"})


def test_radio_actions_are_checked():
    env = parallel_env(mode="radio")
    env.reset(seed=0)
    for action, says in [((0, 8, 0), r"actions\['agent_1'\]\[1\]: word 8 is outside 0\.\.=7"),
                         ((0, 1, -2), r"actions\['agent_1'\]\[2\]: word -2 is outside 0\.\.=7"),
                         ((0, 1), r"actions\['agent_1'\]: a radio action is \(action, word, "
                                  r"word\), 2 values given"),
                         ((9, 1, 1), r"actions\['agent_1'\]\[0\]: 9 is not an action id"),
                         ((0, 1.5, 1), r"actions\['agent_1'\]\[1\]: 1\.5 is not an integer")]:
        with pytest.raises(ValueError, match=says):
            env.step({"agent_0": 0, "agent_1": action, "agent_2": 0, "agent_3": 0})

"""PettingZoo: the package's ParallelEnv passes PettingZoo's own API and seed tests, in
every mode and with dict or feature observations; dead agents leave ``agents``."""

import numpy as np
import pytest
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

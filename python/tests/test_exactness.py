"""Exactness through the Python API: recorded reference games replayed the way the
reference's users load a state (``env._init_game_state`` = ``get_json_info()``'s form,
then ``env.reset()``) and stepped with the recorded actions; every state, reward, done,
info and observation dict must be the recorded one. SimpleAgent, seeded as the recorder
seeded the reference's, must make every recorded decision."""

import json

import pytest

import pommer
from pommer import agents, constants
from conftest import plain, recorded_games

FILES = ["team_simple", "team_mixed", "team_static", "team_ammo_blast", "team_kickers",
         "team_random_powered", "ffa_simple", "ffa_kickers", "ffa_random_powered",
         "one_vs_one", "radio_simple", "radio_mixed", "radio_random"]


def sent(step, seat):
    """What seat ``seat`` sent at ``step``: its action id, or in radio games with words
    ``[action, w1, w2]``, as the recorder stepped the reference."""
    words = (step.get("messages") or [None] * 4)[seat]
    return step["actions"][seat] if words is None else [step["actions"][seat], *words]


def as_json_info(state):
    """A recorded (decoded) state in ``get_json_info()``'s form."""
    return {k: json.dumps(v) for k, v in state.items()}


def decoded(info):
    """``get_json_info()`` decoded, without ``intended_actions`` (the recordings' form)."""
    return {k: json.loads(v) for k, v in info.items() if k != "intended_actions"}


def replay(game):
    seats = len(game["initial_state"]["agents"])
    env = pommer.make(game["env"], [agents.StaticAgent() for _ in range(seats)])
    env._init_game_state = as_json_info(game["initial_state"])
    obs = env.reset()
    assert decoded(env.get_json_info()) == game["initial_state"]
    if game["initial_obs"] is not None:
        assert plain(obs) == game["initial_obs"]
    checked_obs = 0
    for i, step in enumerate(game["steps"]):
        at = f"{game['id']} step {i + 1}"
        obs, rewards, done, info = env.step([sent(step, s) for s in range(seats)])
        assert decoded(env.get_json_info()) == step["state"], at
        assert rewards == step["rewards"], at
        assert done == step["done"], at
        assert plain(info) == step["info"], at
        if "obs" in step:
            assert plain(obs) == step["obs"], at
            checked_obs += 1
    return len(game["steps"]), checked_obs


@pytest.mark.parametrize("name", FILES)
def test_recorded_games_replay_exactly_through_the_reference_api(name):
    games = recorded_games(name)
    steps = observed = 0
    for game in games:
        s, o = replay(game)
        steps, observed = steps + s, observed + o
    assert steps == sum(len(g["steps"]) for g in games) > 0
    if any(g["initial_obs"] is not None for g in games):
        assert observed > 0


@pytest.mark.parametrize("name", ["team_simple", "ffa_simple", "team_mixed", "one_vs_one",
                                  "radio_mixed"])
def test_simple_agent_makes_every_recorded_decision(name):
    decisions = 0
    for game in recorded_games(name):
        if game["initial_obs"] is None:
            continue
        seats = [s for s, kind in enumerate(game["agents"]) if kind == "simple"]
        env = pommer.make(game["env"], [agents.StaticAgent() for _ in game["agents"]])
        env._init_game_state = as_json_info(game["initial_state"])
        obs = env.reset()
        players = {s: agents.SimpleAgent() for s in seats}
        for s, p in players.items():
            p.init_agent(s, constants.GameType(game["game_type"]))
        for i, step in enumerate(game["steps"]):
            for s, p in players.items():
                if obs[s]["alive"].count(10 + s):
                    p.seed(step["rng_seeds"][s])
                    assert p.act(obs[s], env.action_space) == step["actions"][s], \
                        f"{game['id']} step {i + 1} seat {s}"
                    decisions += 1
            obs, _, _, _ = env.step([sent(step, s) for s in range(len(game["agents"]))])
    assert decisions > 100

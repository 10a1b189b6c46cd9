"""The reference's API: ``pommer.make``, the env's methods and their results' types,
agents written for the reference mixed with the engine's."""

import json

import numpy as np
import pytest

import pommer
from pommer import agents, constants
from conftest import plain

# The reference's observation dict: key order, and each value's type (dtype, shape).
REFERENCE_KEYS = ["alive", "board", "bomb_blast_strength", "bomb_life",
                  "bomb_moving_direction", "flame_life", "game_type", "game_env",
                  "position", "blast_strength", "can_kick", "teammate", "ammo", "enemies",
                  "step_count"]


class Cautious(agents.BaseAgent):
    """An agent written for the reference: it reads the dict and returns an int."""

    def __init__(self):
        super().__init__()
        self.seen = []
        self.ended = None

    def act(self, obs, action_space):
        self.seen.append(obs)
        assert action_space.n == 6
        row, col = obs["position"]
        return constants.Action.Stop.value if obs["bomb_life"][row, col] else 1

    def episode_end(self, reward):
        self.ended = reward


def test_every_registered_env_makes_and_plays():
    assert "PommeTeamCompetition-v0" in pommer.REGISTRY
    for env_id in pommer.REGISTRY:
        seats = 2 if env_id == "OneVsOne-v0" else 4
        env = pommer.make(env_id, [agents.RandomAgent(i) for i in range(seats)])
        obs = env.reset()
        assert len(obs) == seats
        obs, rewards, done, info = env.step(env.act(obs))
        assert len(rewards) == seats and isinstance(done, bool)
        assert info["result"] in (constants.Result.Incomplete, constants.Result.Win,
                                  constants.Result.Tie)


def test_observations_have_the_reference_keys_types_dtypes_and_shapes():
    env = pommer.make("PommeTeamCompetition-v0", [agents.SimpleAgent(i) for i in range(4)])
    obs = env.reset()
    for _ in range(30):
        obs, _, _, _ = env.step(env.act(obs))
    for seat, o in enumerate(obs):
        assert list(o) == REFERENCE_KEYS
        assert o["board"].dtype == np.uint8 and o["board"].shape == (11, 11)
        for key in REFERENCE_KEYS[2:6]:
            assert o[key].dtype == np.float64 and o[key].shape == (11, 11), key
        assert isinstance(o["position"], tuple) and all(type(p) is int for p in o["position"])
        assert type(o["can_kick"]) is bool
        for key in ("game_type", "blast_strength", "ammo", "step_count"):
            assert type(o[key]) is int, key
        assert o["game_type"] == constants.GameType.Team.value
        assert o["game_env"] == "pommerman.envs.v0:Pomme"
        assert o["teammate"] is constants.Item((seat + 2) % 4 + 10)
        assert o["enemies"][-1] is constants.Item.AgentDummy
        assert all(isinstance(e, constants.Item) for e in o["enemies"])
        assert o["alive"] == [10 + s for s in range(4) if env._game.alive(s)]
        assert o["step_count"] == 30
    # The partially observable team game fogs what is out of view.
    assert (obs[0]["board"] == constants.Item.Fog.value).any()


def test_a_python_agent_plays_beside_engine_agents_with_the_reference_calls():
    mine = Cautious()
    env = pommer.make("PommeFFACompetition-v0",
                      [mine, agents.SimpleAgent(1), agents.SmartSimpleAgent(2),
                       agents.StaticAgent()])
    assert mine.agent_id == 0 and mine.is_alive and mine.teammate is constants.Item.AgentDummy
    obs = env.reset()
    done, steps = False, 0
    while not done:
        actions = env.act(obs)
        assert len(actions) == 4 and all(0 <= a < 6 for a in actions)
        obs, rewards, done, info = env.step(actions)
        steps += 1
    assert steps == env._step_count
    # Called on every step it was alive, with the dict the env returned.
    assert 0 < len(mine.seen) <= steps
    assert mine.ended == rewards[0]
    assert mine.position == tuple(env._game.agent(0)[1])


def test_the_training_agent_is_left_out_of_act():
    env = pommer.make("PommeTeamCompetition-v0", [agents.StaticAgent() for _ in range(4)])
    env.set_training_agent(2)
    obs = env.reset()
    actions = env.act(obs)
    assert len(actions) == 3
    actions.insert(2, constants.Action.Bomb.value)
    env.step(actions)
    state = json.loads(env.get_json_info()["bombs"])
    assert [b["bomber_id"] for b in state] == [2]


def test_json_info_round_trips_and_set_json_info_takes_no_argument(tmp_path):
    env = pommer.make("PommeTeamCompetition-v0", [agents.SimpleAgent(i) for i in range(4)])
    obs = env.reset()
    for _ in range(40):
        obs, _, _, _ = env.step(env.act(obs))
    info = env.get_json_info()
    assert list(info) == ["board_size", "step_count", "board", "agents", "bombs",
                          "flames", "items", "intended_actions"]
    assert all(isinstance(v, str) for v in info.values())
    other = pommer.make("PommeTeamCompetition-v0", [agents.StaticAgent() for _ in range(4)])
    other._init_game_state = info
    other.set_json_info()
    assert other.get_json_info() == info
    assert plain(other.get_observations()) == plain(env.get_observations())
    # From a file, as the reference's set_init_game_state reads it.
    path = tmp_path / "state.json"
    path.write_text(json.dumps(info))
    other.set_init_game_state(str(path))
    assert plain(other.reset()) == plain(env.get_observations())


def test_seeds_give_the_same_boards_and_render_gives_an_image():
    a = pommer.make("PommeFFACompetition-v0", [agents.StaticAgent() for _ in range(4)])
    b = pommer.make("PommeFFACompetition-v0", [agents.StaticAgent() for _ in range(4)])
    assert a.seed(7) == [7]
    b.seed(7)
    assert a.reset()[0]["board"].tolist() == b.reset()[0]["board"].tolist()
    assert a.reset()[0]["board"].tolist() != b.get_observations()[0]["board"].tolist()
    image = a.render(mode="rgb_array")
    assert image.dtype == np.uint8 and image.shape == (352, 352, 3)
    assert len({tuple(p) for p in image.reshape(-1, 3)}) >= 4


def test_bad_input_is_refused_with_a_clear_error():
    with pytest.raises(ValueError, match="unknown env id 'PommeTeam-v9'"):
        pommer.make("PommeTeam-v9", [agents.StaticAgent() for _ in range(4)])
    with pytest.raises(ValueError, match="has 4 agents, 3 given"):
        pommer.make("PommeFFACompetition-v0", [agents.StaticAgent() for _ in range(3)])
    with pytest.raises(TypeError, match="not a pommer.agents.BaseAgent"):
        pommer.make("PommeFFACompetition-v0", [object()] * 4)
    env = pommer.make("PommeFFACompetition-v0", [agents.StaticAgent() for _ in range(4)])
    env.reset()
    with pytest.raises(ValueError, match=r"actions\[2\]: 9 is not an action"):
        env.step([0, 0, 9, 0])
    with pytest.raises(ValueError, match="actions: 2 given"):
        env.step([0, 0])
    env._init_game_state = {"board_size": "11", "step_count": "0"}
    with pytest.raises(ValueError, match="the game state"):
        env.set_json_info()
    with pytest.raises(ValueError, match="unknown agent 'simpel'"):
        agents.EngineAgent("simpel")
    with pytest.raises(ValueError, match="missing.onnx"):
        agents.PolicyAgent("missing.onnx")


def test_the_shipped_policy_plays_from_python():
    import pathlib
    path = pathlib.Path(__file__).resolve().parents[2] / "policies" / "agent0.onnx"
    env = pommer.make("PommeTeamCompetition-v0",
                      [agents.PolicyAgent(str(path)), agents.SimpleAgent(1),
                       agents.PolicyAgent(str(path), sample=True, seed=3),
                       agents.SimpleAgent(3)])
    obs = env.reset()
    first = env.act(obs)
    # Called on its own with the dict, the policy decides as it does inside the env.
    alone = agents.PolicyAgent(str(path))
    alone.init_agent(0, constants.GameType.Team)
    assert alone.act(obs[0], env.action_space) == first[0]


def test_installs_beside_the_match_client():
    # .ci/run installs clients/python (pommer_client) into the same environment.
    import pommer_client

    assert pommer_client.__name__ == "pommer_client" and pommer.make is not None


def test_the_radio_game_takes_words_with_actions_and_shows_the_teammates():
    env = pommer.make("PommeRadioCompetition-v2", [agents.StaticAgent() for _ in range(4)])
    obs = env.reset()
    assert list(obs[0])[-1] == "message" and obs[0]["message"] == (0, 0)
    assert obs[0]["game_env"] == "pommerman.envs.v2:Pomme"
    obs, _, _, _ = env.step([[0, 3, 6], 0, (0, 1, 2), [0, 7, 7]])
    # Each agent sees what its teammate (seat + 2) sent; a bare id is silence.
    assert [o["message"] for o in obs] == [(1, 2), (7, 7), (3, 6), (0, 0)]
    state = json.loads(env.get_json_info()["radio_from_agent"])
    assert state == {"Agent0": [3, 6], "Agent1": [0, 0], "Agent2": [1, 2], "Agent3": [7, 7]}
    with pytest.raises(ValueError, match=r"actions\[1\]: a radio action is \[action, word, word\]"):
        env.step([0, [0, 1], 0, 0])
    ffa = pommer.make("PommeFFACompetition-v0", [agents.StaticAgent() for _ in range(4)])
    ffa.reset()
    with pytest.raises(ValueError, match=r"actions\[0\]: \[0, 1, 2\] is not an action id$"):
        ffa.step([[0, 1, 2], 0, 0, 0])


class _Talker(agents.BaseAgent):
    """A Python agent of the radio game: acts and talks by sampling its action space."""

    def act(self, obs, action_space):
        return action_space.sample()


def test_radio_agents_get_the_reference_action_space_and_their_samples_play():
    env = pommer.make("PommeRadioCompetition-v2", [_Talker(), agents.SimpleAgent(),
                                                   _Talker(), agents.SimpleAgent()])
    space = env.action_space
    assert [s.n for s in space.spaces] == [6, 8, 8]
    assert space.contains((5, 7, 0)) and not space.contains((5, 8, 0))
    assert pommer.make("PommeTeamCompetition-v0", [agents.StaticAgent() for _ in range(4)]) \
        .action_space.n == 6
    space.seed(1)
    obs = env.reset()
    spoke = 0
    for _ in range(30):
        if not env._game.alive(0):
            break
        actions = env.act(obs)
        assert len(actions[0]) == 3 and isinstance(actions[1], int)
        obs, _, done, _ = env.step(actions)
        sent = tuple(actions[0][1:])
        # Seat 2 hears seat 0's words of this step; seats 1 and 3 hear SimpleAgent's silence.
        assert obs[2]["message"] == sent and obs[1]["message"] == (0, 0)
        spoke += sent != (0, 0)
        if done:
            break
    assert spoke > 0


def test_a_talking_engine_agent_sends_its_words_in_the_radio_game():
    env = pommer.make("PommeRadioCompetition-v2", [agents.TalkerAgent(seed=1),
                                                   agents.SimpleAgent(),
                                                   agents.StaticAgent(), agents.SimpleAgent()])
    obs = env.reset()
    heard = set()
    for _ in range(5):
        actions = env.act(obs)      # all engine agents: one call into Rust
        assert len(actions[0]) == 3 and all(isinstance(a, int) for a in actions[1:])
        obs, _, done, _ = env.step(actions)
        assert obs[2]["message"] == tuple(actions[0][1:]) and obs[3]["message"] == (0, 0)
        heard.add(obs[2]["message"])
    assert len(heard) > 1
    # A seat of the caller's: the others still act one by one, with their words.
    env.set_training_agent(1)
    actions = env.act(obs)
    assert len(actions) == 3 and len(actions[0]) == 3
    # On its own it reads the dict and answers as the reference's talking agents do.
    talker = agents.TalkerAgent(seed=2)
    play = talker.act(obs[0], env.action_space)
    assert env.action_space.contains(tuple(play))
    ffa = pommer.make("PommeFFACompetition-v0", [agents.TalkerAgent() for _ in range(4)])
    assert all(isinstance(a, int) for a in ffa.act(ffa.reset()))

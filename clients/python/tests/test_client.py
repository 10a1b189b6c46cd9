import json

import pytest

from pommer_client import ActClient, ActError, play
from pommer_client.match import get_replay, server_status


class Still:
    """Always Stop; counts what it saw."""

    def __init__(self):
        self.seen = 0

    def act(self, obs, action_space):
        assert action_space == 6
        assert isinstance(obs["position"], tuple)
        assert obs["teammate"].startswith("Agent")
        self.seen += 1
        return 0


def test_a_local_agent_plays_hosted_agents_to_the_end(server):
    agent = Still()
    (result,) = play(server, agent, matches=1, room="vs:static")
    assert result.seat == 0
    assert result.reward in (-1, 1)
    assert result.steps == agent.seen > 0
    replay = get_replay(server, result.match_id)
    assert replay["mode"] == "PommeTeamCompetition-v0"
    assert len(replay["actions"]) >= result.steps
    assert replay["reward"][0] == result.reward


def test_two_matches_in_a_row(server):
    results = play(server, Still(), matches=2, room="vs:static")
    assert len(results) == 2 and results[0].match_id != results[1].match_id


def test_server_status_counts_players_and_matches(server):
    import websocket

    before, _ = server_status(server)
    # Two players waiting in a named room count as players until they leave.
    waiting = [websocket.create_connection("ws://" + server) for _ in range(2)]
    try:
        for ws in waiting:
            ws.send(json.dumps({"intent": 3, "room": "status-test"}))
            assert json.loads(ws.recv())["intent"] == 13  # reg: waiting in the room
        players, matches = server_status(server)
        assert players == before + 2
        assert matches == 0
    finally:
        for ws in waiting:
            ws.close()


def test_act_answers_for_reference_observations(server, reference_observation):
    client = ActClient("http://" + server)
    for agent in ("static", "simple", "smart_simple"):
        action = client.act(agent, json.loads(reference_observation))
        assert 0 <= action <= 5
    assert client.act("static", reference_observation) == 0  # a JSON string works too
    assert client.act_batch("static", [json.loads(reference_observation)] * 3) == [0, 0, 0]


def test_act_errors_name_the_problem(server, reference_observation):
    client = ActClient("http://" + server)
    with pytest.raises(ActError) as e:
        client.act("no_such_agent", json.loads(reference_observation))
    assert 400 <= e.value.status < 500 and "no_such_agent" in e.value.message
    bad = json.loads(reference_observation)
    del bad["board"]
    with pytest.raises(ActError) as e:
        client.act("simple", bad)
    assert "board" in e.value.message

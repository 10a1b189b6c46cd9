import json

import pytest

from pommer_client import ActClient, ActError, play
from pommer_client.match import RADIO_ACTION_SPACE, get_replay, server_status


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


# The reference's rules for a game where nobody ever lays a bomb: no one dies, so a team game
# (PommeTeamCompetition-v0) runs to its max_steps, 800, and ends in a tie, every reward -1.
TEAM_MAX_STEPS = 800


def test_a_local_agent_plays_hosted_agents_to_the_end(server):
    agent = Still()
    (result,) = play(server, agent, matches=1, room="vs:static")
    assert result.seat == 0
    # Still and three static agents only ever stop.
    assert result.steps == agent.seen == TEAM_MAX_STEPS
    assert result.reward == -1
    replay = get_replay(server, result.match_id)
    assert replay["mode"] == "PommeTeamCompetition-v0"
    assert replay["agents"] == ["remote", "static", "static", "static"]
    assert replay["actions"] == [[0, 0, 0, 0]] * TEAM_MAX_STEPS
    assert replay["steps"] == TEAM_MAX_STEPS
    assert (replay["result"], replay["winners"]) == ("Tie", [])
    assert replay["reward"] == [-1, -1, -1, -1]


def test_two_matches_in_a_row(server):
    results = play(server, Still(), matches=2, room="vs:static")
    assert len(results) == 2 and results[0].match_id != results[1].match_id
    assert [(r.steps, r.reward) for r in results] == [(TEAM_MAX_STEPS, -1)] * 2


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


def bomb_decisions(game):
    """The observations on which the reference's SimpleAgent seats of a recorded game laid a
    bomb. The reference's SimpleAgent lays a bomb only where its rules say so (an enemy
    adjacent, or a wooden wall next to it, and an escape): never by its random choices nor
    by what it remembers of earlier steps, so a fresh SimpleAgent must do the same there."""
    simple = [seat for seat, agent in enumerate(game["agents"]) if agent == "simple"]
    seen = [game["initial_obs"]] + [step["obs"] for step in game["steps"]]
    return [seen[i][seat] for i, step in enumerate(game["steps"])
            for seat in simple if step["actions"][seat] == 5]


def test_act_answers_for_reference_observations(server, reference_observation):
    client = ActClient("http://" + server)
    for agent in ("static", "simple", "smart_simple"):
        action = client.act(agent, json.loads(reference_observation))
        assert 0 <= action <= 5
    assert client.act("static", reference_observation) == 0  # a JSON string works too
    assert client.act_batch("static", [json.loads(reference_observation)] * 3) == [0, 0, 0]


@pytest.mark.parametrize("game,count", [("team_kickers", 7), ("one_vs_one", 6)])
def test_simple_agents_lay_the_bombs_the_reference_laid(server, recorded_game, game, count):
    client = ActClient("http://" + server)
    observations = bomb_decisions(recorded_game(game))
    assert len(observations) == count
    for obs in observations:
        # Each request is a fresh agent with a fresh random seed.
        assert [client.act("simple", obs) for _ in range(3)] == [5, 5, 5]
    assert client.act_batch("simple", observations) == [5] * count


def test_act_errors_name_the_problem(server, reference_observation):
    client = ActClient("http://" + server)
    with pytest.raises(ActError) as e:
        client.act("no_such_agent", json.loads(reference_observation))
    assert e.value.status == 404 and "no_such_agent" in e.value.message
    bad = json.loads(reference_observation)
    del bad["board"]
    with pytest.raises(ActError) as e:
        client.act("simple", bad)
    assert (e.value.status, e.value.message) == (400, "obs.board: missing")


def test_the_session_is_also_sent_as_a_header_for_load_balancers():
    """What a load balancer routes by (`hash $http_x_pommer_session` in nginx): the
    session id in `X-Pommer-Session`, on a request to a stand-in that records headers."""
    import http.server
    import threading

    seen = []

    class Recorder(http.server.BaseHTTPRequestHandler):
        def do_POST(self):
            self.rfile.read(int(self.headers["Content-Length"]))
            seen.append(self.headers.get("X-Pommer-Session"))
            body = b'{"action": 0}'
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    stand_in = http.server.HTTPServer(("127.0.0.1", 0), Recorder)
    threading.Thread(target=stand_in.serve_forever, daemon=True).start()
    try:
        client = ActClient("http://127.0.0.1:%d" % stand_in.server_port)
        assert client.act("static", {}, session="game-7") == 0
        assert client.act("static", {}) == 0
        assert seen == ["game-7", None]
    finally:
        stand_in.shutdown()


class Talker:
    """Walks and sends its teammate a new pair of words every step; notes what it hears."""

    def __init__(self):
        self.sent, self.heard = [], []

    def act(self, obs, action_space):
        assert action_space == RADIO_ACTION_SPACE
        self.heard.append(tuple(obs["message"]))
        words = (len(self.sent) % 8, (len(self.sent) * 5 + 1) % 8)
        self.sent.append(words)
        return (1 + len(self.sent) % 4,) + words


def test_a_radio_match_carries_the_agents_words_and_the_hosted_talkers(server):
    # Seat 0 (this client) and seat 2 (hosted talker) are a team.
    body = json.dumps({"env": "radio", "seats": ["remote", "simple", "talker", "simple"],
                       "seed": 4, "deadline_ms": 5000}).encode()
    import urllib.request

    req = urllib.request.Request("http://%s/matches" % server, data=body,
                                 headers={"Content-Type": "application/json"})
    made = json.loads(urllib.request.urlopen(req).read())
    agent = Talker()
    (result,) = play(server, agent, room=made["join"][0]["room"])
    replay = get_replay(server, result.match_id)
    assert replay["mode"] == "PommeRadioCompetition-v2"
    # The replay holds this client's words for every step it answered, and the talker's.
    assert [tuple(m[0]) for m in replay["messages"][:len(agent.sent)]] == agent.sent
    assert agent.heard[0] == (0, 0)
    # What seat 0 heard each step is what the talker sent with its action the step before.
    for step, heard in enumerate(agent.heard[1:]):
        said = replay["messages"][step][2]
        assert heard == (tuple(said) if said else (0, 0))
    assert any(h != (0, 0) for h in agent.heard)


def test_act_radio_answers_a_talkers_words_on_radio_observations(server, recorded_game):
    obs = recorded_game("radio_mixed")["initial_obs"][0]
    client = ActClient("http://" + server)
    action, message = client.act_radio("talker", obs)
    assert 0 <= action < 6 and len(message) == 2 and all(0 <= w < 8 for w in message)
    assert client.act_radio("simple", obs)[1] is None

"""The client with an API key: a key made offline with `server keys create`, a server that
refuses anonymous players (`--anonymous deny`), matches and `/act` with the key, the
quota a 429 names, and a seat of a match made over HTTP joined with its token."""

import json
import subprocess
import urllib.request

import pytest
import websocket

from conftest import server_binary, start_server
from pommer_client import ActClient, ActError, play


class Still:
    def act(self, obs, action_space):
        return 0


@pytest.fixture(scope="module")
def keyed_server(tmp_path_factory):
    """("127.0.0.1:PORT", a key) of a server that plays only with keys."""
    data = tmp_path_factory.mktemp("keyed-server")
    made = subprocess.run(
        [server_binary(), "keys", "create", "pytest", "--data-dir", str(data / "data")],
        check=True, capture_output=True, text=True,
    )
    key = made.stdout.strip()
    assert key.startswith("pmk_")
    proc, port = start_server(data, "--anonymous", "deny", "--key-act-sessions", "1")
    yield "127.0.0.1:%d" % port, key
    proc.terminate()
    proc.wait(timeout=40)


def test_anonymous_players_are_refused_and_keys_play(keyed_server):
    address, key = keyed_server
    with pytest.raises(websocket.WebSocketBadStatusException):
        play(address, Still(), room="vs:static")
    (result,) = play(address, Still(), room="vs:static", key=key)
    assert (result.steps, result.reward) == (800, -1)


def test_act_with_a_key_and_the_quota_it_is_over(keyed_server, reference_observation):
    address, key = keyed_server
    with pytest.raises(ActError) as refused:
        ActClient("http://" + address).act("static", reference_observation)
    assert refused.value.status == 401
    client = ActClient("http://" + address, key=key)
    assert client.act("static", reference_observation, session="one") == 0
    with pytest.raises(ActError) as over:
        client.act("static", reference_observation, session="two")
    assert (over.value.status, over.value.quota) == (429, "act_sessions")


def test_a_seat_of_a_match_made_over_http_is_joined_with_its_token(keyed_server):
    address, key = keyed_server
    request = urllib.request.Request(
        "http://%s/matches" % address,
        data=json.dumps({"seats": ["static", "remote", "static", "static"]}).encode(),
        headers={"Content-Type": "application/json", "Authorization": "Bearer " + key},
    )
    with urllib.request.urlopen(request) as r:
        made = json.loads(r.read())
    assert made["owner"] == "pytest"
    (seat,) = made["join"]
    (result,) = play(address, Still(), room=seat["room"], key=key)
    assert (result.match_id, result.seat) == (made["id"], 1)

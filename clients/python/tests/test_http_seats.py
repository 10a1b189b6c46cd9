"""HTTP seats: the server calls an agent server of the reference's docker-agent protocol
(its DockerAgentRunner) as the reference's DockerAgent does. A small Flask agent server of
our own records every request it gets; seated by URL in a match, it sees ping, init_agent,
one action per step and episode_end then shutdown, each body byte for byte what the
reference's `requests.post(json=...)` sends."""

import json
import threading
import time
import urllib.request

import pytest
from flask import Flask, jsonify, request
from werkzeug.serving import make_server

from conftest import _free_port, start_server

ADMIN = "pytest-admin"

# The reference's observation keys, in its order (its dict as PommermanJSONEncoder writes it).
OBS_KEYS = ["alive", "board", "bomb_blast_strength", "bomb_life", "bomb_moving_direction",
            "flame_life", "game_type", "game_env", "position", "blast_strength", "can_kick",
            "teammate", "ammo", "enemies", "step_count"]


def agent_server(heard):
    """A Flask app serving the docker-agent protocol; each request appended to `heard` as
    (method, path, raw body, content type). It goes Up while it can, else Stop."""
    app = Flask("stub-docker-agent")

    @app.before_request
    def record():
        heard.append((request.method, request.path, request.get_data(),
                      request.headers.get("Content-Type")))

    @app.route("/ping", methods=["GET"])
    def ping():
        return jsonify(success=True)

    @app.route("/init_agent", methods=["POST"])
    def init_agent():
        data = request.get_json()
        json.loads(data["id"]), json.loads(data["game_type"])
        return jsonify(success=True)

    @app.route("/action", methods=["POST"])
    def action():
        data = request.get_json()
        obs = json.loads(data["obs"])
        json.loads(data["action_space"])
        return jsonify({"action": 1 if obs["step_count"] % 2 == 0 else 0})

    @app.route("/episode_end", methods=["POST"])
    def episode_end():
        json.loads(request.get_json()["reward"])
        return jsonify(success=True)

    @app.route("/shutdown", methods=["POST"])
    def shutdown():
        return jsonify(success=True)

    return app


@pytest.fixture()
def flask_agent():
    heard = []
    port = _free_port()
    srv = make_server("127.0.0.1", port, agent_server(heard), threaded=True)
    thread = threading.Thread(target=srv.serve_forever, daemon=True)
    thread.start()
    yield port, heard
    srv.shutdown()


def call(port, method, path, body=None):
    req = urllib.request.Request(
        "http://127.0.0.1:%d%s" % (port, path), method=method,
        data=None if body is None else json.dumps(body).encode(),
        headers={"Authorization": "Bearer " + ADMIN, "Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.loads(r.read())


def test_a_flask_docker_agent_plays_a_match_seated_by_url(tmp_path, flask_agent):
    agent_port, heard = flask_agent
    proc, port = start_server(tmp_path, "--admin-token", ADMIN,
                              "--http-seat-hosts", "127.0.0.1:%d" % agent_port)
    try:
        url = "http://127.0.0.1:%d" % agent_port
        made = call(port, "POST", "/matches", {
            "seats": [{"http": url}, "static", "static", "static"], "seed": 4,
            "deadline_ms": 1000})
        assert made["seats"][0] == url
        deadline = time.time() + 120
        while True:
            m = call(port, "GET", "/matches/" + made["id"])
            if m["status"] == "finished":
                break
            assert time.time() < deadline, m
            time.sleep(0.1)
    finally:
        proc.terminate()
        proc.wait(timeout=40)

    routes = [(method, path) for method, path, _, _ in heard]
    assert routes[0] == ("GET", "/ping")
    assert routes[1] == ("POST", "/init_agent")
    assert routes[-2:] == [("POST", "/episode_end"), ("POST", "/shutdown")]
    actions = heard[2:-2]
    assert actions and all(r[:2] == ("POST", "/action") for r in actions)
    assert all(r[3] == "application/json" for r in heard[1:])

    # Byte for byte what the reference's DockerAgent sends (requests' json=: json.dumps).
    assert heard[1][2] == json.dumps({"id": json.dumps(0), "game_type": json.dumps(2)}).encode()
    reward = m["rewards"][0]
    assert heard[-2][2] == json.dumps({"reward": json.dumps(reward)}).encode()
    assert heard[-1][2] == b"{}"
    for step, (_, _, body, _) in enumerate(actions):
        data = json.loads(body)
        assert list(data) == ["obs", "action_space"]
        assert data["action_space"] == "6"
        obs = json.loads(data["obs"])
        assert list(obs) == OBS_KEYS
        assert obs["step_count"] == step
        assert body == json.dumps({"obs": json.dumps(obs), "action_space": json.dumps(6)}).encode()

    # The seat's timings, as a WebSocket player's.
    seat = m["timings"]["seats"][0]
    assert seat["kind"] == "http" and seat["url"] == url
    assert seat["on_time"] + seat["missing"] == len(actions)
    assert seat["on_time"] >= len(actions) - 2, seat

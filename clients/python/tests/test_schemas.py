"""The client's requests and the server's answers against the server's own description:
the OpenAPI document at /openapi.json (ActClient's /act and /act/batch bodies and
answers) and the WebSocket messages' JSON Schemas at /schemas/ws.json (what `play`
sends and receives in a real match), both fetched from the real server binary."""

import gzip
import json
import urllib.request

import jsonschema
import pytest

import pommer_client
from pommer_client import match as match_module


def _get_json(server, path):
    with urllib.request.urlopen("http://%s%s" % (server, path), timeout=10) as r:
        assert r.status == 200
        return json.loads(r.read())


@pytest.fixture(scope="module")
def openapi(server):
    doc = _get_json(server, "/openapi.json")
    assert doc["openapi"].startswith("3.1")
    return doc


@pytest.fixture(scope="module")
def ws_schemas(server):
    return _get_json(server, "/schemas/ws.json")


def _validator(doc, schema):
    """A 2020-12 validator of `schema` whose $refs resolve in `doc`'s components."""
    root = {"components": doc.get("components", {}), "allOf": [schema]}
    return jsonschema.Draft202012Validator(root)


def _check(doc, schema, value, what):
    errors = ["%s at %s" % (e.message, list(e.absolute_path)) for e in _validator(doc, schema).iter_errors(value)]
    assert not errors, "%s: %s" % (what, errors)


def _ws_validator(schemas, name):
    root = dict(schemas)
    root.pop("anyOf", None)
    root["$ref"] = "#/$defs/" + name
    return jsonschema.Draft202012Validator(root)


def test_act_client_bodies_match_the_document(server, openapi, reference_observation, monkeypatch):
    """Every request ActClient sends validates against its operation's request schema, and
    every answer against the documented answer of its status."""
    exchanges = []
    real_post = pommer_client.ActClient._post

    def recording_post(self, path, body, headers=None):
        try:
            reply = real_post(self, path, body, headers)
            exchanges.append((path, body, 200, reply))
            return reply
        except pommer_client.ActError as e:
            exchanges.append((path, body, e.status, {"error": e.message}))
            raise

    monkeypatch.setattr(pommer_client.ActClient, "_post", recording_post)
    client = pommer_client.ActClient("http://" + server)
    obs = json.loads(reference_observation)
    assert 0 <= client.act("simple", obs) <= 5
    assert 0 <= client.act("smart_simple", reference_observation, session="schema-game", sample=True) <= 5
    assert len(client.act_batch("simple", [obs, reference_observation])) == 2
    with pytest.raises(pommer_client.ActError):
        client.act("nobody", obs)
    client.close()
    assert [e[0] for e in exchanges] == ["/act", "/act", "/act/batch", "/act"]
    for path, body, status, reply in exchanges:
        op = openapi["paths"][path]["post"]
        request = op["requestBody"]["content"]["application/json"]["schema"]
        _check(openapi, request, body, "POST %s body" % path)
        answer = op["responses"][str(status)]["content"]["application/json"]["schema"]
        _check(openapi, answer, reply, "POST %s answer %d" % (path, status))


def test_every_documented_get_without_parameters_answers_its_schema(server, openapi):
    """The JSON routes without parameters (agents, health, ladder, matches) answer what
    the document says."""
    checked = []
    for path, item in openapi["paths"].items():
        op = item.get("get")
        if op is None or "{" in path or any(p.get("required") for p in op.get("parameters", [])):
            continue
        if any("admin_token" in s for s in op.get("security", [])):
            continue  # the operator's routes
        schema = op["responses"].get("200", {}).get("content", {}).get("application/json", {}).get("schema")
        if schema is None or path in ("/openapi.json", "/schemas/ws.json"):
            continue
        _check(openapi, schema, _get_json(server, path), "GET %s" % path)
        checked.append(path)
    assert {"/agents", "/healthz", "/ladder", "/matches"} <= set(checked), checked


class _Recording:
    """A WebSocket that keeps what passes through it, as JSON."""

    def __init__(self, ws, sent, received):
        self._ws, self._sent, self._received = ws, sent, received

    def send(self, text):
        self._sent.append(json.loads(text))
        return self._ws.send(text)

    def recv(self):
        raw = self._ws.recv()
        text = gzip.decompress(raw).decode("utf-8") if isinstance(raw, bytes) else raw
        self._received.append(json.loads(text))
        return raw

    def __getattr__(self, name):
        return getattr(self._ws, name)


class _Stopper:
    """Stops every step but every fifth, when it lays a bomb."""

    def __init__(self):
        self.steps = 0

    def act(self, obs, action_space):
        self.steps += 1
        return 5 if self.steps % 5 == 0 else 0


def test_play_messages_match_the_ws_schemas(server, ws_schemas, monkeypatch):
    """A real match played by `play`: every message it sends is a ClientMessage, every one
    it gets a ServerMessage."""
    sent, received = [], []
    real_connect = match_module.websocket.create_connection

    def recording_connect(*args, **kwargs):
        return _Recording(real_connect(*args, **kwargs), sent, received)

    monkeypatch.setattr(match_module.websocket, "create_connection", recording_connect)
    results = pommer_client.play(server, _Stopper(), matches=1, room="vs:static")
    assert len(results) == 1
    players, matches = pommer_client.match.server_status(server)
    assert players >= 0 and matches >= 0
    client = _ws_validator(ws_schemas, "ClientMessage")
    server_messages = _ws_validator(ws_schemas, "ServerMessage")
    assert len(sent) > 3 and len(received) > 3
    for m in sent:
        errors = [e.message for e in client.iter_errors(m)]
        assert not errors, "sent %s: %s" % (m, errors)
    for m in received:
        errors = [e.message for e in server_messages.iter_errors(m)]
        assert not errors, "received %s: %s" % (json.dumps(m)[:300], errors)

"""Playing matches over the server's WebSocket match protocol (the reference's IonPlayer
protocol): join a room, receive gzip-compressed observation frames, answer each with an
action and its turn id, until the match-end message.

Every function takes `ssl_context`: None connects with `ws://`; an `ssl.SSLContext` (e.g.
`ssl.create_default_context(cafile="cert.pem")`) connects with `wss://` to a server started
with `--tls-cert`/`--tls-key`, or behind a TLS reverse proxy. And `key`: an API key
(`pmk_...`), sent as `Authorization: Bearer` on the upgrade; None plays anonymously, under
the server's anonymous quotas (or not at all on a server run with `--anonymous deny`)."""

import gzip
import json
from dataclasses import dataclass

import websocket

# The protocol's intents.
CHECK, MATCH, ROOM, MATCH_START, MATCH_ACT, MATCH_END, REPLAY = 0, 2, 3, 4, 5, 6, 7
STATUS_OK, STATUS_FAIL, STATUS_FULL, STATUS_REG = 10, 11, 12, 13

ACTION_SPACE = 6  # Stop, Up, Down, Left, Right, Bomb
# A radio game's action space as the reference's JSON encoder writes its
# Tuple(Discrete(6), Discrete(8), Discrete(8)): an action and two words for the teammate.
RADIO_ACTION_SPACE = [6, 8, 8]
RADIO_GAME_TYPE = 3  # the reference's GameType.TeamRadio


class ProtocolError(Exception):
    """The server answered something this client cannot use."""


@dataclass
class MatchResult:
    match_id: str
    reward: int
    seat: int  # 0-3 (the server names it agent 10 + seat)
    steps: int  # observations this client answered


def _send(ws, **message):
    ws.send(json.dumps(message, separators=(",", ":")))


def _recv_json(ws):
    raw = ws.recv()
    try:
        return json.loads(raw)
    except (ValueError, TypeError) as e:
        raise ProtocolError("expected a JSON message, got %r" % (raw[:80],)) from e


def _connect(address, ssl_context, key):
    """A WebSocket to the server at `address` ("host:port"): `wss://` verified by
    `ssl_context` when one is given, else `ws://`; with API key `key` if not None."""
    header = [] if key is None else ["Authorization: Bearer " + key]
    if ssl_context is None:
        return websocket.create_connection("ws://" + address, header=header)
    return websocket.create_connection(
        "wss://" + address, header=header, sslopt={"context": ssl_context}
    )


def server_status(address, ssl_context=None, key=None):
    """(players, matches) now on the server at `address` ("host:port")."""
    ws = _connect(address, ssl_context, key)
    try:
        _send(ws, intent=CHECK)
        reply = _recv_json(ws)
        if reply.get("intent") != STATUS_OK:
            raise ProtocolError("server status: %r" % (reply,))
        return reply["players"], reply["matches"]
    finally:
        ws.close()


def _play_one(ws, agent, room):
    if room is None:
        _send(ws, intent=MATCH)
    else:
        _send(ws, intent=ROOM, room=str(room))
    joined = _recv_json(ws)
    if joined.get("intent") == STATUS_FULL:
        raise ProtocolError("the server or room is full")
    player_id = joined.get("player_id")
    if player_id is None:
        raise ProtocolError("join refused: %r" % (joined,))
    start = _recv_json(ws)
    if start.get("intent") != MATCH_START:
        raise ProtocolError("expected match_start, got %r" % (start,))
    match_id = start["match_id"]
    steps = 0
    while True:
        raw = ws.recv()
        if isinstance(raw, bytes):
            try:
                frame = json.loads(gzip.decompress(raw).decode("utf-8"))
            except (OSError, ValueError) as e:
                raise ProtocolError("bad observation frame") from e
        else:
            frame = json.loads(raw)
        if frame.get("intent") == MATCH_END:
            return MatchResult(match_id, int(frame["reward"]), int(frame["agent"]) - 10, steps)
        if frame.get("d"):
            continue  # our agent is dead; the match goes on
        obs = frame["o"]
        obs["position"] = tuple(obs["position"])
        radio = obs.get("game_type") == RADIO_GAME_TYPE
        action = _action(agent.act(obs, RADIO_ACTION_SPACE if radio else ACTION_SPACE), radio)
        steps += 1
        _send(ws, intent=MATCH_ACT, player_id=player_id, act=action, match_id=match_id, turn_id=frame["i"])


def _action(answer, radio):
    """What an agent's `act` returned, as the protocol carries it: an action id, or in radio
    games `[action, word, word]` when the agent talks (as the reference's IonPlayer sends
    it)."""
    if radio and isinstance(answer, (list, tuple)):
        return [int(x) for x in answer]
    return int(answer)


def play(address, agent, matches=1, room=None, ssl_context=None, key=None):
    """Plays `matches` matches on the server at `address` ("host:port") with `agent`, any
    object with `act(obs, action_space)`; `obs` is the observation dict with teammate and
    enemies as item names ("Agent1"). In radio games (matches made with env "radio") the
    action space is `RADIO_ACTION_SPACE` and `act` may return `(action, word, word)`;
    `obs["message"]` holds the teammate's words of the step before. `room`: None for the public room, else a room name,
    e.g. "vs:smart_simple" (hosted agents fill the other seats), or a seat of a match made
    with POST /matches ("match:ID:TOKEN", its answer's `join`). `ssl_context`, `key`: see the
    module's doc. Returns a MatchResult per match."""
    results = []
    for _ in range(matches):
        ws = _connect(address, ssl_context, key)
        try:
            results.append(_play_one(ws, agent, room))
        finally:
            ws.close()
    return results


def get_replay(address, match_id, ssl_context=None, key=None):
    """The replay of match `match_id` (reference fields: board, actions, mode, reward)."""
    ws = _connect(address, ssl_context, key)
    try:
        _send(ws, intent=REPLAY, replay_id=match_id)
        status, replay = json.loads(gzip.decompress(ws.recv()).decode("utf-8"))
        if status != STATUS_OK:
            raise ProtocolError("no replay for %s" % match_id)
        return replay
    finally:
        ws.close()

"""Asking the server's hosted agents for actions (`POST /act`), over one keep-alive
connection."""

import http.client
import json
from urllib.parse import urlsplit


class ActError(Exception):
    """The server refused a request; `status` is the HTTP status, `message` its error,
    `quota` the quota it is over (a 429), else None."""

    def __init__(self, status, message, quota=None):
        super().__init__("%d: %s" % (status, message))
        self.status = status
        self.message = message
        self.quota = quota


class ActClient:
    """`ActClient("http://127.0.0.1:5050").act("smart_simple", obs)` -> action 0-5. An
    `https://` URL is verified with `ssl_context` (an `ssl.SSLContext`; None: the system's
    default trust). `key`: an API key, sent as `Authorization: Bearer` (None: anonymous).
    A refusal over a quota is an ActError with status 429 and the quota's name in
    `quota`."""

    def __init__(self, base_url, timeout=10.0, ssl_context=None, key=None):
        parts = urlsplit(base_url)
        self._tls = parts.scheme == "https"
        self._host, self._port = parts.hostname, parts.port or (443 if self._tls else 80)
        self._timeout = timeout
        self._ssl_context = ssl_context
        self._headers = {"Content-Type": "application/json"}
        if key is not None:
            self._headers["Authorization"] = "Bearer " + key
        self._conn = None

    def _connect(self):
        if self._tls:
            return http.client.HTTPSConnection(
                self._host, self._port, timeout=self._timeout, context=self._ssl_context
            )
        return http.client.HTTPConnection(self._host, self._port, timeout=self._timeout)

    def _post(self, path, body, headers=None):
        data = json.dumps(body).encode("utf-8")
        headers = dict(self._headers, **(headers or {}))
        for attempt in range(2):
            if self._conn is None:
                self._conn = self._connect()
            try:
                self._conn.request("POST", path, data, headers)
                resp = self._conn.getresponse()
                payload = resp.read()
                break
            except (http.client.HTTPException, ConnectionError):
                # A keep-alive connection the server closed: reconnect once.
                self._conn.close()
                self._conn = None
                if attempt:
                    raise
        reply = json.loads(payload) if payload else {}
        if resp.status >= 400:
            message = reply.get("error", payload.decode("utf-8", "replace"))
            raise ActError(resp.status, message, reply.get("quota"))
        return reply

    def act(self, agent, obs, session=None, sample=False):
        """The action of hosted `agent` for observation `obs` (a dict as the reference's
        HTTP agents get it, or its JSON string). `session` keeps a stateful agent's memory
        (an engine agent's, or a memory-layout policy's) across calls of one game; it is
        also sent as the `X-Pommer-Session` header, so that a load balancer in front of
        several servers can send a session's requests to the one server that holds it."""
        return self._act(agent, obs, session, sample)["action"]

    def act_radio(self, agent, obs, session=None, sample=False):
        """`act` for a radio game's observation: `(action, message)`, the message the two
        words an agent that talks sends with its action (e.g. hosted `talker`), None for
        silence."""
        reply = self._act(agent, obs, session, sample)
        message = reply.get("message")
        return reply["action"], None if message is None else tuple(message)

    def _act(self, agent, obs, session, sample):
        body = {"agent": agent, "obs": obs}
        headers = {}
        if session is not None:
            body["session"] = session
            headers["X-Pommer-Session"] = str(session)
        if sample:
            body["sample"] = True
        return self._post("/act", body, headers)

    def act_batch(self, agent, observations):
        """Actions of hosted `agent` for many observations at once."""
        return self._post("/act/batch", {"agent": agent, "obs": list(observations)})["actions"]

    def close(self):
        if self._conn is not None:
            self._conn.close()
            self._conn = None

"""The client over TLS: the real server binary started with a certificate this test makes
(with the `openssl` command), played over `wss://` and asked over `https://`, trusting
that certificate only."""

import shutil
import socket
import ssl
import subprocess

import pytest

from conftest import start_server
from pommer_client import ActClient, play
from pommer_client.match import server_status


def _make_cert(directory):
    """A self-signed certificate for localhost: (cert.pem, key.pem)."""
    if shutil.which("openssl") is None:
        pytest.fail("the openssl command is needed to make the test certificate")
    cert, key = directory / "cert.pem", directory / "key.pem"
    subprocess.run(
        ["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
         "-nodes", "-keyout", str(key), "-out", str(cert), "-days", "1", "-subj", "/CN=localhost",
         "-addext", "subjectAltName=DNS:localhost,IP:127.0.0.1"],
        check=True, capture_output=True,
    )
    return cert, key


@pytest.fixture(scope="module")
def tls_server(tmp_path_factory):
    """("localhost:PORT", an SSL context trusting the server's certificate only)."""
    data = tmp_path_factory.mktemp("tls-server")
    cert, key = _make_cert(data)
    context = ssl.create_default_context(cafile=str(cert))

    def handshakes(port):
        with socket.create_connection(("127.0.0.1", port), timeout=0.5) as raw:
            with context.wrap_socket(raw, server_hostname="localhost"):
                pass

    proc, port = start_server(
        data, "--tls-cert", str(cert), "--tls-key", str(key), ready=handshakes
    )
    yield "localhost:%d" % port, context
    proc.terminate()
    assert proc.wait(timeout=40) == 0


class Still:
    def act(self, obs, action_space):
        return 0


def test_a_match_over_wss(tls_server):
    address, context = tls_server
    (result,) = play(address, Still(), room="vs:static", ssl_context=context)
    # Still and three static agents only ever stop: a tie at the team game's 800 steps.
    assert (result.steps, result.reward) == (800, -1)
    players, matches = server_status(address, ssl_context=context)
    assert players >= 0 and matches >= 0


def test_act_over_https(tls_server, reference_observation):
    address, context = tls_server
    client = ActClient("https://" + address, ssl_context=context)
    assert client.act("static", reference_observation) == 0


def test_an_untrusted_certificate_is_refused(tls_server):
    address, _ = tls_server
    with pytest.raises(ssl.SSLCertVerificationError):
        server_status(address, ssl_context=ssl.create_default_context())

"""The real server binary on a free loopback port, and the recorded games, for the tests."""

import gzip
import json
import os
import socket
import subprocess
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def server_binary():
    """The server binary the tests run (`POMMER_SERVER_BIN`, else target/release/server)."""
    binary = os.environ.get("POMMER_SERVER_BIN", str(REPO / "target" / "release" / "server"))
    if not Path(binary).exists():
        pytest.fail("server binary %s missing: run `cargo build --release -p server`" % binary)
    return binary


def start_server(data, *flags, ready=None):
    """The server binary on a free loopback port with its data under `data` and `flags`:
    (process, port) once `ready(port)` (by default: a TCP connect) succeeds."""
    port = _free_port()
    proc = subprocess.Popen(
        [server_binary(), "--bind", "127.0.0.1:%d" % port, "--data-dir", str(data / "data"),
         "--policies", str(data / "policies"), "--deadline-ms", "200", *flags],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )

    def connects(port):
        socket.create_connection(("127.0.0.1", port), timeout=0.5).close()

    deadline = time.time() + 30
    while True:
        try:
            (ready or connects)(port)
            return proc, port
        except OSError:
            if proc.poll() is not None:
                pytest.fail("server exited: %s" % proc.stdout.read().decode())
            if time.time() > deadline:
                proc.kill()
                pytest.fail("the server did not start")
            time.sleep(0.05)


@pytest.fixture(scope="session")
def server(tmp_path_factory):
    proc, port = start_server(tmp_path_factory.mktemp("server"))
    yield "127.0.0.1:%d" % port
    proc.terminate()
    proc.wait(timeout=10)


@pytest.fixture(scope="session")
def reference_observation():
    """An observation JSON string exactly as the reference's HttpAgent sends it."""
    line = (REPO / "tests" / "fixtures" / "reference_json.jsonl").read_text().splitlines()[2]
    return json.loads(line)["obs_json"][0]


@pytest.fixture(scope="session")
def recorded_game():
    """`recorded_game(NAME)`: the first game of tests/fixtures/conformance/NAME.jsonl.gz, a
    game the reference played, recorded with each step's actions and observations."""
    def load(name):
        path = REPO / "tests" / "fixtures" / "conformance" / (name + ".jsonl.gz")
        with gzip.open(path, "rt") as f:
            return json.loads(f.readline())
    return load

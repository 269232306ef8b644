"""The service under test: ``TIPTRACK_URL`` if set (CI starts the binary), else a ``tiptrack``
binary (``TIPTRACK_BIN``, default the repository's ``target/debug/tiptrack``) started here on a
free loopback port."""

from __future__ import annotations

import os
import socket
import subprocess
import time
from pathlib import Path
from typing import Iterator

import pytest

from tiptrack_client import Client

REPO = Path(__file__).resolve().parents[3]
EXAMPLES = REPO / "examples"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="session")
def client() -> Iterator[Client]:
    url = os.environ.get("TIPTRACK_URL")
    proc = None
    if not url:
        binary = os.environ.get("TIPTRACK_BIN", str(REPO / "target" / "debug" / "tiptrack"))
        if not Path(binary).exists():
            pytest.skip(f"no tiptrack binary at {binary}; build it with `cargo build` or set TIPTRACK_URL")
        addr = f"127.0.0.1:{_free_port()}"
        proc = subprocess.Popen([binary, "serve", "--addr", addr], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        url = f"http://{addr}"
    c = Client(url, timeout=300.0)
    deadline = time.monotonic() + 30.0
    while not c.healthy():
        if time.monotonic() > deadline:
            raise RuntimeError(f"tiptrack at {url} did not answer /healthz")
        time.sleep(0.1)
    yield c
    if proc is not None:
        proc.terminate()
        proc.wait(timeout=10)


@pytest.fixture(scope="session")
def examples() -> Path:
    return EXAMPLES

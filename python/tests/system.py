"""A real system for the tests: ``lwrd run`` and ``lwrd sim-peer`` as child processes.

The daemon runs from a copy of ``config/lwrd.toml`` with absolute paths, its control socket
and its recordings in a fresh temporary directory, no real-time scheduling, FRI on a free
loopback UDP port; the simulated KRC (``config/sim.toml``) talks to it in lockstep. The
binary is ``$LWRD_BIN`` (``tests/it/python_client.rs`` sets it to the one under test), else
``target/release/lwrd`` of this checkout.

In lockstep the robot's clock runs as fast as the two processes answer each other, so the
daemon is told its peer is a lockstep one (``fri.peer = "lockstep"``: silence judged over
1 s) and the peer's wait for an answer is raised to 1 s: a process that waits for a CPU on
a loaded machine is not a robot that fell silent.
"""

from __future__ import annotations

import importlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import unittest
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Callable, TypeVar

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "python"))

import lwrd

#: Long enough for anything a test waits for on a loaded 2-core machine [s].
LONG = 60.0

T = TypeVar("T")


def missing(modules: Sequence[str]) -> str | None:
    """The first of ``modules`` that cannot be imported, or None."""
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError:
            return name
    return None


def needs(*modules: str) -> Callable[[T], T]:
    """Skips a test (or class) that needs ``modules`` when one is missing, saying which and
    how to install it; with ``LWRD_PYTHON_EXTRAS=required`` (``.ci/run``) a missing one is
    an error instead, so that CI cannot pass by skipping.

    Raises:
        RuntimeError: a module missing while the extras are required.
    """
    name = missing(modules)
    if name is None:
        return lambda test: test
    extra = "plot" if "matplotlib" in modules else "recording"
    why = f"{name} is not installed (pip install './python[{extra}]')"
    if os.environ.get("LWRD_PYTHON_EXTRAS") == "required":
        raise RuntimeError(f"LWRD_PYTHON_EXTRAS=required, but {why}")
    return unittest.skip(why)  # type: ignore[return-value]


def binary() -> Path:
    """The ``lwrd`` binary under test.

    Raises:
        RuntimeError: neither ``$LWRD_BIN`` nor ``target/release/lwrd`` exists.
    """
    given = os.environ.get("LWRD_BIN")
    path = Path(given) if given else REPO / "target" / "release" / "lwrd"
    if not path.is_file():
        raise RuntimeError(
            f"no lwrd binary at {path}: set LWRD_BIN or run `cargo build --release` first"
        )
    return path


def free_udp_port() -> int:
    """A free UDP port on loopback."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _replace(text: str, old: str, new: str) -> str:
    if old not in text:
        raise RuntimeError(f"config/lwrd.toml no longer contains {old!r}")
    return text.replace(old, new)


def daemon_config(directory: Path, port: int, edits: dict[str, str]) -> Path:
    """``config/lwrd.toml`` for a test, written to ``directory/lwrd.toml``.

    ``edits`` replaces lines of the file (``"start_timeout = 10.0"`` by another value);
    each must be found.
    """
    text = (REPO / "config" / "lwrd.toml").read_text()
    text = _replace(text, '"hierarchy-lwr.toml"', f'"{REPO / "config" / "hierarchy-lwr.toml"}"')
    text = _replace(text, '"../models/', f'"{REPO / "models"}/')
    text = _replace(text, '# path = "/run/lwrd/lwrd.sock"', f'path = "{directory / "lwrd.sock"}"')
    text = _replace(text, 'directory = "recordings"', f'directory = "{directory / "rec"}"')
    for old, new in edits.items():
        text = _replace(text, old, new)
    text += (
        "\n[rt]\nrequire_rt = false\nlock_memory = false\n\n"
        f'[fri]\nbind = "127.0.0.1:{port}"\npeer = "lockstep"\n'
    )
    path = directory / "lwrd.toml"
    path.write_text(text)
    return path


class System:
    """``lwrd run`` and a lockstep ``lwrd sim-peer``, each a child process.

    Args:
        edits: replacements in ``config/lwrd.toml`` (see :func:`daemon_config`).
        peer_args: further ``lwrd sim-peer`` flags (``--power-off``).
    """

    def __init__(self, edits: dict[str, str] | None = None, peer_args: Sequence[str] = ()) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="lwrd-python-"))
        self.port = free_udp_port()
        self.config = daemon_config(self.dir, self.port, edits or {})
        self.socket = self.dir / "lwrd.sock"
        self.peer_args = list(peer_args)
        self._logs: list[Path] = []
        self.daemon = self._spawn(["run", "--config", str(self.config)], "daemon")
        self.peer: subprocess.Popen[bytes] | None = None
        deadline = time.monotonic() + LONG
        while True:
            try:
                with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
                    s.connect(str(self.socket))
                break
            except OSError:
                if self.daemon.poll() is not None:
                    raise RuntimeError(f"lwrd run exited at start:\n{self.logs()}") from None
                if time.monotonic() > deadline:
                    raise RuntimeError(f"the socket never appeared:\n{self.logs()}") from None
                time.sleep(0.02)
        self.start_peer()

    def _spawn(self, args: list[str], name: str) -> subprocess.Popen[bytes]:
        log = self.dir / f"{name}-{len(self._logs)}.log"
        self._logs.append(log)
        with open(log, "wb") as out:
            return subprocess.Popen(
                [str(binary()), *args],
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                cwd=self.dir,
            )

    def start_peer(self) -> None:
        """Starts a simulated KRC (a fresh one: a new FRI session)."""
        self.peer = self._spawn(
            [
                "sim-peer",
                "--config",
                str(REPO / "config" / "sim.toml"),
                "--remote",
                f"127.0.0.1:{self.port}",
                "--clock",
                "lockstep",
                "--timeout-ms",
                "1000",
                "--quiet",
                *self.peer_args,
            ],
            "peer",
        )

    def kill_peer(self) -> None:
        """Kills the simulated KRC (SIGKILL: the robot falls silent without a word)."""
        if self.peer is not None:
            self.peer.kill()
            self.peer.wait()
            self.peer = None

    def client(self, timeout: float = LONG) -> lwrd.Client:
        """A client of the daemon's socket."""
        return lwrd.Client(self.socket, timeout=timeout)

    def monitoring(self) -> dict[str, Any]:
        """Waits until the session is in ``Monitoring``; its status."""
        with self.client() as c:
            deadline = time.monotonic() + LONG
            while True:
                s: dict[str, Any] = c.status()
                if s["state"] == "Monitoring":
                    return s
                if time.monotonic() > deadline:
                    raise RuntimeError(f"never Monitoring: {s['state']}\n{self.logs()}")
                time.sleep(0.02)

    def logs(self) -> str:
        """The children's output so far."""
        return "\n".join(f"--- {p.name}\n{p.read_text(errors='replace')}" for p in self._logs)

    def close(self) -> None:
        """Stops both (SIGTERM to the daemon, as systemd does) and removes the directory.

        Raises:
            RuntimeError: the daemon did not exit 0 (with the logs).
        """
        self.kill_peer()
        self.daemon.send_signal(signal.SIGTERM)
        try:
            code = self.daemon.wait(LONG)
        except subprocess.TimeoutExpired:
            self.daemon.kill()
            code = self.daemon.wait()
        logs = self.logs()
        shutil.rmtree(self.dir, ignore_errors=True)
        if code != 0:
            raise RuntimeError(f"lwrd run exited with {code}:\n{logs}")

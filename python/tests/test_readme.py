"""The main README's "Drive it from Python" as a newcomer runs it: its one command (``lwrd
run --sim``, the daemon with the simulated KRC in one process) started from the repository
root, then its Python block, as written, in a fresh interpreter. Both are read out of
README.md, so the test follows the README and fails when the README stops working.

The only additions are the isolation a test needs on a shared machine: the control socket's
default directory (``$XDG_RUNTIME_DIR``) and the recordings go to a temporary directory.
The test runs beside the rest of the suite, on whatever load the machine has: the simulated
robot must not fault because the host was slow.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest
from pathlib import Path

import system
from system import LONG, REPO

SECTION = "## Drive it from Python"


def readme_section() -> str:
    """The README's "Drive it from Python" section, up to the next heading of its level."""
    text = (REPO / "README.md").read_text()
    start = text.index(SECTION)
    end = text.find("\n## ", start + len(SECTION))
    return text[start : end if end >= 0 else len(text)]


def blocks(section: str, language: str) -> list[str]:
    """The fenced code blocks of ``language`` in ``section``."""
    return re.findall(rf"```{language}\n(.*?)```", section, flags=re.S)


def command_args(section: str) -> list[str]:
    """The arguments of the section's one shell command, after ``cargo run --release --``
    or ``lwrd``.

    Raises:
        AssertionError: not exactly one command, or one of another kind.
    """
    (sh,) = blocks(section, "sh")
    lines = [line.split("#", 1)[0].strip() for line in sh.splitlines()]
    (line,) = [line for line in lines if line]
    words = shlex.split(line)
    for prefix in (["cargo", "run", "--release", "--"], ["lwrd"]):
        if words[: len(prefix)] == prefix:
            return words[len(prefix) :]
    raise AssertionError(f"the README's command is neither cargo run nor lwrd: {line!r}")


class Readme(unittest.TestCase):
    def test_the_readme_python_block_runs_after_its_one_command(self) -> None:
        section = readme_section()
        args = command_args(section)
        self.assertEqual(args[:2], ["run", "--sim"], "the one command starts the simulated robot")
        (code,) = blocks(section, "python")
        self.assertIn("lwrd.Client()", code, "the block uses the default socket")
        directory = Path(tempfile.mkdtemp(prefix="lwrd-readme-"))
        env = {k: v for k, v in os.environ.items() if k != "RUNTIME_DIRECTORY"}
        env["XDG_RUNTIME_DIR"] = str(directory)
        env["PYTHONPATH"] = str(REPO / "python")
        log = directory / "daemon.log"
        with open(log, "wb") as out:
            daemon = subprocess.Popen(
                [str(system.binary()), *args, "--set", f'record.directory="{directory / "rec"}"'],
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                cwd=REPO,
                env=env,
            )
        try:
            deadline = time.monotonic() + LONG
            while not (directory / "lwrd.sock").exists():
                self.assertIsNone(daemon.poll(), f"lwrd run --sim exited:\n{log.read_text()}")
                self.assertLess(time.monotonic(), deadline, f"no socket:\n{log.read_text()}")
                time.sleep(0.05)
            run = subprocess.run(
                [sys.executable, "-c", code],
                cwd=REPO,
                env=env,
                capture_output=True,
                text=True,
                timeout=4 * LONG,
                check=False,
            )
            self.assertEqual(
                run.returncode, 0, f"{run.stdout}\n{run.stderr}\n--- daemon\n{log.read_text()}"
            )
        finally:
            daemon.send_signal(signal.SIGTERM)
            try:
                status = daemon.wait(LONG)
            except subprocess.TimeoutExpired:
                daemon.kill()
                status = daemon.wait()
            text = log.read_text(errors="replace")
            shutil.rmtree(directory, ignore_errors=True)
        self.assertEqual(status, 0, f"lwrd run --sim did not stop cleanly:\n{text}")
        self.assertRegex(text, r"lwrd run --sim: (real-time clock|simulated time)", text)
        self.assertIn("in state Monitoring", text, "disengaged, then stopped")


if __name__ == "__main__":
    unittest.main()

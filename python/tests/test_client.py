"""The client against a real ``lwrd run`` and a lockstep ``lwrd sim-peer`` (see system.py):
every method, the daemon's errors as LwrdError with their code and field, waits that reach
their state and waits that end on a fault or a cancelled request, subscriptions read and
closed, and timeouts (against a socket that never answers, or answers late)."""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import unittest
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import system
from system import LONG, REPO

import lwrd

#: The motion of config/trajectory-joints.csv (9 s, from the start pose and back) as rows
#: t, q1..q7 [s, rad].
ROWS: list[list[float]] = [
    [float(v) for v in line.split(",")]
    for line in (REPO / "config" / "trajectory-joints.csv").read_text().splitlines()
    if line and not line.startswith("#") and not line.startswith("t,")
]


class ToList:
    """Anything with ``.tolist()`` (as a NumPy array), without NumPy."""

    def __init__(self, rows: list[list[float]]) -> None:
        self.rows = rows

    def tolist(self) -> list[list[float]]:
        return [list(r) for r in self.rows]


def running(c: lwrd.Client) -> dict[str, Any]:
    """Brings the session to Running with nothing moving: engaged and held."""
    s = c.status()
    if s["state"] == "Monitoring":
        return c.engage(wait=True, timeout=LONG)
    if s["state"] == "Running":
        c.hold()
        return c.status()
    raise AssertionError(f"the session is {s['state']}: {s}")


def taken(c: lwrd.Client) -> dict[str, Any]:
    """Waits until the trajectory just started is the session's (the RT thread takes a
    start at its next cycle: a ``stop`` before that finds nothing to stop)."""
    deadline = time.monotonic() + LONG
    while True:
        s = c.status()
        if s["trajectory"] is not None:
            return s
        if time.monotonic() > deadline:
            raise AssertionError(f"the trajectory never started: {s}")
        time.sleep(0.02)


def assert_error(test: unittest.TestCase, e: lwrd.LwrdError, code: str, field: Any) -> None:
    test.assertEqual((e.code, e.field), (code, field), str(e))
    test.assertTrue(e.message, "an error says what was wrong")


class Session(unittest.TestCase):
    """One daemon and simulated KRC for every test here; each brings the session to the
    state it needs."""

    rig: system.System

    @classmethod
    def setUpClass(cls) -> None:
        cls.rig = system.System()
        cls.rig.monitoring()

    @classmethod
    def tearDownClass(cls) -> None:
        cls.rig.close()

    def setUp(self) -> None:
        self.client = self.rig.client()

    def tearDown(self) -> None:
        self.client.close()

    def test_status(self) -> None:
        s = self.client.status()
        self.assertIn(s["state"], ("Monitoring", "Running"))
        self.assertTrue(s["fri"]["live"], s["fri"])
        self.assertEqual(len(s["q"]), 7)
        self.assertEqual([level["level"] for level in s["levels"]], [1, 2, 3])
        later = self.client.status()
        self.assertGreater(later["counters"]["cycles"], 0)
        self.assertGreaterEqual(later["time"], s["time"], "robot time does not go back")

    def test_engage_wait_reaches_running_and_a_second_engage_is_refused(self) -> None:
        s = running(self.client)
        self.assertEqual(s["state"], "Running")
        self.assertIsNone(s["fault"])
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.engage()
        assert_error(self, e.exception, "wrong_state", None)
        self.assertIn("Running", e.exception.message)

    def test_a_trajectory_from_lists_a_tolist_array_and_csv_is_tracked(self) -> None:
        running(self.client)
        uploads = [
            self.client.upload(ROWS),
            self.client.upload(ToList(ROWS)),
            self.client.upload(REPO / "config" / "trajectory-joints.csv"),
            self.client.upload(csv=(REPO / "config" / "trajectory-joints.csv").read_text()),
            self.client.upload(str(REPO / "config" / "trajectory-joints.json")),
        ]
        ids = [u["id"] for u in uploads]
        self.assertEqual(len(set(ids)), len(ids), f"every upload has its own id: {ids}")
        for u in uploads:
            self.assertEqual(u["summary"]["form"], "joints")
            self.assertEqual(u["summary"]["duration"], 9.0)
            self.assertEqual(u["summary"]["levels"], uploads[0]["summary"]["levels"])
        started = self.client.start(ids[0], blend=1.0)
        self.assertEqual(started, {"id": ids[0], "duration": 10.0})
        end = self.client.wait_trajectory(timeout=LONG)
        self.assertEqual(end["state"], "Running")
        self.assertEqual(end["trajectory"]["id"], ids[0])
        self.assertTrue(end["trajectory"]["ended"])
        # It ends where it began, the start pose: tracked to well within a milliradian.
        for k, (q, q_end) in enumerate(zip(end["q"], ROWS[-1][1:])):
            self.assertLess(abs(q - q_end), 1e-3, f"joint {k + 1}: {q} against {q_end}")
        for level in end["levels"]:
            self.assertLess(level["error"], 1e-3, level)
        # A second one from the same start, without an approach.
        self.client.start(ids[-1])
        self.assertTrue(self.client.wait_trajectory(timeout=LONG)["trajectory"]["ended"])

    @system.needs("numpy")
    def test_numpy_arrays_upload_as_their_lists(self) -> None:
        import numpy

        rows = numpy.array(ROWS)
        from_lists = self.client.upload(ROWS)["summary"]
        self.assertEqual(self.client.upload(rows)["summary"], from_lists)
        # Arrays (and NumPy scalars) inside a document.
        document = {
            "version": 1,
            "points": [{"t": numpy.float64(r[0]), "q": r[1:]} for r in rows],
        }
        self.assertEqual(self.client.upload(document)["summary"], from_lists)

    def test_refused_trajectories_name_the_field(self) -> None:
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.upload(csv="t,q1,q2,q3,q4,q5,q6,q7\n0.0,1,2,3\n")
        assert_error(self, e.exception, "invalid_trajectory", "params.csv")
        self.assertTrue(
            e.exception.message.startswith("invalid_csv: line 2: 4 columns"), str(e.exception)
        )
        far = [list(r) for r in ROWS]
        far[1][3] = 10.0  # joint 3 far beyond its limit
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.upload(far)
        self.assertEqual(e.exception.code, "invalid_trajectory", str(e.exception))
        self.assertEqual(e.exception.field, "params.trajectory.points[2].q[3]", str(e.exception))
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.upload({"version": 1, "levels": []})
        self.assertEqual(e.exception.code, "invalid_trajectory", str(e.exception))

    def test_a_refused_csv_names_the_line_and_column_and_a_file_names_itself(self) -> None:
        # q3 (lwr_e1_joint) far beyond its limit on the file's third line.
        far = "# beyond\nt,q1,q2,q3,q4,q5,q6,q7\n0.0,-0.7,-0.554,9,1.45,-0.24,-1.1,0.4\n"
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.upload(csv=far)
        assert_error(self, e.exception, "invalid_trajectory", "params.csv")
        self.assertTrue(
            e.exception.message.startswith("joint_limit: line 3, column q3: joint lwr_e1_joint"),
            str(e.exception),
        )
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.upload(csv=far.replace("0.0,", "nan,"))
        self.assertTrue(
            e.exception.message.startswith("not_finite: line 3, column t = NaN"), str(e.exception)
        )
        # Read from a file (a Path or a str): the file and the line, as path:line.
        path = Path(tempfile.mkdtemp(dir=self.rig.dir)) / "far.csv"
        path.write_text(far)
        for given in (path, str(path)):
            with self.assertRaises(lwrd.LwrdError) as e:
                self.client.upload(given)
            assert_error(self, e.exception, "invalid_trajectory", "params.csv")
            self.assertTrue(
                e.exception.message.startswith(
                    f"joint_limit: {path}:3: column q3: joint lwr_e1_joint at 9 rad"
                ),
                str(e.exception),
            )
            self.assertIn(f"{path}:3: column q3", str(e.exception))
        # A JSON file: named, with the field as it is.
        document = {"version": 1, "points": [{"t": 0.0, "q": [0.0, 0.0, 9.0, 0.0, 0.0, 0.0, 0.0]}]}
        path = path.with_suffix(".json")
        path.write_text(json.dumps(document))
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.upload(path)
        assert_error(self, e.exception, "invalid_trajectory", "params.trajectory.points[1].q[3]")
        self.assertTrue(
            e.exception.message.startswith(f"joint_limit: {path}: points[1].q[3]"),
            str(e.exception),
        )

    def test_start_refusals(self) -> None:
        running(self.client)
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.start(999999)
        assert_error(self, e.exception, "unknown_trajectory", "params.id")
        id_ = self.client.upload(ROWS)["id"]
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.start(id_, blend=1e9)
        assert_error(self, e.exception, "invalid_params", "params.blend")

    def test_stop_decelerates_and_hold_drops_the_trajectory(self) -> None:
        running(self.client)
        id_ = self.client.upload(ROWS)["id"]
        self.client.start(id_, blend=1.0)
        taken(self.client)
        self.assertEqual(self.client.stop(), {"stopping_within": 1.0})
        s = self.client.status()
        self.assertEqual(s["state"], "Running")
        self.assertIsNotNone(s["trajectory"], "a stopped trajectory is held where it came to rest")
        self.assertEqual(self.client.hold(), {"held": True})
        deadline = time.monotonic() + LONG
        while self.client.status()["trajectory"] is not None:
            self.assertLess(time.monotonic(), deadline, "the hold never dropped the trajectory")
            time.sleep(0.02)
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.stop()
        assert_error(self, e.exception, "wrong_state", None)
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.wait_trajectory()
        self.assertEqual(e.exception.code, "fell_back", str(e.exception))
        self.assertIsNotNone(e.exception.status)

    def test_set_gains_accepted_and_refused(self) -> None:
        done = self.client.set_gains(
            [{"level": 1, "stiffness": [2100.0, 2000.0, 1900.0]}], ramp=0.5
        )
        self.assertEqual(done["ramp"], 0.5)
        self.assertEqual(done["gains"][0]["level"], 1)
        self.assertEqual(done["gains"][0]["stiffness"], [2100.0, 2000.0, 1900.0])
        self.assertIn("levels", done["gain_check"])
        self.client.set_gains([{"level": 1, "stiffness": 1500.0, "damping_ratio": 0.7}])
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.set_gains([{"level": 1, "stiffness": -1.0}])
        assert_error(self, e.exception, "invalid_gains", "params.levels[1].stiffness")
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.set_gains([{"level": 1, "stiffness": 1500.0}], ramp=1e9)
        assert_error(self, e.exception, "invalid_gains", "params.ramp")
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.set_gains([{"level": 1, "stiffness": 1500.0, "nonsense": 1}])
        self.assertEqual(e.exception.code, "invalid_params", str(e.exception))

    def test_teach_records_a_trajectory_that_uploads_and_is_refused_out_of_turn(self) -> None:
        running(self.client)
        on = self.client.teach(True, ramp=0.2, record=True)
        self.assertEqual(on, {"teaching": True, "ramp": 0.2, "recording": True})
        try:
            with self.assertRaises(lwrd.LwrdError) as e:
                self.client.teach(True)
            assert_error(self, e.exception, "wrong_state", None)
            with self.assertRaises(lwrd.LwrdError) as e:
                self.client.start(1)
            assert_error(self, e.exception, "wrong_state", None)
            # Half a second of robot time or more sampled.
            deadline = time.monotonic() + LONG
            while (self.client.status()["teach"]["recorded"] or {}).get("duration", 0) < 0.5:
                self.assertLess(time.monotonic(), deadline, "nothing was sampled")
                time.sleep(0.02)
        finally:
            off = self.client.teach(False, ramp=0.2)
        self.assertFalse(off["teaching"])
        self.assertIsNone(off.get("upload_error"), off)
        self.assertIsInstance(off["id"], int)
        self.assertGreaterEqual(off["recorded"]["duration"], 0.5)
        points = off["trajectory"]["points"]
        self.assertTrue(all(len(p["q"]) == 7 for p in points))
        self.assertIsInstance(self.client.upload(off["trajectory"])["id"], int)
        self.assertEqual(self.client.status()["teach"]["on"], False)
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.teach(False)
        assert_error(self, e.exception, "wrong_state", None)
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.teach(True, ramp=1e308)
        assert_error(self, e.exception, "invalid_params", "params.ramp")
        with self.assertRaises(TypeError):
            self.client.teach("yes")  # type: ignore[arg-type]
        with self.assertRaises(TypeError):
            self.client.teach(True, ramp="0.5")  # type: ignore[arg-type]

    def test_subscriptions_are_read_and_closed_without_harm(self) -> None:
        with self.client.subscribe("status", 50) as sub:
            self.assertEqual((sub.stream, sub.rate_hz), ("status", 50.0))
            statuses = [next(sub) for _ in range(5)]
        self.assertTrue(all("state" in s and "counters" in s for s in statuses), statuses)
        cycles = [s["counters"]["cycles"] for s in statuses]
        self.assertEqual(cycles, sorted(cycles), "status snapshots in order")
        self.assertEqual(list(sub), [], "a closed subscription yields nothing")
        with self.client.subscribe("records", 100) as sub:
            records = [next(sub) for _ in range(20)]
            self.assertGreaterEqual(sub.lost, 0)
        for r in records:
            self.assertEqual(len(r["q"]), 7, r)
        seqs = [r["seq"] for r in records]
        self.assertTrue(all(b > a for a, b in zip(seqs, seqs[1:])), f"records in order: {seqs}")
        # The daemon goes on answering, on this connection and on new ones.
        self.assertIn("state", self.client.status())
        with self.rig.client() as other:
            self.assertIn("state", other.status())

    def test_subscription_refusals(self) -> None:
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.subscribe("status", 1000)
        self.assertEqual(e.exception.code, "invalid_params", str(e.exception))
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.subscribe("everything", 10)
        self.assertEqual(e.exception.code, "invalid_params", str(e.exception))

    def test_a_line_too_long_is_refused_and_the_connection_goes_on(self) -> None:
        # Beyond socket.max_line_bytes (8 MiB): answered with a null id.
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.upload(csv="#" * (9 << 20))
        self.assertEqual(e.exception.code, "line_too_long", str(e.exception))
        self.assertIn("state", self.client.status())

    def test_bad_requests_are_answered_with_their_code(self) -> None:
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.call("dance")
        assert_error(self, e.exception, "unknown_method", "method")
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.call("start", {"id": "one"})
        assert_error(self, e.exception, "invalid_params", "params")
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.call("status", {"verbose": True})
        self.assertEqual(e.exception.code, "invalid_params", str(e.exception))
        # Still in step: the next answer is this request's.
        self.assertIn("state", self.client.status())

    @unittest.skipUnless(
        os.geteuid() == 0 and Path("/usr/bin/setpriv").exists(),
        "connecting as another user needs root and setpriv (CI runs as root)",
    )
    def test_another_user_is_refused_with_permission_denied(self) -> None:
        # The file mode opened on purpose: the daemon's SO_PEERCRED check still refuses
        # uid 65534. The client runs as that user, from a copy it can read.
        package = Path(tempfile.mkdtemp(prefix="lwrd-nobody-"))
        shutil.copytree(REPO / "python" / "lwrd", package / "lwrd")
        for path in [package, *package.rglob("*")]:
            path.chmod(0o755 if path.is_dir() else 0o644)
        self.rig.dir.chmod(0o755)
        self.rig.socket.chmod(0o666)
        nobody = ["/usr/bin/setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"]
        env = {"PYTHONPATH": str(package), "PATH": "/usr/bin:/bin"}
        # An interpreter that user may run (a pyenv one under /root may not be).
        pythons = [p for p in (sys.executable, "/usr/bin/python3") if p]
        def runs(python: str) -> bool:
            return subprocess.run([*nobody, python, "-c", "pass"], env=env).returncode == 0

        runnable = [p for p in pythons if runs(p)]
        python = runnable[0] if runnable else None
        self.assertIsNotNone(python, f"uid 65534 can run none of {pythons}")
        script = (
            "import sys, lwrd\n"
            "try:\n"
            "    lwrd.Client(sys.argv[1]).status()\n"
            "except lwrd.LwrdError as e:\n"
            "    print(e.code, e.message)\n"
            "    sys.exit(3)\n"
        )
        out = subprocess.run(
            [*nobody, str(python), "-c", script, str(self.rig.socket)],
            env=env,
            capture_output=True,
            text=True,
            timeout=LONG,
        )
        shutil.rmtree(package)
        self.assertEqual(out.returncode, 3, out.stdout + out.stderr)
        self.assertTrue(out.stdout.startswith("permission_denied "), out.stdout)
        self.assertIn("uid 65534", out.stdout)
        # The daemon goes on for everyone else.
        self.assertIn("state", self.client.status())

    def test_record_finishes_and_starts_files(self) -> None:
        directory = Path(tempfile.mkdtemp(dir=self.rig.dir))
        started = self.client.record(True, directory)
        self.assertTrue(started["recording"])
        self.assertEqual(Path(started["directory"]), directory)
        stopped = self.client.record(False)
        self.assertFalse(stopped["recording"])
        self.assertEqual(len(stopped["finished"]), 1, stopped)
        self.assertEqual(Path(stopped["finished"][0]).parent, directory)
        self.assertTrue(Path(stopped["finished"][0]).is_file())
        # Off: nothing to finish.
        self.assertIsNone(self.client.record(False)["finished"])
        # A directory that cannot be made.
        with self.assertRaises(lwrd.LwrdError) as e:
            self.client.record(True, "/proc/lwrd-cannot-be-here")
        self.assertEqual(e.exception.code, "recording_failed", str(e.exception))
        self.client.record(True, directory)

    def test_arguments_of_the_wrong_kind_are_refused_before_sending(self) -> None:
        with self.assertRaises(ValueError):
            self.client.upload(ROWS, csv="t\n")
        with self.assertRaises(ValueError):
            self.client.upload()
        # Rows count from 1 and columns go by the CSV's names, as the daemon names a cell.
        with self.assertRaises(ValueError) as v:
            self.client.upload([r[:5] for r in ROWS])
        self.assertTrue(str(v.exception).startswith("row 1: 5 values"), str(v.exception))
        with self.assertRaises(ValueError) as v:
            self.client.upload([[0.0, math.nan, 0, 0, 0, 0, 0, 0]])
        self.assertEqual(str(v.exception), "row 1, column q1: nan is not a finite number")
        rows = [list(r) for r in ROWS]
        rows[1][4] = math.inf
        with self.assertRaises(ValueError) as v:
            self.client.upload(ToList(rows))
        self.assertEqual(str(v.exception), "row 2, column q4: inf is not a finite number")
        rows = [list(r) for r in ROWS]
        rows[2] = rows[2] + [0.0] * 7
        with self.assertRaises(ValueError) as v:
            self.client.upload(rows)
        self.assertTrue(
            str(v.exception).startswith("row 3: 15 values; every row has 8"), str(v.exception)
        )
        # A document's indices are the daemon's (params.trajectory.points[2].q[3]), from 1.
        q = ROWS[1][1:]
        q[3] = math.inf
        document = {"version": 1, "points": [{"t": 0.0, "q": ROWS[0][1:]}, {"t": 1.0, "q": q}]}
        with self.assertRaises(ValueError) as v:
            self.client.upload(document)
        self.assertEqual(
            str(v.exception), "params.trajectory.points[2].q[4]: inf is not a finite number"
        )
        with self.assertRaises(ValueError):
            self.client.status(timeout=0.0)
        with self.assertRaises(ValueError):
            self.client.status(timeout=1e9)
        with self.assertRaises(ValueError):
            lwrd.Client(self.rig.socket, timeout=math.inf)
        self.assertIn("state", self.client.status())


def bad_line(path: Path, line: bytes) -> dict[str, Any]:
    """The daemon's answer to one raw line."""
    import json

    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(LONG)
        s.connect(str(path))
        s.sendall(line)
        answer = b""
        while not answer.endswith(b"\n"):
            chunk = s.recv(4096)
            if not chunk:
                break
            answer += chunk
    result: dict[str, Any] = json.loads(answer)
    return result


@contextlib.contextmanager
def listening() -> Iterator[tuple[Path, socket.socket]]:
    """A Unix socket that listens (and answers nothing by itself), and its path."""
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "fake.sock"
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as server:
            server.bind(str(path))
            server.listen(1)
            yield path, server


class Faults(unittest.TestCase):
    """A robot that falls silent while a trajectory runs (the simulated KRC killed): the
    wait names the fault; a new KRC, ``recover`` and ``engage`` bring it back."""

    def test_a_lost_link_faults_the_wait_and_recover_brings_it_back(self) -> None:
        sys_ = system.System()
        try:
            sys_.monitoring()
            with sys_.client() as c:
                c.engage(timeout=LONG)
                c.start(c.upload(ROWS)["id"], blend=1.0)
                taken(c)
                sys_.kill_peer()
                with self.assertRaises(lwrd.LwrdError) as e:
                    c.wait_trajectory(timeout=LONG)
                self.assertEqual(e.exception.code, "faulted", str(e.exception))
                self.assertIn("link lost", e.exception.message)
                assert e.exception.status is not None
                self.assertEqual(e.exception.status["state"], "Faulted")
                with self.assertRaises(lwrd.LwrdError) as e:
                    c.engage()
                assert_error(self, e.exception, "wrong_state", None)
                sys_.start_peer()
                deadline = time.monotonic() + LONG
                while not c.status()["fri"]["live"]:
                    self.assertLess(time.monotonic(), deadline, "the new KRC was never seen")
                    time.sleep(0.02)
                self.assertEqual(c.recover(timeout=LONG)["state"], "Monitoring")
                with self.assertRaises(lwrd.LwrdError) as e:
                    c.recover()
                assert_error(self, e.exception, "wrong_state", None)
                self.assertEqual(c.engage(timeout=LONG)["state"], "Running")
                self.assertEqual(c.disengage(timeout=LONG)["state"], "Monitoring")
                with self.assertRaises(lwrd.LwrdError) as e:
                    c.disengage()
                assert_error(self, e.exception, "wrong_state", None)
        finally:
            sys_.close()

    def test_an_engage_the_krc_never_grants_is_cancelled_and_the_wait_says_why(self) -> None:
        sys_ = system.System(
            edits={"start_timeout = 10.0": "start_timeout = 1.0"}, peer_args=["--power-off"]
        )
        try:
            sys_.monitoring()
            with sys_.client() as c:
                with self.assertRaises(lwrd.LwrdError) as e:
                    c.engage(wait=True, timeout=LONG)
                self.assertEqual(e.exception.code, "cancelled", str(e.exception))
                self.assertIn("start_timeout", e.exception.message)
                assert e.exception.status is not None
                self.assertEqual(e.exception.status["state"], "Monitoring")
                self.assertEqual(e.exception.status["last_request"]["outcome"], "cancelled")
        finally:
            sys_.close()

    def test_a_robot_gone_while_the_engage_waits_ends_the_wait_with_no_robot(self) -> None:
        # Drives off: the engage waits in Starting (for far longer than the test) until the
        # robot falls silent; its FRI session ends and the request is cancelled.
        sys_ = system.System(
            edits={"start_timeout = 10.0": "start_timeout = 300.0"}, peer_args=["--power-off"]
        )
        try:
            sys_.monitoring()
            errors: list[lwrd.LwrdError] = []

            def engage() -> None:
                with sys_.client() as c:
                    try:
                        c.engage(wait=True, timeout=LONG)
                    except lwrd.LwrdError as e:
                        errors.append(e)

            waiter = threading.Thread(target=engage)
            waiter.start()
            with sys_.client() as c:
                deadline = time.monotonic() + LONG
                while c.status()["state"] != "Starting":
                    self.assertLess(time.monotonic(), deadline, "the engage never went out")
                    time.sleep(0.01)
                sys_.kill_peer()
                waiter.join(2 * LONG)
                self.assertEqual(len(errors), 1, "the wait ended with an error")
                self.assertEqual(errors[0].code, "no_robot", str(errors[0]))
                self.assertIn("cancelled", errors[0].message)
                self.assertIn("silent", errors[0].message)
                self.assertEqual(c.status()["state"], "Waiting")
        finally:
            sys_.close()


    def test_fri_close_ends_the_krl_program_and_a_new_one_is_served(self) -> None:
        sys_ = system.System()
        try:
            sys_.monitoring()
            with sys_.client() as c:
                running(c)
                with self.assertRaises(lwrd.LwrdError) as e:
                    c.fri_close()
                assert_error(self, e.exception, "wrong_state", None)
                c.disengage(timeout=LONG)
                self.assertEqual(c.fri_close(timeout=LONG)["state"], "Waiting")
                # The simulated KRL program closed FRI and ended: its process exits.
                assert sys_.peer is not None
                self.assertEqual(sys_.peer.wait(timeout=LONG), 0, sys_.logs())
                sys_.peer = None
                last = c.status()["last_request"]
                self.assertEqual((last["request"], last["outcome"]), ("fri_close", "accepted"))
                sys_.start_peer()
                self.assertEqual(sys_.monitoring()["state"], "Monitoring")
        finally:
            sys_.close()


class Wire(unittest.TestCase):
    """What the client does with the daemon's own answers to lines it would never send,
    and with sockets that do not answer."""

    def test_lines_the_client_never_sends_are_answered_by_code(self) -> None:
        sys_ = system.System(edits={"max_clients = 32": "max_clients = 2"})
        try:
            path = sys_.socket
            cases = [
                (b"not json\n", "invalid_request"),
                (b'{"v": 2, "id": 1, "method": "status"}\n', "unsupported_version"),
                (b'{"v": 1, "method": "status"}\n', "invalid_request"),
                (b'{"v": 1, "id": 1, "method": "start", "params": [1]}\n', "invalid_params"),
            ]
            for line, code in cases:
                answer = bad_line(path, line)
                self.assertIs(answer["ok"], False, answer)
                self.assertEqual(answer["error"]["code"], code, answer)
            # The same error through the client's mapping.
            error = lwrd.client._rpc_error(bad_line(path, cases[1][0]))
            self.assertEqual((error.code, error.field), ("unsupported_version", "v"))
            # The client beyond socket.max_clients reads its refusal (last: the connections
            # above may still count until the daemon has seen them close).
            deadline = time.monotonic() + LONG
            while True:
                first, second = sys_.client(), sys_.client()
                try:
                    first.status()
                    second.status()
                    break
                except lwrd.LwrdError as refused:
                    first.close()
                    second.close()
                    self.assertEqual(refused.code, "busy", str(refused))
                    self.assertLess(
                        time.monotonic(), deadline, "the closed connections still count"
                    )
                    time.sleep(0.05)
            with first, second:
                with self.assertRaises(lwrd.LwrdError) as beyond, sys_.client() as third:
                    third.status()
                self.assertEqual(beyond.exception.code, "busy", str(beyond.exception))
                self.assertIn("max_clients", beyond.exception.message)
        finally:
            sys_.close()

    def test_a_socket_that_never_answers_times_out(self) -> None:
        with listening() as (path, _server), lwrd.Client(path, timeout=0.2) as client:
            with self.assertRaises(lwrd.LwrdError) as e:
                client.status()
            self.assertEqual(e.exception.code, "timeout", str(e.exception))
            self.assertIn("status", e.exception.message)
            with self.assertRaises(lwrd.LwrdError) as e:
                client.engage(wait=False, timeout=0.2)
            self.assertEqual(e.exception.code, "timeout", str(e.exception))

    def test_a_late_answer_is_not_taken_for_the_next_request(self) -> None:
        import json

        with listening() as (path, server):

            def serve() -> None:
                # Answers the first request only after the second came, then the second.
                conn, _ = server.accept()
                with conn, conn.makefile("rb") as lines:
                    first = json.loads(lines.readline())
                    second = json.loads(lines.readline())
                    for request, result in (
                        (first, {"which": "first"}),
                        (second, {"which": "second"}),
                    ):
                        answer = {"v": 1, "id": request["id"], "ok": True, "result": result}
                        conn.sendall((json.dumps(answer) + "\n").encode())
                    lines.readline()

            thread = threading.Thread(target=serve)
            thread.start()
            try:
                with lwrd.Client(path, timeout=5.0) as client:
                    with self.assertRaises(lwrd.LwrdError) as e:
                        client.call("status", timeout=0.2)
                    self.assertEqual(e.exception.code, "timeout")
                    self.assertEqual(client.call("status"), {"which": "second"})
            finally:
                thread.join(LONG)

    def test_no_daemon_is_a_connection_error(self) -> None:
        with tempfile.TemporaryDirectory() as d:
            with self.assertRaises(lwrd.LwrdError) as e:
                lwrd.Client(Path(d) / "nobody.sock")
            self.assertEqual(e.exception.code, "connection", str(e.exception))
            self.assertIn("nobody.sock", e.exception.message)


if __name__ == "__main__":
    unittest.main()

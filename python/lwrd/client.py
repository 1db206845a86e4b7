"""A blocking client of lwrd's control socket (JSON lines, protocol version 1).

Every request carries an id and is matched to the answer with that id; an answer that
comes after its request timed out is skipped when it arrives. Every call has a timeout
[s]. A subscription runs on a connection of its own and is read as an iterator. One
:class:`Client` is for one thread at a time.
"""

from __future__ import annotations

import json
import math
import os
import socket
import time
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Union

from .errors import LwrdError
from .trajectory import TrajectoryLike, in_file, plain, upload_params

#: The protocol version spoken.
VERSION = 1

#: The longest timeout a call or a wait takes [s] (as ``lwrd ctl --timeout``).
MAX_TIMEOUT = 3600.0

#: The default timeout of one call [s].
DEFAULT_TIMEOUT = 30.0

#: The default timeout of a wait for a session state [s] (as ``lwrd ctl --wait``).
DEFAULT_WAIT = 30.0

#: How often a wait reads the status [s] (as ``lwrd ctl --wait``).
POLL = 0.02

#: A socket path.
PathLike = Union[str, "os.PathLike[str]"]


def default_socket_path() -> Path:
    """The socket a daemon without ``socket.path`` binds, as ``lwrd ctl`` finds it.

    ``$RUNTIME_DIRECTORY/lwrd.sock``, else ``$XDG_RUNTIME_DIR/lwrd.sock``, else
    ``/tmp/lwrd-<uid>/lwrd.sock``; if that does not exist but the service's
    ``/run/lwrd/lwrd.sock`` does, that one.
    """
    path = Path(f"/tmp/lwrd-{os.geteuid()}/lwrd.sock")
    for var in ("RUNTIME_DIRECTORY", "XDG_RUNTIME_DIR"):
        first = os.environ.get(var, "").split(":")[0]
        if first:
            path = Path(first) / "lwrd.sock"
            break
    service = Path("/run/lwrd/lwrd.sock")
    return service if not path.exists() and service.exists() else path


def _seconds(value: float, what: str) -> float:
    """``value`` if it is a number of seconds in (0, :data:`MAX_TIMEOUT`].

    Raises:
        ValueError: naming ``what``, the value and the range.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{what}: a number of seconds, not {type(value).__name__}")
    if not (math.isfinite(value) and 0.0 < value <= MAX_TIMEOUT):
        raise ValueError(f"{what} {value} s: give a number of seconds in (0, {MAX_TIMEOUT:g}]")
    return float(value)


def _rpc_error(message: Mapping[str, Any]) -> LwrdError:
    error = message.get("error")
    if not isinstance(error, dict) or not isinstance(error.get("code"), str):
        return LwrdError("protocol", f"an error answer without an error: {message}")
    field = error.get("field")
    return LwrdError(
        error["code"], str(error.get("message", "")), field if isinstance(field, str) else None
    )


class _Connection:
    """One connection: lines out, lines in, answers matched to requests by id."""

    def __init__(self, path: Path, timeout: float) -> None:
        self.path = path
        self.timeout = timeout
        self._next_id = 1
        self._buffer = bytearray()
        self._sock: socket.socket | None = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            self._sock.settimeout(timeout)
            self._sock.connect(str(path))
        except socket.timeout:
            self.close()
            raise LwrdError("timeout", f"{path}: no connection within {timeout:g} s") from None
        except OSError as e:
            self.close()
            raise LwrdError("connection", f"{path}: {e.strerror or e}") from None

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def _socket(self) -> socket.socket:
        if self._sock is None:
            raise LwrdError("connection", f"{self.path}: the connection is closed")
        return self._sock

    def read(self, deadline: float) -> dict[str, Any]:
        """The next line from the daemon, as a JSON object.

        Raises:
            LwrdError: ``timeout`` at ``deadline`` (time.monotonic()), ``connection`` if the
                daemon closed the connection or it broke, ``protocol`` for a line that is
                not a JSON object of protocol version 1.
        """
        sock = self._socket()
        while True:
            end = self._buffer.find(b"\n")
            if end >= 0:
                line = bytes(self._buffer[:end])
                del self._buffer[: end + 1]
                try:
                    message = json.loads(line)
                except ValueError:
                    raise LwrdError("protocol", f"not JSON: {line[:200]!r}") from None
                if not isinstance(message, dict) or message.get("v") != VERSION:
                    raise LwrdError("protocol", f"not a version {VERSION} line: {line[:200]!r}")
                return message
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise LwrdError("timeout", f"{self.path}: no answer in time")
            sock.settimeout(remaining)
            try:
                chunk = sock.recv(65536)
            except socket.timeout:
                raise LwrdError("timeout", f"{self.path}: no answer in time") from None
            except OSError as e:
                self.close()
                raise LwrdError("connection", f"{self.path}: {e.strerror or e}") from None
            if not chunk:
                self.close()
                raise LwrdError("connection", f"{self.path}: the daemon closed the connection")
            self._buffer += chunk

    def call(
        self,
        method: str,
        params: Mapping[str, Any] | None,
        timeout: float | None,
        events: list[dict[str, Any]] | None = None,
    ) -> dict[str, Any]:
        """Sends a request and waits for its answer; stream messages met on the way go to
        ``events`` (dropped without it).

        Raises:
            LwrdError: the daemon's error, or ``timeout``, ``connection``, ``protocol``.
        """
        limit = self.timeout if timeout is None else _seconds(timeout, "timeout")
        deadline = time.monotonic() + limit
        sock = self._socket()
        id_ = self._next_id
        self._next_id += 1
        request: dict[str, Any] = {"v": VERSION, "id": id_, "method": method}
        if params is not None:
            request["params"] = params
        line = (json.dumps(request, allow_nan=False, separators=(",", ":")) + "\n").encode()
        sock.settimeout(limit)
        try:
            sock.sendall(line)
        except socket.timeout:
            # Part of the line may be out: the stream's framing is lost.
            self.close()
            raise LwrdError(
                "timeout", f"{self.path}: {method}: not sent within {limit:g} s"
            ) from None
        except OSError as e:
            # The daemon may have refused the connection (and closed it) before the request
            # went out: its reason is waiting to be read.
            try:
                refusal = self.read(time.monotonic() + 1.0)
            except LwrdError:
                refusal = {}
            self.close()
            if refusal.get("ok") is False:
                raise _rpc_error(refusal) from None
            raise LwrdError("connection", f"{self.path}: {e.strerror or e}") from None
        while True:
            try:
                message = self.read(deadline)
            except LwrdError as e:
                if e.code == "timeout":
                    e.message = f"{self.path}: {method}: no answer within {limit:g} s"
                raise
            if "event" in message:
                if events is not None:
                    events.append(message)
                continue
            if message.get("id") != id_:
                # An error about a line that had no id (too long, a refused connection);
                # otherwise the late answer to a request that timed out.
                if message.get("id") is None and message.get("ok") is False:
                    raise _rpc_error(message)
                continue
            if message.get("ok") is True and isinstance(message.get("result"), dict):
                result: dict[str, Any] = message["result"]
                return result
            if message.get("ok") is False:
                raise _rpc_error(message)
            raise LwrdError(
                "protocol", f"an answer that is neither a result nor an error: {message}"
            )


class Subscription:
    """A stream of status snapshots or cycle records on a connection of its own.

    Iterate it for the messages' ``data`` (dicts, in the order sent); each message waits at
    most ``timeout``. Messages the daemon dropped because this client read too slowly are
    counted in :attr:`lost` (the socket's ``lagged`` events). :meth:`close` (or leaving a
    ``with`` block) ends the subscription; the iterator then stops.

    Attributes:
        stream: ``"status"`` or ``"records"``.
        rate_hz: the rate the daemon confirmed [1/s].
        lost: messages lost so far.
    """

    def __init__(self, path: Path, stream: str, rate_hz: float, timeout: float) -> None:
        self._connection = _Connection(path, timeout)
        self._pending: list[dict[str, Any]] = []
        self.lost = 0
        try:
            result = self._connection.call(
                "subscribe", {"stream": stream, "rate_hz": rate_hz}, None, self._pending
            )
        except LwrdError:
            self._connection.close()
            raise
        self.stream = str(result.get("stream"))
        self.rate_hz = float(result.get("rate_hz", rate_hz))
        self._closed = False

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return self

    def __next__(self) -> dict[str, Any]:
        while not self._closed:
            if self._pending:
                message = self._pending.pop(0)
            else:
                message = self._connection.read(time.monotonic() + self._connection.timeout)
            event = message.get("event")
            data = message.get("data")
            if event == "lagged" and isinstance(data, dict):
                self.lost += int(data.get("lost", 0))
            elif event in ("status", "record") and isinstance(data, dict):
                return data
            elif event is None:
                raise LwrdError("protocol", f"an answer on a subscription: {message}")
        raise StopIteration

    def close(self) -> None:
        """Ends the subscription (closes its connection; the daemon drops it)."""
        self._closed = True
        self._connection.close()

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Client:
    """A connection to a running ``lwrd`` daemon's control socket.

    Args:
        socket_path: the socket (default: :func:`default_socket_path`).
        timeout: the default timeout of every call [s], in (0, 3600].

    Raises:
        LwrdError: ``connection`` (the socket cannot be reached) or ``timeout``.

    Every method raises :class:`LwrdError`: the daemon's error (its ``code``, ``message``
    and ``field``), or ``timeout``, ``connection``, ``protocol``; a wait that does not
    reach its state raises ``faulted``, ``no_robot``, ``cancelled``, ``fell_back`` or
    ``timeout`` with the last status in ``status``. Arguments of the wrong kind raise
    ``TypeError``/``ValueError`` before anything is sent.
    """

    def __init__(
        self, socket_path: PathLike | None = None, timeout: float = DEFAULT_TIMEOUT
    ) -> None:
        self.socket_path = Path(socket_path) if socket_path is not None else default_socket_path()
        self.timeout = _seconds(timeout, "timeout")
        self._connection = _Connection(self.socket_path, self.timeout)

    def close(self) -> None:
        """Closes the connection."""
        self._connection.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def call(
        self,
        method: str,
        params: Mapping[str, Any] | None = None,
        timeout: float | None = None,
    ) -> dict[str, Any]:
        """Any request: ``method`` with ``params``; the answer's ``result``.

        Values with ``.tolist()`` in ``params`` are sent as lists.
        """
        sent = None if params is None else plain(params, "params")
        return self._connection.call(method, sent, timeout)

    def status(self, timeout: float | None = None) -> dict[str, Any]:
        """The status object: state, fault, FRI, last request, counters, timing, levels, q,
        trajectory, robot time."""
        return self.call("status", timeout=timeout)

    def engage(self, wait: bool = True, timeout: float = DEFAULT_WAIT) -> dict[str, Any]:
        """Asks for ``friStart``, the torque blended in, then hold (``Running``).

        With ``wait``, follows the status until ``Running`` (by way of ``Starting`` and
        ``Engaging``) and returns it; else returns the request's result (``state``,
        ``requested``).
        """
        result = self.call("engage")
        return (
            self._wait("engage", "Running", ("Starting", "Engaging"), timeout) if wait else result
        )

    def disengage(self, wait: bool = True, timeout: float = DEFAULT_WAIT) -> dict[str, Any]:
        """Blends the torque out and asks for ``friStop``; with ``wait``, until
        ``Monitoring``."""
        result = self.call("disengage")
        return self._wait("disengage", "Monitoring", ("Stopping",), timeout) if wait else result

    def recover(self, wait: bool = True, timeout: float = DEFAULT_WAIT) -> dict[str, Any]:
        """Leaves ``Faulted``; with ``wait``, until ``Monitoring``."""
        result = self.call("recover")
        return self._wait("recover", "Monitoring", (), timeout) if wait else result

    def fri_close(self, wait: bool = True, timeout: float = DEFAULT_WAIT) -> dict[str, Any]:
        """Asks the KRL program to close FRI and end (``friClose``; from ``Monitoring`` or
        ``Faulted``); with ``wait``, until the FRI session is over (``Waiting``)."""
        result = self.call("fri_close")
        return self._wait("fri_close", "Waiting", ("Closing",), timeout) if wait else result

    def upload(
        self,
        trajectory: TrajectoryLike | None = None,
        *,
        csv: str | None = None,
        timeout: float | None = None,
    ) -> dict[str, Any]:
        """Validates a trajectory on the daemon and keeps it: ``{"id", "summary"}``.

        ``trajectory``: a JSON document (a mapping; NumPy arrays inside are fine), a file
        path (``.csv`` as CSV, else JSON), or a table of rows ``t, q1..q7[, qd1..qd7[,
        qdd1..qdd7]]`` [s, rad, rad/s, rad/s²] (lists, or a NumPy array); or ``csv``, the
        CSV text. A refusal is ``invalid_trajectory`` with the ``field`` at fault
        (``params.csv`` for CSV, whose message names the line and column: ``line 4, column
        q5``); for a file, the message names it (``config/x.csv:4: column q5``).
        """
        params = upload_params(trajectory, csv)
        try:
            return self.call("upload", params, timeout)
        except LwrdError as e:
            if e.code != "invalid_trajectory" or not isinstance(trajectory, (str, os.PathLike)):
                raise
            raise LwrdError(e.code, in_file(trajectory, e.message), e.field, e.status) from None

    def start(
        self, id: int, blend: float | None = None, timeout: float | None = None
    ) -> dict[str, Any]:
        """Starts uploaded trajectory ``id`` (``Running`` only); ``blend`` [s] prepends an
        approach from the current desired values. ``{"id", "duration"}`` [s]."""
        params: dict[str, Any] = {"id": id}
        if blend is not None:
            params["blend"] = blend
        return self.call("start", params, timeout)

    def stop(self, timeout: float | None = None) -> dict[str, Any]:
        """Decelerates the trajectory to a hold: ``{"stopping_within"}`` [s]."""
        return self.call("stop", timeout=timeout)

    def hold(self, timeout: float | None = None) -> dict[str, Any]:
        """Freezes the desired values now (the trajectory is dropped): ``{"held": true}``."""
        return self.call("hold", timeout=timeout)

    def set_gains(
        self,
        levels: Sequence[Mapping[str, Any]],
        ramp: float | None = None,
        timeout: float | None = None,
    ) -> dict[str, Any]:
        """New gains, ramped in over ``ramp`` [s] (default ``socket.gain_ramp``).

        ``levels``: ``{"level": k (1-based), "stiffness": one value or one per axis
        [N/m, N·m/rad], "damping_ratio": one or one per axis}`` per level changed. A
        refusal is ``invalid_gains`` with the ``field`` at fault. The result has the
        ``ramp``, the new ``gains`` and the ``gain_check``.
        """
        params: dict[str, Any] = {"levels": list(levels)}
        if ramp is not None:
            params["ramp"] = ramp
        return self.call("set_gains", params, timeout)

    def teach(
        self,
        on: bool,
        ramp: float | None = None,
        record: bool = False,
        timeout: float | None = None,
    ) -> dict[str, Any]:
        """Teaching by hand (``Running`` only; see docs/teach.md).

        ``on=True`` ramps every level's stiffness to zero over ``ramp`` [s] (default 0.5,
        at most 10), damping, gravity compensation and the safety limits kept, so the arm
        can be guided by hand; with ``record``, the joint positions are sampled at 100 Hz.
        ``{"teaching": true, "ramp", "recording"}``.

        ``on=False`` holds the pose the arm is at and ramps the stiffness back in:
        ``{"teaching": false, "ramp"}``; after a recording also ``recorded`` (``samples``,
        ``duration``, ``stopped_at_limit``), ``trajectory`` (the joint-space document, which
        :meth:`upload` takes) and ``id`` (already uploaded: :meth:`start` replays it), or
        ``upload_error`` with ``id`` None where it did not validate.
        """
        if not isinstance(on, bool):
            raise TypeError(f"on: True or False, not {type(on).__name__}")
        if not isinstance(record, bool):
            raise TypeError(f"record: True or False, not {type(record).__name__}")
        params: dict[str, Any] = {"on": on}
        if ramp is not None:
            if isinstance(ramp, bool) or not isinstance(ramp, (int, float)):
                raise TypeError(f"ramp: a number of seconds, not {type(ramp).__name__}")
            params["ramp"] = ramp
        if record:
            params["record"] = True
        return self.call("teach", params, timeout)

    def record(
        self, enabled: bool, directory: PathLike | None = None, timeout: float | None = None
    ) -> dict[str, Any]:
        """Finishes the current MCAP file; with ``enabled``, starts a new one (in
        ``directory``, which then stays the directory: an absolute path).

        ``{"recording", "directory", "finished": [files] or None}``.
        """
        params: dict[str, Any] = {"enabled": bool(enabled)}
        if directory is not None:
            params["directory"] = os.fspath(directory)
        return self.call("record", params, timeout)

    def subscribe(self, stream: str, rate_hz: float, timeout: float | None = None) -> Subscription:
        """Streams ``"status"`` (0 < ``rate_hz`` ≤ 100) or ``"records"`` (≤ 1000) on a new
        connection; see :class:`Subscription`. ``timeout`` bounds each message's wait."""
        limit = self.timeout if timeout is None else _seconds(timeout, "timeout")
        return Subscription(self.socket_path, stream, rate_hz, limit)

    def wait_trajectory(self, timeout: float = DEFAULT_WAIT) -> dict[str, Any]:
        """Follows the status until the active trajectory has ended; returns that status.

        A trajectory just started is taken at the session's next measurement: "none is
        active" counts from two measurements after the first status read here.

        Raises:
            LwrdError: ``faulted`` (the fault named), ``fell_back`` (the session left
                ``Running``, or no trajectory is active), ``timeout``; with the status.
        """
        for s, taken, overdue in self._follow(timeout):
            state = s.get("state")
            given = s.get("trajectory")
            trajectory: dict[str, Any] = given if isinstance(given, dict) else {}
            fault = (s.get("fault") or {}).get("message")
            if fault:
                raise LwrdError(
                    "faulted", f"trajectory: the session faulted ({state}): {fault}", status=s
                )
            if state != "Running":
                raise LwrdError(
                    "fell_back", f"trajectory: the session is {state}, not Running", status=s
                )
            active = "id" in trajectory
            if not active and taken:
                raise LwrdError(
                    "fell_back", "trajectory: none is active (held, or never started)", status=s
                )
            if active and trajectory.get("ended"):
                return s
            if overdue:
                where = (
                    f"trajectory {trajectory['id']}: at {trajectory.get('time')} of "
                    f"{trajectory.get('duration')} s"
                    if active
                    else "no trajectory active yet"
                )
                raise LwrdError("timeout", f"not ended within {timeout:g} s ({where})", status=s)
        raise AssertionError("_follow ends only by the caller")

    def _wait(self, action: str, target: str, via: Sequence[str], timeout: float) -> dict[str, Any]:
        """Follows the status until the session is in ``target``, as ``lwrd ctl --wait``:
        once the request has been taken, a state that is neither ``target`` nor in ``via``
        means the session fell back."""
        for s, taken, overdue in self._follow(timeout):
            state = s.get("state")
            if state == target:
                return s
            fault = (s.get("fault") or {}).get("message")
            if state == "Waiting":
                raise LwrdError(
                    "no_robot", f"{action}: no robot (the session is Waiting){_why(s)}", status=s
                )
            if taken and fault:
                raise LwrdError(
                    "faulted", f"{action}: the session faulted ({state}): {fault}", status=s
                )
            if taken and state not in via:
                last = s.get("last_request") or {}
                code = "cancelled" if last.get("outcome") == "cancelled" else "fell_back"
                raise LwrdError(
                    code, f"{action}: the session went to {state}, not {target}{_why(s)}", status=s
                )
            if overdue:
                raise LwrdError(
                    "timeout",
                    f"{action}: {target} not reached within {timeout:g} s (state {state})",
                    status=s,
                )
        raise AssertionError("_follow ends only by the caller")

    def _follow(self, timeout: float) -> Iterator[tuple[dict[str, Any], bool, bool]]:
        """The status every :data:`POLL` s, with whether a request sent before the first
        read has been taken (the session takes it at its next measurement: two more
        answered than at the first read, ``counters.cycles``) and whether ``timeout`` [s]
        has passed; until the caller stops."""
        deadline = time.monotonic() + _seconds(timeout, "timeout")
        first: int | None = None
        while True:
            s = self.status()
            cycles = int((s.get("counters") or {}).get("cycles", 0))
            if first is None:
                first = cycles
            yield s, cycles >= first + 2, time.monotonic() > deadline
            time.sleep(POLL)


def _why(s: Mapping[str, Any]) -> str:
    """What became of the last session request, if it did not go through: ``" (cancelled:
    …)"`` with the session's reason, ``" (ignored in state …)"``; else nothing."""
    last = s.get("last_request") or {}
    outcome = last.get("outcome")
    if outcome == "cancelled":
        reason = (last.get("reason") or {}).get("message", "no reason given")
        return f" ({last.get('request')} cancelled: {reason})"
    if outcome == "ignored":
        return f" ({last.get('request')} ignored in state {last.get('state')})"
    return ""

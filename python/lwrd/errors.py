"""The one exception the client raises for whatever the daemon or the connection says."""

from __future__ import annotations

from typing import Any

#: The daemon's error codes (the control socket's stable strings, protocol version 1).
DAEMON_CODES = (
    "invalid_request",
    "line_too_long",
    "unsupported_version",
    "unknown_method",
    "invalid_params",
    "invalid_trajectory",
    "unknown_trajectory",
    "wrong_state",
    "invalid_gains",
    "recording_failed",
    "busy",
    "permission_denied",
)

#: The client's own codes: no answer in time, the connection could not be made or broke,
#: an answer that is not the protocol's, and why a wait did not reach its state (a fault,
#: no robot, a request the session cancelled, another state).
CLIENT_CODES = (
    "timeout",
    "connection",
    "protocol",
    "faulted",
    "no_robot",
    "cancelled",
    "fell_back",
)


class LwrdError(Exception):
    """An error from the daemon, the connection, or a wait.

    Attributes:
        code: one of :data:`DAEMON_CODES` (the daemon's answer) or :data:`CLIENT_CODES`.
        message: what was wrong, with the values.
        field: the path of the value at fault (``params.levels[1].stiffness``), or None.
        status: for a wait that failed, the last status the daemon reported; else None.
    """

    def __init__(
        self,
        code: str,
        message: str,
        field: str | None = None,
        status: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(code, message, field)
        self.code = code
        self.message = message
        self.field = field
        self.status = status

    def __str__(self) -> str:
        at = f" (at {self.field})" if self.field else ""
        return f"{self.code}: {self.message}{at}"

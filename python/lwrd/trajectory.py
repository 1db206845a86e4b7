"""Trajectories for ``upload``: from JSON documents, files, CSV text and tables of rows.

The daemon takes a trajectory as a JSON document (per level, or joint space with
``points``) or as joint-space CSV text, columns ``t,q1..q7[,qd1..qd7[,qdd1..qdd7]]`` in the
model's joint order [s, rad, rad/s, rad/s²]. Here a table of rows in those columns (a list
of lists, or anything with ``.tolist()`` such as a NumPy array) becomes the joint-space
document, and values with ``.tolist()`` anywhere in a document become plain lists, so
NumPy works without being required.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol, Union

#: Joints of the LWR IV+ (the columns of a row after ``t``).
JOINTS = 7


class SupportsToList(Protocol):
    """Anything with ``.tolist()``: a NumPy array, for one."""

    def tolist(self) -> Any: ...


#: A file's path.
PathLike = Union[str, "os.PathLike[str]"]

#: A trajectory as :meth:`lwrd.Client.upload` takes it: a JSON document, a file, or rows.
TrajectoryLike = Union[
    Mapping[str, Any], "os.PathLike[str]", str, Sequence[Sequence[float]], SupportsToList
]


def plain(value: Any, path: str = "trajectory") -> Any:
    """``value`` as plain JSON values: ``.tolist()`` applied, tuples as lists.

    ``path`` names ``value`` in the errors, and array elements are counted from 1, as the
    daemon counts them in every ``field``.

    Raises:
        ValueError: a number that is not finite (JSON has none), naming where.
        TypeError: a value JSON cannot carry, naming where.
    """
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        value = value.tolist()
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{path}: {value} is not a finite number")
        return value
    if isinstance(value, Mapping):
        return {str(k): plain(v, f"{path}.{k}") for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v, f"{path}[{k}]") for k, v in enumerate(value, 1)]
    raise TypeError(f"{path}: {type(value).__name__} is not a JSON value")


def columns(width: int) -> list[str]:
    """The names of a row's ``width`` columns, as a CSV header has them: ``t``, ``q1``..``q7``,
    then ``qd1``.. and ``qdd1``.. as far as ``width`` goes."""
    names = ["t"]
    for prefix in ("q", "qd", "qdd"):
        names += [f"{prefix}{k}" for k in range(1, JOINTS + 1)]
    return names[:width]


def rows_document(rows: Any) -> dict[str, Any]:
    """The joint-space document of a table of rows ``t, q1..q7[, qd1..qd7[, qdd1..qdd7]]``.

    Rows count from 1 and columns go by their CSV names, as the daemon names a CSV's cells:
    ``row 2, column q4``.

    Raises:
        ValueError: not a table of rows of 8, 15 or 22 numbers, all of one length (the row
            and its length named), or a value that is not finite (its row and column named).
    """
    table = rows.tolist() if hasattr(rows, "tolist") else rows
    if not isinstance(table, (list, tuple)) or not table:
        raise ValueError("rows: give a non-empty table of rows t, q1..q7[, qd1..qd7[, qdd1..qdd7]]")
    widths = (1 + JOINTS, 1 + 2 * JOINTS, 1 + 3 * JOINTS)
    points: list[dict[str, Any]] = []
    width = 0
    for k, given in enumerate(table, 1):
        row = given.tolist() if hasattr(given, "tolist") else given
        if isinstance(row, (list, tuple)):
            row = [v.tolist() if hasattr(v, "tolist") else v for v in row]
        if not isinstance(row, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in row
        ):
            raise ValueError(f"row {k}: a row is a list of numbers, not {given!r}")
        width = width or len(row)
        if len(row) not in widths or len(row) != width:
            raise ValueError(
                f"row {k}: {len(row)} values; every row has {width} "
                f"(row 1's) of 8 (t, q), 15 (t, q, qd) or 22 (t, q, qd, qdd)"
            )
        for name, v in zip(columns(len(row)), row):
            if not math.isfinite(v):
                raise ValueError(f"row {k}, column {name}: {v} is not a finite number")
        point: dict[str, Any] = {"t": row[0], "q": row[1 : 1 + JOINTS]}
        if len(row) >= widths[1]:
            point["qd"] = row[1 + JOINTS : 1 + 2 * JOINTS]
        if len(row) == widths[2]:
            point["qdd"] = row[1 + 2 * JOINTS :]
        points.append(point)
    return {"version": 1, "points": points}


def upload_params(trajectory: TrajectoryLike | None, csv: str | None) -> dict[str, Any]:
    """``upload``'s parameters from exactly one of ``trajectory`` and ``csv``.

    ``trajectory``: a mapping (the JSON document, sent as it is after :func:`plain`), a
    path (``str`` or ``os.PathLike``: a ``.csv`` file as CSV, any other as JSON, as
    ``lwrd ctl upload`` reads it), or a table of rows (:func:`rows_document`). ``csv``: CSV
    text.

    Raises:
        ValueError: neither or both given, a file that is not JSON, a malformed table.
        TypeError: a value JSON cannot carry.
        OSError: a file that cannot be read.
    """
    if (trajectory is None) == (csv is None):
        raise ValueError("upload: give exactly one of a trajectory and csv text")
    if csv is not None:
        if not isinstance(csv, str):
            raise TypeError(f"csv: the CSV text as a str, not {type(csv).__name__}")
        return {"csv": csv}
    if isinstance(trajectory, (str, os.PathLike)):
        path = Path(trajectory)
        text = path.read_text()
        if path.suffix == ".csv":
            return {"csv": text}
        try:
            return {"trajectory": json.loads(text)}
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: not JSON: {e}") from None
    if isinstance(trajectory, Mapping):
        return {"trajectory": plain(trajectory, "params.trajectory")}
    return {"trajectory": rows_document(trajectory)}


def in_file(path: PathLike, message: str) -> str:
    """A refusal's ``message`` naming the file the trajectory was read from, after its
    trajectory code: a CSV's ``line N`` becomes ``path:N``, as compilers and editors write a
    place in a file (``joint_limit: line 4, column q5: …`` becomes ``joint_limit:
    config/x.csv:4: column q5: …``); any other message gets ``path:`` (``code: path: …``)."""
    match = re.fullmatch(r"(?P<code>[a-z_]+: )?(?P<rest>.*)", message, re.DOTALL)
    assert match is not None  # .* matches anything
    code, rest = match["code"] or "", match["rest"]
    line = re.fullmatch(r"line (?P<line>\d+)(?:, |: )(?P<tail>.*)", rest, re.DOTALL)
    if line:
        return f"{code}{os.fspath(path)}:{line['line']}: {line['tail']}"
    return f"{code}{os.fspath(path)}: {rest}"

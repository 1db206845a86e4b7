#!/usr/bin/env python3
"""An experiment on a running lwrd: engage, record, upload a trajectory, run it, wait for its
end, stop recording, disengage.

    python3 python/examples/experiment.py --socket /run/lwrd/lwrd.sock \\
        --trajectory config/trajectory-joints.csv --record /var/lib/lwrd/run-1

Against the simulated robot: ``lwrd run --sim`` in another terminal first (from the
repository root: ``cargo run --release -- run --sim``). Needs only the ``lwrd`` package
(``pip install ./python``, or run from a checkout: the script finds ``python/`` itself).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

try:
    import lwrd
except ImportError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import lwrd

REPO = Path(__file__).resolve().parents[2]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--socket", type=Path, help="the control socket (default: as lwrd ctl finds it)"
    )
    parser.add_argument(
        "--trajectory",
        type=Path,
        default=REPO / "config" / "trajectory-joints.csv",
        help="a trajectory file: .csv (t,q1..q7) or JSON (default: %(default)s)",
    )
    parser.add_argument(
        "--blend", type=float, default=2.0, help="approach to its start [s] (default: %(default)s)"
    )
    parser.add_argument(
        "--record",
        type=Path,
        help="record into this directory (absolute; default: no new recording)",
    )
    parser.add_argument(
        "--timeout", type=float, default=120.0, help="longest wait for each step [s]"
    )
    args = parser.parse_args()

    with lwrd.Client(args.socket) as robot:
        print(f"state {robot.status()['state']}; engaging ...")
        robot.engage(wait=True, timeout=args.timeout)
        try:
            if args.record:
                robot.record(True, args.record.resolve())
            uploaded = robot.upload(args.trajectory)
            print(f"trajectory {uploaded['id']}: {uploaded['summary']['duration']} s")
            robot.start(uploaded["id"], blend=args.blend)
            end = robot.wait_trajectory(timeout=args.timeout)
            errors = ", ".join(f"level {lv['level']} {lv['error']:.2e}" for lv in end["levels"])
            print(f"done at robot time {end['time']:.3f} s; errors {errors}")
            if args.record:
                for f in robot.record(False)["finished"] or []:
                    print(f"recorded {f}")
        finally:
            robot.disengage(wait=True, timeout=args.timeout)
            print("disengaged")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except lwrd.LwrdError as e:
        print(f"experiment: {e}", file=sys.stderr)
        sys.exit(1)

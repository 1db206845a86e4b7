#!/usr/bin/env python3
"""Plots a recording of lwrd: each level's task error and the torque sent to each joint,
over robot time.

    python3 python/examples/plot_recording.py config/recordings/lwrd-0000.mcap --out run.png

Needs the ``plot`` extra (the recording reader's ``mcap`` and NumPy, and matplotlib):
``pip install './python[plot]'``. Without ``--out`` the figure opens in a window.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

try:
    import lwrd.recording
except ImportError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import lwrd.recording


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", type=Path, help="an lwrd .mcap file")
    parser.add_argument(
        "--out", type=Path, help="write the figure here (.png, .pdf, .svg) instead of showing it"
    )
    args = parser.parse_args()
    try:
        import matplotlib

        if args.out:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("plot_recording: needs matplotlib: pip install './python[plot]'", file=sys.stderr)
        return 1

    rec = lwrd.recording.load(args.recording, topics=["/task", "/joint_state"])
    task, joints = rec["/task"], rec["/joint_state"]
    fig, (errors, torques) = plt.subplots(2, 1, sharex=True, figsize=(10, 7))
    level = 0
    while f"levels[{level}].error_norm" in task:
        name = task[f"levels[{level}].name"][0]
        errors.semilogy(
            task.time, task[f"levels[{level}].error_norm"], label=f"{level + 1}: {name}"
        )
        level += 1
    errors.set_ylabel("task error norm [m or rad]")
    errors.legend()
    for k in range(joints["tau_commanded"].shape[1]):
        torques.plot(joints.time, joints["tau_commanded"][:, k], label=f"joint {k + 1}")
    torques.set_ylabel("addJntTrq [N·m]")
    torques.set_xlabel("robot time [s]")
    torques.legend(ncol=4)
    fig.suptitle(str(args.recording))
    fig.tight_layout()
    if args.out:
        fig.savefig(args.out)
        print(args.out)
    else:
        plt.show()
    return 0


if __name__ == "__main__":
    sys.exit(main())

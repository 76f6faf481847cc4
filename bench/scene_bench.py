"""foxglove_server's membrane scene: KinematicTree.link_poses and RobotScene.membrane.

The membrane is timed for poses whose spread moved (computed again) and whose swing alone
moved (its triangles kept).

Run: source scripts/env.sh && python bench/scene_bench.py [--repeats 2000] [--baseline REF]
Prints median and p99 per call; with --baseline, the same calls on a git ref's code
(checked out into a temporary worktree) in the same run, and the ratio.
"""

import argparse
import itertools
import json
import os
from pathlib import Path
import subprocess
import sys
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))
from baseline import worktree  # noqa: E402

POSITIONS = {'left_spread_servo': 0.7, 'right_spread_servo': 0.4, 'left_swing': 0.2,
             'right_swing': -0.1}


def measure(repeats: int) -> dict[str, list[float]]:
    """Median and p99 (ms) of each call, in this interpreter's flipper_control."""
    from flipper_control.robot.description import urdf_file
    from flipper_control.viewer.scene import RobotScene

    scene = RobotScene(urdf_file().read_text())
    # Each membrane call alternates two poses: its spreads differ, or only its swings.
    spread_moved = itertools.cycle([POSITIONS, {**POSITIONS, 'left_spread_servo': 0.8}])
    swing_moved = itertools.cycle([POSITIONS, {**POSITIONS, 'left_swing': 0.3}])
    calls = {'link_poses': lambda: scene.tree.link_poses(POSITIONS),
             'membrane, spread moved': lambda: scene.membrane(next(spread_moved), 1),
             'membrane, swing moved': lambda: scene.membrane(next(swing_moved), 1)}
    figures = {}
    for name, call in calls.items():
        call()
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            call()
            times.append((time.perf_counter() - start) * 1e3)
        figures[name] = [float(np.median(times)), float(np.percentile(times, 99))]
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=2000)
    parser.add_argument('--baseline', default='', help="git ref; '' = none")
    parser.add_argument('--json', action='store_true', help=argparse.SUPPRESS)   # a child's
    args = parser.parse_args()
    if args.json:
        print(json.dumps(measure(args.repeats)))
        return
    ours = measure(args.repeats)
    theirs = {}
    if args.baseline:
        with worktree(args.baseline) as tree:
            path = f'{tree}:{os.environ.get("PYTHONPATH", "")}'   # the ref's code first
            output = subprocess.run(
                [sys.executable, str(Path(__file__).resolve()), '--json', '--repeats',
                 str(args.repeats)], cwd=tree, capture_output=True, text=True, check=True,
                env={**os.environ, 'PYTHONPATH': path}).stdout
            theirs = json.loads(output)
    print(f'{"call":>22} {"median ms":>10} {"p99 ms":>8}' + (
        f' {"baseline median":>16} {"ratio":>6}' if theirs else ''))
    for name, (median, p99) in ours.items():
        line = f'{name:>22} {median:>10.3f} {p99:>8.3f}'
        if theirs:
            line += f' {theirs[name][0]:>16.3f} {median / theirs[name][0]:>6.2f}'
        print(line)


if __name__ == '__main__':
    main()

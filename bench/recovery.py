"""Recovery times of the supervised node set: stall noticed, Ctrl-C stop, SIGKILL clean-up.

Run: source scripts/env.sh && python bench/recovery.py [--runs 5]

Each run starts bringup on the mock (no recorder) in a ROS domain of its own, waits until
every node is heard, then measures one of:
- stall: SIGSTOP gait_phase -> bringup's "stalled" line (its liveness watch);
- sigint: SIGINT to bringup -> bringup exited (servos parked, every node stopped);
- sigkill: SIGKILL to bringup -> the last of its children gone (PR_SET_PDEATHSIG).
Prints the median and the maximum per measurement; docs/reliability.md records a run.
"""

import argparse
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
import conftest  # noqa: E402,F401  reserves a free ROS domain id and sets the environment
from test_supervision import _alive, _children  # noqa: E402


def _wait(condition, timeout: float, what: str) -> float:
    start = time.monotonic()
    while not condition():
        if time.monotonic() - start > timeout:
            raise TimeoutError(f'{what} not within {timeout:g} s')
        time.sleep(0.005)
    return time.monotonic()


def _start(folder: Path) -> tuple[subprocess.Popen, Path, dict[int, str]]:
    log = folder / 'bringup.log'
    process = subprocess.Popen([shutil.which('bringup'), '--link', str(folder / 'maestro'),
                                '--runs-dir', str(folder), '--no-record'],
                               stdout=log.open('w'), stderr=subprocess.STDOUT)
    _wait(lambda: _logged(folder, 'servo_driver', 'active: accepting flipper/command'), 60.0,
          'servo_driver active')
    _wait(lambda: _logged(folder, 'gait_phase', 'stroke 0: IDLE'), 30.0, 'gait_phase ticking')
    time.sleep(2.0)   # discovery: bringup's watch hears the 50 Hz topics well within this
    return process, log, _children(process.pid)


def _logged(folder: Path, node: str, text: str) -> bool:
    logs = list(folder.glob(f'run-*/logs/{node}.log'))
    return bool(logs) and text in logs[0].read_text()


def measure(kind: str, folder: Path) -> float:
    process, log, children = _start(folder)
    try:
        if kind == 'stall':
            gait = next(pid for pid, line in children.items() if 'gait_phase' in line)
            os.kill(gait, signal.SIGSTOP)
            start = time.monotonic()
            end = _wait(lambda: 'stalled' in log.read_text(), 10.0, 'the stall report')
        elif kind == 'sigint':
            process.send_signal(signal.SIGINT)
            start = time.monotonic()
            end = _wait(lambda: process.poll() is not None, 10.0, 'bringup exit')
        else:
            process.kill()
            start = time.monotonic()
            end = _wait(lambda: not any(_alive(pid) for pid in children), 10.0, 'children')
        return end - start
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            process.wait(10)
        for pid in children:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=5)
    args = parser.parse_args()
    print(f'{"measurement":<34} {"runs":>4} {"median (s)":>10} {"max (s)":>8}')
    for kind, label in (('stall', 'SIGSTOP gait_phase -> reported'),
                        ('sigint', 'SIGINT bringup -> all stopped'),
                        ('sigkill', 'SIGKILL bringup -> children gone')):
        times = []
        for _ in range(args.runs):
            with tempfile.TemporaryDirectory(prefix='recovery_') as folder:
                times.append(measure(kind, Path(folder)))
        print(f'{label:<34} {args.runs:>4} {np.median(times):>10.3f} {max(times):>8.3f}',
              flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""CPU of the in-process test rig: bringup's set built in this process, idle, in % of a core.

Run: source scripts/env.sh && python bench/rig_cpu.py [--seconds 8]
Builds mock, servo_driver, gait_phase and estimator with test/inprocess.py (each node on an
executor thread of its own), waits 3 s, then prints this process's CPU time over the window.
"""

import argparse
import os
from pathlib import Path
import random
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(102, 200)))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
from inprocess import close_graph, open_graph  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=8.0)
    args = parser.parse_args()
    graph = open_graph()
    with tempfile.TemporaryDirectory() as folder:
        try:
            graph.start_set(Path(folder), '--link', str(Path(folder) / 'maestro'), '--no-record',
                            '--no-foxglove')
            time.sleep(3.0)   # start-up done: measure the steady state
            cpu, wall = time.process_time(), time.monotonic()
            time.sleep(args.seconds)
            share = (time.process_time() - cpu) / (time.monotonic() - wall)
        finally:
            close_graph(graph)
    print(f'in-process set, idle: {100 * share:.0f}% of a core over {args.seconds:g} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())

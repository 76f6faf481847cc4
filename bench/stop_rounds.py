"""Stop the robot side's node processes with each stop signal while messages flow, N rounds.

Run: source scripts/env.sh && python bench/stop_rounds.py [--rounds 20]
Each round starts mock_hardware, servo_driver, gait_phase, estimator and recorder as
processes, waits for estimates and joint states, signals them all and waits for each exit
(SIGINT, SIGTERM and SIGHUP in turn: flipper_control/stop_signals.py). Prints the failures
(an exit code other than 0, a traceback, a teardown past its bound) and the stop times:
median, p99 and max.
"""

import argparse
import os
from pathlib import Path
import random
import sys
import tempfile

import numpy as np
import rclpy

from flipper_control.stop_signals import STOP_SIGNALS

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from stop_rounds import stop_round, TrafficWatch  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rounds', type=int, default=20)
    args = parser.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(102, 200)))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    rclpy.init()
    node = rclpy.create_node('stop_rounds_bench')
    watch = TrafficWatch(node)
    failures, stop_times = [], []
    with tempfile.TemporaryDirectory() as folder:
        for round_number in range(args.rounds):
            stop_signal = STOP_SIGNALS[round_number % len(STOP_SIGNALS)]
            failed, times = stop_round(watch, Path(folder), round_number, [stop_signal])
            failures += failed
            stop_times += times
    node.destroy_node()
    rclpy.shutdown()
    times_ms = np.array(stop_times) * 1e3
    print(f'{args.rounds} rounds, {len(times_ms)} node stops, {len(failures)} failures')
    print(f'stop time (signal to exit, ms): median {np.median(times_ms):.0f}, '
          f'p99 {np.percentile(times_ms, 99):.0f}, max {times_ms.max():.0f}')
    for failure in failures:
        print(failure)
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main())

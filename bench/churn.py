"""Participants joining and leaving during a swim: watchdog trips and command gaps.

Run: source scripts/env.sh && python bench/churn.py [--seconds 60] [--period 1.0]
     [--modes SYNCHRONOUS ASYNCHRONOUS default]
For each Fast DDS publication mode (RMW_FASTRTPS_PUBLICATION_MODE, given to every process
of the set; `default`: none given, each node's own choice, dds.configure_dds) in one run:
bringup (mock, driver, gait, estimator; no recorder, no live view) on a domain of its own,
a continuous swim (flipper/start), and a child process that creates and destroys a bare
rclpy participant every --period s, as an operator's `flipperctl status` does. An observer
(its own process, joined before the churn starts) times gait_phase's flipper/command by
header stamp and reads the driver's `watchdog_trips` from /diagnostics. Prints per mode:
participants created, watchdog trips, the largest and p99 gap between commands (the gait's
period is 20 ms).
"""

import argparse
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

CHURN = """
import sys, time, rclpy
from rclpy.context import Context
period, end, made = float(sys.argv[1]), time.monotonic() + float(sys.argv[2]), 0
while time.monotonic() < end:
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('churn', context=context)
    time.sleep(period / 2)   # a status query's lifetime
    node.destroy_node()
    rclpy.shutdown(context=context)
    made += 1
    time.sleep(period / 2)
print(made)
"""

OBSERVER = """
import json, sys, time, rclpy
from diagnostic_msgs.msg import DiagnosticArray
from flipper_interfaces_msgs.msg import FlipperCommand
rclpy.init()
node = rclpy.create_node('churn_observer')
stamps, trips = [], {}
node.create_subscription(FlipperCommand, 'flipper/command', lambda m: stamps.append(
    m.header.stamp.sec + m.header.stamp.nanosec * 1e-9), 1000)
def on_diagnostics(message):
    for status in message.status:
        for kv in status.values:
            if kv.key == 'watchdog_trips':
                trips.setdefault('first', int(kv.value))
                trips['last'] = int(kv.value)
node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
end = time.monotonic() + float(sys.argv[1])
print('ready', flush=True)
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps({'stamps': stamps, 'trips': trips.get('last', 0) - trips.get('first', 0)}))
"""


def _run_mode(mode: str, seconds: float, period: float, folder: Path) -> dict:
    env = {**os.environ, 'RMW_FASTRTPS_PUBLICATION_MODE': mode,
           'ROS_DOMAIN_ID': str(150 + os.getpid() % 50),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    if mode == 'default':
        del env['RMW_FASTRTPS_PUBLICATION_MODE']
    bringup = subprocess.Popen(['bringup', '--no-record', '--no-foxglove', '--link',
                                str(folder / 'maestro'), '--runs-dir', str(folder)],
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True)
    try:
        for line in bringup.stdout:   # bringup says when it has heard every node
            if 'all nodes up' in line:
                break
        subprocess.run(['flipperctl', '--timeout', '30', 'start'], env=env, check=True,
                       capture_output=True)
        observer = subprocess.Popen([sys.executable, '-c', OBSERVER, str(seconds + 2.0)],
                                    env=env, stdout=subprocess.PIPE, text=True)
        assert observer.stdout.readline().strip() == 'ready'
        time.sleep(1.0)   # the observer matched; then the churn starts
        churn = subprocess.run([sys.executable, '-c', CHURN, str(period), str(seconds)],
                               env=env, capture_output=True, text=True, check=True)
        observed = json.loads(observer.communicate(timeout=30)[0].strip().splitlines()[-1])
    finally:
        bringup.send_signal(signal.SIGINT)
        bringup.wait(30)
    stamps = sorted(observed['stamps'])
    gaps = sorted(b - a for a, b in zip(stamps, stamps[1:]))
    return {'participants': int(churn.stdout.strip()), 'trips': observed['trips'],
            'commands': len(stamps), 'max_gap_ms': gaps[-1] * 1e3 if gaps else float('nan'),
            'p99_gap_ms': gaps[int(len(gaps) * 0.99)] * 1e3 if gaps else float('nan')}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--period', type=float, default=1.0)
    parser.add_argument('--modes', nargs='+', default=['SYNCHRONOUS', 'ASYNCHRONOUS'])
    args = parser.parse_args()
    results = {}
    for mode in args.modes:
        with tempfile.TemporaryDirectory() as folder:
            results[mode] = _run_mode(mode, args.seconds, args.period, Path(folder))
        print(f'{mode}: {results[mode]}', flush=True)
    print(f'{"mode":<14} {"participants":>12} {"trips":>6} {"commands":>9} '
          f'{"max gap (ms)":>13} {"p99 gap (ms)":>13}')
    for mode, r in results.items():
        print(f'{mode:<14} {r["participants"]:>12} {r["trips"]:>6} {r["commands"]:>9} '
              f'{r["max_gap_ms"]:>13.1f} {r["p99_gap_ms"]:>13.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

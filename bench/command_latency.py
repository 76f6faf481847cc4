"""FlipperCommand publish -> Maestro frame received by the mock, across processes.

Run: source scripts/env.sh && python bench/command_latency.py [--seconds 20]
    [--rates 100] [--feedback-rates 50] [--reply-latency-ms 0 2] [--stress 0 2]
    [--baseline REF] [--realtime PRIO]

This process publishes commands and serves the mock Maestro on a pty (MockServer: replies
leave after the device's reply latency, as a Mini Maestro over USB answers). servo_driver
runs as its own OS process in between. Both ends stamp with CLOCK_MONOTONIC, which is
system-wide. Each command carries a unique left swing angle, so each received frame is
matched to the command that caused it. `--baseline REF` runs the driver of that git commit
(checked out into a temporary worktree) in the same run; `--stress N` runs N CPU-bound
processes meanwhile. The driver's CPU (user + system, % of one core) is read from /proc.
"""

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from baseline import stress, worktree  # noqa: E402

from flipper_control.hardware.calibration import load_calibration
from flipper_control.hardware.mock_device import MockMaestro
from flipper_control.hardware.mock_server import MockServer
from flipper_control.hardware.protocol import Command
from flipper_control.hardware.pty_port import PtyPort
from flipper_control.hardware.realtime import make_process_realtime

ROOT = Path(__file__).resolve().parents[1]
CODES = 1500   # distinct swing targets cycled through
BASELINE_REF = 'b6d7def'   # the first round's driver: feedback on the executor
LOG = open(os.environ.get('FLIPPER_BENCH_LOG', os.devnull), 'w')   # the drivers' output


def swing_for(index: int, joint) -> float:
    span = joint.angle_max_rad - joint.angle_min_rad
    return joint.angle_min_rad + span * (0.1 + 0.8 * (index % CODES) / CODES)


def normal_scheduling() -> None:
    """In a child: drop the measuring process's SCHED_FIFO (children compete normally)."""
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def run_rate(publisher, rate: float, seconds: float, device, lock, joint) -> dict:
    from flipper_interfaces_msgs.msg import FlipperCommand

    code_of = {joint.to_target(swing_for(i, joint)): i for i in range(CODES)}
    with lock:
        device.received.clear()
    sent: dict[int, float] = {}
    count = int(rate * seconds)
    period = 1.0 / rate
    start = time.monotonic()
    for index in range(count):
        while time.monotonic() < start + index * period:
            time.sleep(min(0.0005, max(0.0, start + index * period - time.monotonic())))
        message = FlipperCommand()
        message.left.spread_angle = message.right.spread_angle = 1.0
        message.left.swing_angle = swing_for(index, joint)
        sent[index] = time.monotonic()
        publisher.publish(message)
    time.sleep(0.5)
    with lock:
        frames = [r for r in device.received if r.frame.command == Command.SET_MULTIPLE_TARGETS]
    latencies, seen = [], set()
    for received in frames:
        code = code_of.get(received.frame.values[1])
        if code is None:
            continue
        # the newest command with this code sent before the frame arrived
        candidates = [i for i in range(code, count, CODES) if sent[i] <= received.stamp]
        if candidates and candidates[-1] not in seen:
            seen.add(candidates[-1])
            latencies.append(received.stamp - sent[candidates[-1]])
    latencies = np.array(latencies or [np.nan]) * 1e3
    return {'sent': count, 'lost': count - len(seen), 'p50': np.median(latencies),
            'p99': np.percentile(latencies, 99), 'max': latencies.max()}


class Device:
    """The mock Maestro on a pty, served in this process."""

    def __init__(self) -> None:
        self.link = Path(tempfile.mkdtemp()) / 'maestro'
        self.port = PtyPort(str(self.link))
        self.port.open()
        self.device, self.lock = MockMaestro(), threading.Lock()
        self.server = MockServer(self.device, self.port, self.lock)
        self.server.start()

    def close(self) -> None:
        self.server.stop()
        self.port.close()


def start_driver(tree: Path | None, link: Path, feedback_rate: float,
                 realtime: int) -> subprocess.Popen:
    params = [f'port:={link}', 'autostart:=true', 'require_estop_lock:=false',
              f'feedback_rate:={feedback_rate:.1f}',
              'command_timeout_s:=1.0']
    env = dict(os.environ)
    if tree is None:
        command = ['servo_driver']
        params.append(f'realtime_priority:={realtime}')
    else:   # the baseline's own node code, with this install's interface package
        command = [sys.executable, '-m', 'flipper_control.nodes.servo_driver']
        env['PYTHONPATH'] = f'{tree}:{env.get("PYTHONPATH", "")}'
    args = [arg for param in params for arg in ('-p', param)]
    return subprocess.Popen([*command, '--ros-args', *args], env=env, cwd=tree or ROOT,
                            stdout=LOG, stderr=subprocess.STDOUT, preexec_fn=normal_scheduling)


def wait_ready(node, publisher, device: Device) -> None:
    from flipper_interfaces_msgs.msg import FlipperCommand

    deadline = time.monotonic() + 30
    with device.lock:
        device.device.received.clear()
    while node.count_subscribers('flipper/command') == 0 or not any(
            r.frame.command == Command.SET_MULTIPLE_TARGETS for r in device.device.received):
        publisher.publish(FlipperCommand())
        time.sleep(0.1)
        if time.monotonic() > deadline:
            sys.exit('servo_driver did not come up')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--rates', type=float, nargs='+', default=[100.0])
    parser.add_argument('--feedback-rates', type=float, nargs='+', default=[50.0])
    parser.add_argument('--reply-latency-ms', type=float, nargs='+', default=[0.0, 2.0])
    parser.add_argument('--stress', type=int, nargs='+', default=[0, 2])
    parser.add_argument('--baseline', default=BASELINE_REF,
                        help='git ref of the driver to compare with; "" = none')
    parser.add_argument('--realtime', type=int, nargs='+', default=[0],
                        help='realtime_priority values of the new driver (0 = off)')
    parser.add_argument('--measure-priority', type=int, default=80,
                        help='SCHED_FIFO priority of this (measuring) process, so that under '
                             '--stress the publisher and the mock are not what is measured; '
                             '0 = off')
    args = parser.parse_args()
    measuring = make_process_realtime(args.measure_priority) if args.measure_priority else 'off'
    import rclpy

    from flipper_interfaces_msgs.msg import FlipperCommand

    os.environ.setdefault('ROS_DOMAIN_ID', '77')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    joint = load_calibration(ROOT / 'config' / 'calibration.yaml').joints['left_swing']
    device = Device()
    rclpy.init()
    node = rclpy.create_node('latency_bench')
    publisher = node.create_publisher(FlipperCommand, 'flipper/command', 10)
    print(f'command -> mock frame latency, {args.seconds:g} s per row; driver CPU in % of one '
          f'core (user + system); baseline = {args.baseline or "none"}; measuring process '
          f'SCHED_FIFO {args.measure_priority if measuring is None else measuring}')
    print(f'  {"driver":>12} {"stress":>6} {"reply ms":>8} {"fb Hz":>5} {"rate":>5} '
          f'{"sent":>6} {"lost":>5} {"p50 ms":>7} {"p99 ms":>7} {"max ms":>8} {"cpu %":>6}')
    drivers = [('new', None, prio) for prio in args.realtime]
    try:
        with worktree(args.baseline) as tree:
            if tree is not None:
                drivers.insert(0, ('baseline', tree, 0))
            for count in args.stress:
                with stress(count, normal_scheduling):
                    for label, tree_dir, prio in drivers:
                        name = label if not prio else f'new fifo{prio}'
                        run_driver(node, publisher, device, joint, args, name, tree_dir, prio,
                                   count)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        device.close()


def run_driver(node, publisher, device: Device, joint, args, name: str, tree, prio: int,
               stress_count: int) -> None:
    for feedback in args.feedback_rates:
        driver = start_driver(tree, device.link, feedback, prio)
        try:
            device.device.reply_latency_s = 0.0
            wait_ready(node, publisher, device)
            run_rate(publisher, 50.0, 2.0, device.device, device.lock, joint)   # warm-up
            for latency_ms in args.reply_latency_ms:
                device.device.reply_latency_s = latency_ms * 1e-3
                for rate in args.rates:
                    cpu_start, wall_start = cpu_seconds(driver.pid), time.monotonic()
                    r = run_rate(publisher, rate, args.seconds, device.device, device.lock,
                                 joint)
                    cpu = (cpu_seconds(driver.pid) - cpu_start) / (
                        time.monotonic() - wall_start) * 100
                    print(f'  {name:>12} {stress_count:>6} {latency_ms:>8g} {feedback:>5g} '
                          f'{rate:>5g} {r["sent"]:>6} {r["lost"]:>5} {r["p50"]:>7.3f} '
                          f'{r["p99"]:>7.3f} {r["max"]:>8.3f} {cpu:>6.1f}', flush=True)
        finally:
            driver.send_signal(signal.SIGINT)
            try:
                driver.wait(10)
            except subprocess.TimeoutExpired:
                driver.kill()


if __name__ == '__main__':
    main()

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
import itertools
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
from flipper_control.hardware.realtime import make_process_realtime, normal_scheduling

ROOT = Path(__file__).resolve().parents[1]
CODES = 1500   # distinct swing targets cycled through
BASELINE_REF = 'b6d7def'   # the first round's driver: feedback on the executor
TICK = os.sysconf('SC_CLK_TCK')
LOG = open(os.environ.get('FLIPPER_BENCH_LOG', os.devnull), 'w')   # the drivers' output


def swing_for(index: int, joint) -> float:
    span = joint.angle_max_rad - joint.angle_min_rad
    return joint.angle_min_rad + span * (0.1 + 0.8 * (index % CODES) / CODES)


def steal_ticks() -> int:
    """CPU time the hypervisor gave to others (/proc/stat steal, all CPUs, in ticks)."""
    return int(Path('/proc/stat').read_text().split()[8])


def cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def run_rate(publisher, rate: float, seconds: float, wire, joint,
             during=None) -> dict:
    """Publish at rate for seconds; match each frame at the wire to its command.

    during(): called once a quarter into the run (the relay's silent window starts there).
    """
    from flipper_interfaces_msgs.msg import FlipperCommand

    code_of = {joint.to_target(swing_for(i, joint)): i for i in range(CODES)}
    wire.clear()
    sent: dict[int, float] = {}
    count = int(rate * seconds)
    period = 1.0 / rate
    start = time.monotonic()
    for index in range(count):
        while time.monotonic() < start + index * period:
            time.sleep(min(0.0005, max(0.0, start + index * period - time.monotonic())))
        if during is not None and index == count // 4:
            during()
        message = FlipperCommand()
        message.left.spread_angle = message.right.spread_angle = 1.0
        message.left.swing_angle = swing_for(index, joint)
        sent[index] = time.monotonic()
        publisher.publish(message)
    time.sleep(0.5)
    latencies, seen = [], set()
    for stamp, left_swing in wire.frames():
        code = code_of.get(left_swing)
        if code is None:
            continue
        # the newest command with this code sent before the frame arrived
        candidates = [i for i in range(code, count, CODES) if sent[i] <= stamp]
        if candidates and candidates[-1] not in seen:
            seen.add(candidates[-1])
            latencies.append(stamp - sent[candidates[-1]])
    latencies = np.array(latencies or [np.nan]) * 1e3
    return {'sent': count, 'lost': count - len(seen), 'p50': np.median(latencies),
            'p99': np.percentile(latencies, 99), 'max': latencies.max()}


class Device:
    """The mock Maestro on a pty, served in this process; frames timed as the mock reads them."""

    def __init__(self) -> None:
        self.link = Path(tempfile.mkdtemp()) / 'maestro'
        self.port = PtyPort(str(self.link))
        self.port.open()
        self.device, self.lock = MockMaestro(), threading.Lock()
        self.server = MockServer(self.device, self.port, self.lock)
        self.server.start()

    def clear(self) -> None:
        with self.lock:
            self.device.received.clear()

    def frames(self) -> list[tuple[float, int]]:
        """(arrival s, left swing target) of each Set Multiple Targets frame since clear()."""
        with self.lock:
            return [(r.stamp, r.frame.values[1]) for r in self.device.received
                    if r.frame.command == Command.SET_MULTIPLE_TARGETS]

    def close(self) -> None:
        self.server.stop()
        self.port.close()


class Relay:
    """The probe at the wire: bench/wire_relay.py, a process between driver and device.

    It delays the device's replies, can make the device silent, and times each target frame.
    """

    def __init__(self, device: Device, reply_delay_ms: float, silent_s: float) -> None:
        self.link = device.link.with_name('relay')
        self.process = subprocess.Popen(
            [sys.executable, str(ROOT / 'bench' / 'wire_relay.py'), str(device.link),
             str(self.link), '--reply-delay-ms', str(reply_delay_ms), '--silent-s',
             str(silent_s)], stdout=subprocess.PIPE, text=True)
        self._frames: list[tuple[float, int]] = []
        self._lock = threading.Lock()
        threading.Thread(target=self._read, daemon=True).start()
        deadline = time.monotonic() + 10
        while not self.link.exists():
            if time.monotonic() > deadline or self.process.poll() is not None:
                sys.exit('the wire relay did not start')
            time.sleep(0.01)

    def _read(self) -> None:
        for line in self.process.stdout:
            stamp_ns, _first, *targets = map(int, line.split())
            with self._lock:
                self._frames.append((stamp_ns * 1e-9, targets[1]))

    def clear(self) -> None:
        with self._lock:
            self._frames.clear()

    def frames(self) -> list[tuple[float, int]]:
        with self._lock:
            return list(self._frames)

    def silence(self) -> None:
        """Make the device stop answering for the relay's --silent-s."""
        self.process.send_signal(signal.SIGUSR1)

    def close(self) -> None:
        self.process.terminate()
        self.process.wait(10)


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


def wait_ready(node, publisher, wire) -> None:
    from flipper_interfaces_msgs.msg import FlipperCommand

    deadline = time.monotonic() + 30
    wire.clear()
    while node.count_subscribers('flipper/command') == 0 or not wire.frames():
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
    parser.add_argument('--relay', action='store_true',
                        help='time frames at a relay pty process between the driver and the '
                             'device (bench/wire_relay.py), which delays the replies')
    parser.add_argument('--silent-s', type=float, default=0.0,
                        help='with --relay, also a row per latency in which the device is '
                             'silent this long, from a quarter into the run; 0 = none')
    parser.add_argument('--repeat', type=int, default=1,
                        help='runs of each row, the drivers in turn (baseline, new, ...)')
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
    probe = 'a relay pty process' if args.relay else 'the mock'
    print(f'command -> frame latency at {probe}, {args.seconds:g} s per row; driver CPU in % of '
          f'one core (user + system); baseline = {args.baseline or "none"}; measuring process '
          f'SCHED_FIFO {args.measure_priority if measuring is None else measuring}')
    print(f'  {"driver":>12} {"stress":>6} {"reply ms":>8} {"silent s":>8} {"fb Hz":>5} '
          f'{"rate":>5} '
          f'{"sent":>6} {"lost":>5} {"p50 ms":>7} {"p99 ms":>7} {"max ms":>8} {"cpu %":>6} '
          f'{"steal %":>7}')
    drivers = [('new', None, prio) for prio in args.realtime]
    try:
        with worktree(args.baseline) as tree:
            if tree is not None:
                drivers.insert(0, ('baseline', tree, 0))
            for count in args.stress:
                with stress(count, normal_scheduling):   # each repeat: every driver in turn
                    for _, (label, tree_dir, prio) in itertools.product(range(args.repeat),
                                                                        drivers):
                        name = label if not prio else f'new fifo{prio}'
                        run_driver(node, publisher, device, joint, args, name, tree_dir, prio,
                                   count)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        device.close()


def run_driver(node, publisher, device: Device, joint, args, name: str, tree, prio: int,
               stress_count: int) -> None:
    """Each feedback rate and reply latency: a driver (and with --relay a relay) of its own."""
    silences = [0.0] + ([args.silent_s] if args.relay and args.silent_s else [])
    for feedback in args.feedback_rates:
        for latency_ms in args.reply_latency_ms:
            relay = Relay(device, latency_ms, args.silent_s) if args.relay else None
            device.device.reply_latency_s = 0.0 if relay else latency_ms * 1e-3
            wire = relay or device
            driver = start_driver(tree, relay.link if relay else device.link, feedback, prio)
            try:
                wait_ready(node, publisher, wire)
                run_rate(publisher, 50.0, 2.0, wire, joint)   # warm-up
                for rate, silent in itertools.product(args.rates, silences):
                    cpu_start, steal_start = cpu_seconds(driver.pid), steal_ticks()
                    wall_start = time.monotonic()
                    r = run_rate(publisher, rate, args.seconds, wire, joint,
                                 relay.silence if silent else None)
                    wall = time.monotonic() - wall_start
                    cpu = (cpu_seconds(driver.pid) - cpu_start) / wall * 100
                    steal = (steal_ticks() - steal_start) / TICK / wall / os.cpu_count() * 100
                    print(f'  {name:>12} {stress_count:>6} {latency_ms:>8g} {silent:>8g} '
                          f'{feedback:>5g} {rate:>5g} {r["sent"]:>6} {r["lost"]:>5} '
                          f'{r["p50"]:>7.3f} {r["p99"]:>7.3f} {r["max"]:>8.3f} {cpu:>6.1f} '
                          f'{steal:>7.1f}', flush=True)
            finally:
                driver.send_signal(signal.SIGINT)
                try:
                    driver.wait(10)
                except subprocess.TimeoutExpired:
                    driver.kill()
                if relay:
                    relay.close()


if __name__ == '__main__':
    try:
        main()
    except KeyboardInterrupt:   # the drivers and the relay are stopped by the finally blocks
        sys.exit('command_latency: interrupted')

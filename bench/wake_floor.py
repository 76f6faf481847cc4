"""What a 50 Hz wake-up costs on this host before any work: the floor under every node.

Run: source scripts/env.sh && python bench/wake_floor.py [--seconds 10] [--rounds 3]
Each case runs in a fresh process for --seconds, in turn, --rounds times (interleaved, so
a change of the host's speed falls on all of them), and prints its CPU (user + system of
the whole process, % of one core) and per wake-up (us), medians over the rounds:
- thread: a Python thread waiting on a threading.Event with a 20 ms timeout (the
  monotonic lanes of gait_phase and foxglove_server);
- thread + idle node: the same beside an rclpy node that does nothing (its DDS threads);
- lane: a nodes/common.Lane (its thread and rcl wait set) taking 50 FlipperCommands a
  second from a publisher in another process, its callback doing nothing: servo_driver's
  command path without the driver (the lane thread's CPU alone);
- reference: bench/reference_node.py, the CPU unit of bench/cpu_budget.py (a 50 Hz rclpy
  timer publishing a Float64 on the SingleThreadedExecutor).
"""

import argparse
import os
from pathlib import Path
import signal
import statistics
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]
RATE_HZ = 50.0
CASES = ('thread', 'thread + idle node', 'lane', 'reference')


def _child(case: str, seconds: float) -> None:
    """Run one case in this process and print its CPU seconds."""
    import threading
    import time

    if case == 'reference':
        sys.argv = [sys.argv[0]]
        runner = subprocess.Popen([sys.executable, str(ROOT / 'bench' / 'reference_node.py')])
        time.sleep(2.0)   # its imports and DDS start
        stat = Path(f'/proc/{runner.pid}/stat')
        before = _ticks(stat)
        time.sleep(seconds)
        print((_ticks(stat) - before) / os.sysconf('SC_CLK_TCK'))
        runner.send_signal(signal.SIGINT)
        runner.wait(10)
        return
    if case == 'lane':
        return _lane(seconds)
    if case == 'thread + idle node':
        import rclpy
        rclpy.init()
        node = rclpy.create_node('wake_floor_idle')   # noqa: F841 - its DDS threads run
        time.sleep(2.0)
    wake = threading.Event()
    start_cpu = time.process_time()
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        wake.wait(1.0 / RATE_HZ)
    print(time.process_time() - start_cpu)


def _lane(seconds: float) -> None:
    """Print the CPU seconds of a lane's thread taking seconds of 50 Hz commands."""
    import time

    import rclpy
    from rclpy.node import Node

    from flipper_control.nodes.common import Lane
    from flipper_interfaces_msgs.msg import FlipperCommand

    rclpy.init()
    lane = Lane(Node('wake_floor_lane'), 'floor')
    lane.subscribe(FlipperCommand, 'wake_floor', lambda _: None, 10)
    lane.start()
    publisher = subprocess.Popen([sys.executable, __file__, '--case', 'publisher',
                                  '--seconds', str(seconds + 4.0)])
    time.sleep(2.0)   # matched, publishing
    stat = Path(f'/proc/self/task/{lane._thread.native_id}/stat')
    before = _ticks(stat)
    time.sleep(seconds)
    print((_ticks(stat) - before) / os.sysconf('SC_CLK_TCK'))
    publisher.wait(30)
    lane.close()
    rclpy.shutdown()


def _publish(seconds: float) -> None:
    """Publish a FlipperCommand 50 times a second for seconds (the lane's feed)."""
    import time

    import rclpy

    from flipper_interfaces_msgs.msg import FlipperCommand

    rclpy.init()
    publisher = rclpy.create_node('wake_floor_feed').create_publisher(
        FlipperCommand, 'wake_floor', 10)
    message, end = FlipperCommand(), time.monotonic() + seconds
    while time.monotonic() < end:
        publisher.publish(message)
        time.sleep(1.0 / RATE_HZ)
    rclpy.shutdown()


def _ticks(stat: Path) -> int:
    fields = stat.read_text().rsplit(')', 1)[1].split()
    return int(fields[11]) + int(fields[12])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--case', help=argparse.SUPPRESS)   # a child's case
    args = parser.parse_args()
    if args.case == 'publisher':
        return _publish(args.seconds)
    if args.case:
        return _child(args.case, args.seconds)
    os.environ.setdefault('ROS_DOMAIN_ID', '96')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    cpu: dict[str, list[float]] = {case: [] for case in CASES}
    for _ in range(args.rounds):
        for case in CASES:
            out = subprocess.run([sys.executable, __file__, '--case', case, '--seconds',
                                  str(args.seconds)], capture_output=True, text=True,
                                 check=True).stdout
            cpu[case].append(float(out.split()[-1]) / args.seconds * 100)
    print(f'{RATE_HZ:g} Hz wake-ups, {args.seconds:g} s a case, {args.rounds} rounds '
          '(medians; % of one core)')
    print(f'  {"case":>20} {"cpu %":>6} {"us a wake-up":>13}   rounds')
    for case, values in cpu.items():
        median = statistics.median(values)
        print(f'  {case:>20} {median:>6.2f} {median / 100 / RATE_HZ * 1e6:>13.0f}   '
              + ', '.join(f'{v:.2f}' for v in values))


if __name__ == '__main__':
    main()

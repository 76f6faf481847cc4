"""foxglove_server at 50 Hz: its CPU, and the latency it adds over a direct ROS subscriber.

Run: source scripts/env.sh && python bench/foxglove_bench.py [--seconds 20] [--rate 50]
     [--forward-periods 0.02,0.05]
This process publishes joint_states and flipper/estimate at --rate with the wall clock in
their header stamps. foxglove_server forwards them (raw CDR) and builds the membrane from
the joints; Foxglove's own client (test/foxglove_client, Node.js) decodes them. A plain ROS
subscriber in its own process is the baseline: latency = receive wall time - stamp, for
both in the same run. CPU of foxglove_server (user + system, % of one core) with no client
and with the client subscribed; a server per forward_period_s in turn.
"""

import argparse
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import rclpy

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from foxglove_peer import FoxgloveClient  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from flipper_control.hardware.calibration import JOINTS  # noqa: E402
from flipper_interfaces_msgs.msg import FlipperEstimate  # noqa: E402

TICK = os.sysconf('SC_CLK_TCK')
BASELINE = """
import sys, time, rclpy
from sensor_msgs.msg import JointState
rclpy.init()
node = rclpy.create_node('latency_baseline')
def heard(m):
    print((time.time() - (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)) * 1e3, flush=True)
node.create_subscription(JointState, 'joint_states', heard, 100)
try:
    rclpy.spin(node)
except BaseException:   # SIGTERM at the end of the run
    pass
"""


def cpu_seconds(pid: int) -> float:
    stat = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(stat[11]) + int(stat[12])) / TICK


def publish(node, stop: threading.Event, rate: float) -> None:
    joints = node.create_publisher(JointState, 'joint_states', 10)
    estimates = node.create_publisher(FlipperEstimate, 'flipper/estimate', 10)
    period, step = 1.0 / rate, 0
    start = time.monotonic()
    while not stop.is_set():
        now = time.time()
        phase = step * period
        message = JointState(name=list(JOINTS), position=[
            0.6 + 0.5 * np.sin(phase), 0.4 * np.sin(3 * phase), 0.6, 0.0])
        message.header.stamp.sec, message.header.stamp.nanosec = int(now), int(now % 1 * 1e9)
        message.header.frame_id = 'base_link'
        joints.publish(message)
        estimate = FlipperEstimate()
        estimate.header = message.header
        estimates.publish(estimate)
        step += 1
        time.sleep(max(start + step * period - time.monotonic(), 0.0))


def window(pid: int, seconds: float) -> float:
    """foxglove_server's CPU in % of one core over a window."""
    before, start = cpu_seconds(pid), time.monotonic()
    time.sleep(seconds)
    return 100 * (cpu_seconds(pid) - before) / (time.monotonic() - start)


def summary(name: str, values: list[float]) -> str:
    data = np.array(values)
    return (f'{name:<34} n={len(data):>5}  median {np.median(data):6.2f} ms  '
            f'p99 {np.percentile(data, 99):6.2f} ms')


def measure(period_s: float, folder: Path, args) -> dict:
    """One server at this forward period: its CPU idle and watched, the latencies."""
    address = folder / f'address_{period_s:g}'
    server = subprocess.Popen([sys.executable, '-m', 'flipper_control.nodes.foxglove_server',
                               '--ros-args', '-p', 'port:=0', '-p', f'address_file:={address}',
                               '-p', f'forward_period_s:={period_s}'],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    baseline = subprocess.Popen([sys.executable, '-c', BASELINE], stdout=subprocess.PIPE,
                                text=True)
    rclpy.init()
    node = rclpy.create_node('foxglove_bench')
    stop = threading.Event()
    publisher = threading.Thread(target=publish, args=(node, stop, args.rate), daemon=True)
    client = None
    try:
        while not address.exists():
            time.sleep(0.1)
        publisher.start()
        time.sleep(3.0)   # discovery
        idle = window(server.pid, args.seconds)
        client = FoxgloveClient(address.read_text().splitlines()[0])
        client.wait_for(lambda: {'/joint_states', '/flipper/estimate'} <= client.channels().keys(),
                        30.0, 'the channels')
        for topic in ('/joint_states', '/flipper/estimate'):
            client.send('subscribe', topic=topic)
        client.send('subscribe', topic='/flipper/membrane', raw=True)
        client.wait_for(lambda: client.of('raw', '/flipper/membrane'), 30.0, 'the membrane')
        first = len(client.events)
        watched = window(server.pid, args.seconds)
        events = client.events[first:]
    finally:
        stop.set()
        publisher.join(5.0)
        if client is not None:
            client.close()
        server.terminate()
        baseline.terminate()
        server.wait(10)
        node.destroy_node()
        rclpy.try_shutdown()
    direct = [float(line) for line in baseline.communicate(timeout=10)[0].split()[-2000:]]
    forwarded = [e['recvMs'] - (e['value']['header']['stamp']['sec'] * 1e3
                                + e['value']['header']['stamp']['nanosec'] * 1e-6)
                 for e in events if e['event'] == 'message' and e['topic'] == '/joint_states']
    return {'idle': idle, 'watched': watched, 'direct': direct, 'forwarded': forwarded,
            'membranes': sum(1 for e in events if e['event'] == 'raw') / args.seconds}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--rate', type=float, default=50.0)
    parser.add_argument('--forward-periods', default='0.05', metavar='S,S',
                        help="foxglove_server's forward_period_s values, one server each")
    args = parser.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', '79')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    folder = Path(tempfile.mkdtemp(prefix='flipper_foxglove_'))
    for period_s in (float(text) for text in args.forward_periods.split(',')):
        result = measure(period_s, folder, args)
        print(f'foxglove_server at {args.rate:g} Hz (joint_states + flipper/estimate), '
              f'{args.seconds:g} s windows, forward_period_s {period_s:g}')
        print(f'  CPU, no client:                  {result["idle"]:6.1f} % of one core')
        print(f'  CPU, one client (2 topics + membrane): {result["watched"]:6.1f} % of one core '
              f'({result["membranes"]:.1f} membrane updates/s)')
        print('  ' + summary('latency, direct ROS subscriber', result['direct']))
        print('  ' + summary('latency, through foxglove_server', result['forwarded']))
        print('  added latency (median): '
              f'{np.median(result["forwarded"]) - np.median(result["direct"]):.2f} ms')


if __name__ == '__main__':
    main()

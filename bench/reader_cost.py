"""What a publish costs the publishing process, by number of readers in other processes.

The estimator publishes one FlipperEstimate per input (100 per second in a swim) and py-spy
finds much of its time in Publisher.publish; this separates the fixed cost of a publish
(Python -> C message, CDR) from what each reader adds (a UDP datagram on LOCALHOST).
A publisher process sends --rate messages per second from a plain loop (no executor) for
--seconds, with 0 .. --readers reader processes subscribed; its CPU (process time over
wall time, all threads) is printed per reader count, with the loop alone (no publish) as
the floor, interleaved over --rounds.

    source scripts/env.sh && python bench/reader_cost.py [--seconds 10] [--readers 3]
    python bench/reader_cost.py --wake-cost [--seconds 3]   (what a wake-up itself costs)
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

TOPIC = 'reader_cost'


def publisher(rate: float, seconds: float, readers: int, publish: bool) -> dict:
    """Publish at rate for seconds once `readers` are matched; return CPU and counts."""
    import rclpy

    from flipper_control.dds import configure_dds
    from flipper_interfaces_msgs.msg import FlipperEstimate

    configure_dds()
    rclpy.init()
    node = rclpy.create_node('reader_cost_publisher')
    out = node.create_publisher(FlipperEstimate, TOPIC, 10)
    deadline = time.monotonic() + 30
    while out.get_subscription_count() < readers:
        if time.monotonic() > deadline:
            sys.exit(f'only {out.get_subscription_count()} of {readers} readers matched')
        time.sleep(0.05)
    time.sleep(1.0)   # discovery settles
    message, sent = FlipperEstimate(), 0
    cpu, start = time.process_time(), time.monotonic()
    while (now := time.monotonic()) < start + seconds:
        if publish:
            message.header.stamp.nanosec = sent % 1_000_000_000
            out.publish(message)
        sent += 1
        time.sleep(max(0.0, start + sent / rate - now))
    figures = {'cpu': (time.process_time() - cpu) / (time.monotonic() - start) * 100,
               'sent': sent if publish else 0}
    node.destroy_node()
    rclpy.try_shutdown()
    return figures


def wake_cost(period_s: float, count: int) -> None:
    """Print this thread's CPU per loop turn: what waking costs, and a publish awake or not.

    A publish right after a sleep costs several times one in a tight loop: the cost is in
    waking cold (caches, the hypervisor), which is why the node set's CPU follows its
    wake-ups more than its messages.
    """
    import rclpy

    from flipper_control.dds import configure_dds
    from flipper_interfaces_msgs.msg import FlipperEstimate

    configure_dds(synchronous_publication=True)
    rclpy.init()
    node = rclpy.create_node('reader_cost_wake')
    out, message = node.create_publisher(FlipperEstimate, TOPIC, 10), FlipperEstimate()

    def per_turn(work, pause_s: float) -> float:
        start = time.thread_time()
        for _ in range(count):
            work()
            if pause_s:
                time.sleep(pause_s)
        return (time.thread_time() - start) / count * 1e6

    rows = [('sleep alone', per_turn(lambda: None, period_s)),
            ('sleep + publish', per_turn(lambda: out.publish(message), period_s)),
            ('sleep + 3 messages built', per_turn(lambda: [FlipperEstimate() for _ in range(3)],
                                                  period_s)),
            ('publish, tight loop', per_turn(lambda: out.publish(message), 0.0))]
    print(f"this thread's CPU per turn, {count} turns, sleeping {period_s * 1e3:g} ms a turn")
    for label, us in rows:
        print(f'  {label:>24}: {us:6.1f} us')
    node.destroy_node()
    rclpy.try_shutdown()


def reader() -> None:
    import rclpy
    from reference_node import spin_until_stopped

    from flipper_control.dds import configure_dds
    from flipper_interfaces_msgs.msg import FlipperEstimate

    configure_dds()
    rclpy.init()
    node = rclpy.create_node('reader_cost_reader')
    node.create_subscription(FlipperEstimate, TOPIC, lambda _: None, 10)
    spin_until_stopped(node)


def measure(readers: int, publish: bool, args) -> dict:
    processes = [subprocess.Popen([sys.executable, __file__, '--reader'])
                 for _ in range(readers)]
    try:
        result = subprocess.run([sys.executable, __file__, '--publisher', str(readers),
                                 '--seconds', str(args.seconds), '--rate', str(args.rate),
                                 *([] if publish else ['--no-publish'])],
                                capture_output=True, text=True, check=True, timeout=120)
        return json.loads(result.stdout)
    finally:
        for process in processes:
            process.terminate()
            process.wait(10)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--rate', type=float, default=100.0)
    parser.add_argument('--readers', type=int, default=3)
    parser.add_argument('--rounds', type=int, default=2)
    parser.add_argument('--publisher', type=int, metavar='READERS', help=argparse.SUPPRESS)
    parser.add_argument('--no-publish', dest='publish', action='store_false',
                        help=argparse.SUPPRESS)
    parser.add_argument('--reader', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--wake-cost', action='store_true',
                        help='instead: the CPU of one turn of a paced loop, with and without '
                             'a publish, against a publish in a tight loop')
    args = parser.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', '79')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if args.reader:
        return reader()
    if args.wake_cost:
        return wake_cost(1.0 / args.rate, int(args.seconds * args.rate))
    if args.publisher is not None:
        return print(json.dumps(publisher(args.rate, args.seconds, args.publisher, args.publish)))
    cases = [('loop alone', 0, False)] + [(f'{n} readers', n, True)
                                          for n in range(args.readers + 1)]
    runs: dict[str, list[float]] = {label: [] for label, _, _ in cases}
    for _ in range(args.rounds):
        for label, readers, publish in cases:
            runs[label].append(measure(readers, publish, args)['cpu'])
    print(f'FlipperEstimate at {args.rate:g}/s for {args.seconds:g} s, publisher CPU in % of a '
          f'core (median of {args.rounds} rounds)')
    floor = statistics.median(runs['loop alone'])
    for label, values in runs.items():
        cpu = statistics.median(values)
        per_message = (cpu - floor) / 100 / args.rate * 1e6
        print(f'  {label:>11}: {cpu:5.2f} %   {per_message:6.1f} us per message above the loop'
              f'   ({", ".join(f"{v:.2f}" for v in values)})')


if __name__ == '__main__':
    sys.exit(main())

"""CPU of rclpy's executors for the same work: a 50 Hz timer publishing, a subscriber, a service.

Each executor runs the same two nodes in a process of its own, one after another in this
run (ROS_DOMAIN_ID of this shell, LOCALHOST discovery as the nodes use): the publisher's
50 Hz timer, a subscription taking every message, and a service called once a second.
Prints CPU (% of one core, all threads: process time over wall time) and what each
executor delivered, so a cheaper executor that drops callbacks cannot look good.

    python bench/executor_cost.py --seconds 10
"""

import argparse
import json
import os
import subprocess
import sys
import time

EXECUTORS = ('single', 'events')

def child(kind: str, seconds: float) -> dict:
    """Spin the two nodes on one executor for seconds; return what ran and the CPU."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Float64
    from std_srvs.srv import Trigger

    from flipper_control.dds import configure_dds

    configure_dds()
    rclpy.init()
    talker = rclpy.create_node('executor_cost_talker')
    listener = rclpy.create_node('executor_cost_listener')
    publisher = talker.create_publisher(Float64, 'executor_cost', 10)
    counts = {'ticks': 0, 'received': 0, 'served': 0, 'answered': 0}

    def tick() -> None:
        counts['ticks'] += 1
        publisher.publish(Float64(data=1.0))

    def receive(_message) -> None:
        counts['received'] += 1

    def serve(_request, response):
        counts['served'] += 1
        response.success = True
        return response

    talker.create_timer(0.02, tick)
    listener.create_subscription(Float64, 'executor_cost', receive, 10)
    listener.create_service(Trigger, 'executor_cost', serve)
    client = talker.create_client(Trigger, 'executor_cost')
    executor = EventsExecutor() if kind == 'events' else SingleThreadedExecutor()
    executor.add_node(talker)
    executor.add_node(listener)
    futures, next_call = [], time.monotonic()
    cpu, start = time.process_time(), time.monotonic()
    while time.monotonic() < start + seconds:
        executor.spin_once(timeout_sec=0.1)
        if client.service_is_ready() and time.monotonic() >= next_call:
            futures.append(client.call_async(Trigger.Request()))
            next_call += 1.0
    counts['answered'] = sum(future.done() for future in futures)
    counts['cpu_percent'] = (time.process_time() - cpu) / (time.monotonic() - start) * 100
    return counts


def run(kind: str, seconds: float) -> dict:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    out = subprocess.run([sys.executable, __file__, '--child', kind, '--seconds', str(seconds)],
                         env=env,
                         capture_output=True, text=True, timeout=seconds + 60, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--child', choices=EXECUTORS, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.seconds)))
        return
    rows = {kind: [] for kind in EXECUTORS}
    for _ in range(args.rounds):   # interleaved, so drift on a shared machine hits both
        for kind in EXECUTORS:
            rows[kind].append(run(kind, args.seconds))
            time.sleep(0.5)
    print(f'{"executor":>9} {"cpu % (median)":>15} {"rounds":>30}  delivered (last round)')
    medians = {}
    for kind, results in rows.items():
        values = sorted(r['cpu_percent'] for r in results)
        medians[kind] = values[len(values) // 2]
        last = results[-1]
        print(f'{kind:>9} {medians[kind]:>15.2f} {", ".join(f"{v:.2f}" for v in values):>30}  '
              f'ticks {last["ticks"]}, received {last["received"]}, '
              f'served {last["served"]}, answered {last["answered"]}')
    print(f'events / single: {medians["events"] / medians["single"]:.2f}')


if __name__ == '__main__':
    main()

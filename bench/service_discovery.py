"""Service discovery: how long a tool that joins a running set waits for its first answer.

Run: source scripts/env.sh && python bench/service_discovery.py [--trials 12]
For Fast DDS's default participant settings and for ours (config/fastdds_profile.xml), each
in a child process (Fast DDS reads the profile once a process) with UDPv4 only in both:
bringup's set is built in-process (test/inprocess.py), then each trial creates a new
participant (a Context of its own, as flipperctl does) with a client of gait_phase's
get_parameters, after a random 0-1 s pause, and times it from creation to service_is_ready()
and to the first answer (retried every 0.1 s, as a request can be lost before the reply
path matches). Prints median and max of each and the ratio of the medians, in one run.
"""

import argparse
import json
import os
from pathlib import Path
import random
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
RETRY_S = 0.1


def _trial() -> tuple[float, float]:
    from rcl_interfaces.srv import GetParameters
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    context = Context()
    rclpy.init(context=context)
    start = time.monotonic()
    node = rclpy.create_node('joining_tool', context=context)
    client = node.create_client(GetParameters, '/gait_phase/get_parameters')
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        while not client.service_is_ready():
            executor.spin_once(timeout_sec=0.005)
        ready = time.monotonic() - start
        while True:
            future = client.call_async(GetParameters.Request(names=['rate']))
            executor.spin_until_future_complete(future, timeout_sec=RETRY_S)
            if future.done():
                return ready, time.monotonic() - start
            client.remove_pending_request(future)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


def child(trials: int) -> None:
    sys.path.insert(0, str(ROOT / 'test'))
    from inprocess import close_graph, open_graph

    graph = open_graph()
    with tempfile.TemporaryDirectory() as folder:
        try:
            graph.start_set(Path(folder), '--link', str(Path(folder) / 'maestro'), '--no-record',
                            '--no-foxglove')
            time.sleep(3.0)   # start-up done
            for _ in range(trials):
                time.sleep(random.uniform(0.0, 1.0))   # any phase of the announcement period
                print(json.dumps(_trial()), flush=True)
        finally:
            close_graph(graph)


def _environment(settings: str) -> dict[str, str]:
    from flipper_control.dds import configure_dds

    environ = {k: v for k, v in os.environ.items() if 'PROFILES_FILE' not in k}
    environ.update(ROS_DOMAIN_ID=str(random.randint(102, 200)),
                   ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', FASTDDS_BUILTIN_TRANSPORTS='UDPv4')
    if settings == 'ours':
        configure_dds(environ)
    return environ


def measure(settings: str, trials: int) -> list[tuple[float, float]]:
    result = subprocess.run([sys.executable, __file__, '--child', '--trials', str(trials)],
                            env=_environment(settings), capture_output=True, text=True,
                            timeout=60 + 10 * trials, check=True)
    return [tuple(json.loads(line)) for line in result.stdout.splitlines()]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--trials', type=int, default=12)
    parser.add_argument('--child', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.trials)
        return 0
    medians = {}
    for settings in ('default', 'ours'):
        ready, answered = zip(*measure(settings, args.trials))
        medians[settings] = statistics.median(answered)
        print(f'{settings:>8}: service ready median {1000 * statistics.median(ready):.0f} ms, '
              f'max {1000 * max(ready):.0f} ms; first answer median '
              f'{1000 * medians[settings]:.0f} ms, max {1000 * max(answered):.0f} ms '
              f'({args.trials} joins)')
    print(f'first answer, median: ours / Fast DDS default = '
          f'{medians["ours"] / medians["default"]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""E-stop calls from a Foxglove client in a burst: how many are refused, and by whom.

Run: source scripts/env.sh && python bench/estop_burst.py [--rounds 5] [--calls 203]
mock_hardware, servo_driver and foxglove_server run as processes on a domain of their own;
Foxglove's reference client (test/foxglove_client) sends --calls alternating estop and
reset_estop calls back to back, --rounds times. Prints, per round and as medians, the
e-stops refused by the Foxglove SDK ("Too many requests", before our handler runs), any
refused or timed out by our code (must be 0), and the resets our cap refused.
"""

import argparse
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile

from flipper_control.tools.bringup import foxglove_address, FOXGLOVE_ADDRESS_FILE

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))


def _start(folder: Path) -> list[subprocess.Popen]:
    link = folder / 'maestro'
    commands = [
        ['mock_hardware', '--ros-args', '-p', f'link_path:={link}'],
        ['servo_driver', '--ros-args', '-p', f'port:={link}', '-p', 'autostart:=true',
         '-p', 'require_estop_lock:=false'],
        ['foxglove_server', '--ros-args', '-p', 'port:=0', '-p',
         "services:=['estop','reset_estop']", '-p',
         f'address_file:={folder / FOXGLOVE_ADDRESS_FILE}']]
    return [subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            for command in commands]


def _round(client, calls: int) -> dict[str, int]:
    responses, failures = len(client.of('response')), len(client.of('callFailure'))
    names = ['/estop' if i % 2 == 0 else '/reset_estop' for i in range(calls)]
    for name in names:
        client.send('call', service=name, request={})
    client.wait_for(lambda: len(client.of('response')) - responses + len(
        client.of('callFailure')) - failures >= calls, 60.0, 'an answer to every call')
    failed = client.of('callFailure')[failures:]
    sdk = [f for f in failed if f['message'] == 'Too many requests']
    ours = [f for f in failed if f['message'] != 'Too many requests']
    return {'estops': names.count('/estop'),
            'estop_refused_by_sdk': sum(f['service'] == '/estop' for f in sdk),
            'estop_refused_or_lost_by_us': sum(f['service'] == '/estop' for f in ours),
            'resets_refused_by_our_cap': sum('calls are waiting' in f['message'] for f in ours),
            'resets_refused_by_sdk': sum(f['service'] == '/reset_estop' for f in sdk)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rounds', type=int, default=5)
    parser.add_argument('--calls', type=int, default=203)
    args = parser.parse_args()
    os.environ.update(ROS_DOMAIN_ID=str(100 + os.getpid() % 100),
                      ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    from foxglove_peer import FoxgloveClient
    from ros_helpers import wait_for


    with tempfile.TemporaryDirectory() as folder:
        processes = _start(Path(folder))
        client = None
        try:
            client = FoxgloveClient(wait_for(lambda: foxglove_address(Path(folder)), 60.0,
                                             'foxglove_server to serve'))
            client.wait_for(lambda: len({s['name'] for e in client.of('services')
                                         for s in e['services']}) >= 2, 60.0, 'the services')
            rounds = [_round(client, args.calls) for _ in range(args.rounds)]
        finally:
            if client is not None:
                client.close()
            for process in processes:
                process.terminate()
            for process in processes:
                process.wait(30)
    for number, result in enumerate(rounds, 1):
        print(f'round {number}: {result}')
    for key in rounds[0]:
        print(f'median {key}: {statistics.median(r[key] for r in rounds):g}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""E-stop calls from a Foxglove client in a burst: how many are refused, and by whom.

Run: source scripts/env.sh && python bench/estop_burst.py [--rounds 5] [--calls 203]
mock_hardware, servo_driver and foxglove_server run as processes on a domain of their own;
Foxglove's reference client (test/foxglove_client) sends --calls alternating estop and
reset_estop calls back to back, --rounds times. Prints, per round and as medians, the
e-stops refused by the Foxglove SDK ("Too many requests", before our handler runs), any
refused or timed out by our code (must be 0), and the resets our cap refused. Then the
same burst with each e-stop published on estop_request instead of called: e-stops the
driver counted (its diagnostics' estop_requests) against e-stops sent.
"""

import argparse
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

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


def _estop_requests(client) -> int | None:
    for event in reversed(client.of('message', '/diagnostics')):
        for status in event['value']['status']:
            values = {v['key']: v['value'] for v in status['values']}
            if 'estop_requests' in values:
                return int(values['estop_requests'])
    return None


def _settled(client) -> None:
    """Wait until the driver's count stops moving: e-stop calls answered at once may queue."""
    last = None
    while (now := _estop_requests(client)) != last:
        last = now
        time.sleep(1.5)   # two diagnostics periods: a bench, not a test


def _topic_round(client, calls: int) -> dict[str, int]:
    """Half the calls as estop_request messages, each beside a reset_estop call."""
    _settled(client)
    before, answers = _estop_requests(client), len(client.of('response')) + len(
        client.of('callFailure'))
    failures = len(client.of('callFailure'))
    for _ in range(calls // 2):
        client.send('call', service='/reset_estop', request={})
        client.send('publish', topic='/estop_request', schemaName='std_msgs/msg/Bool',
                    definition='bool data', value={'data': True})
    client.wait_for(lambda: len(client.of('response')) + len(client.of('callFailure'))
                    - answers >= calls // 2, 60.0, 'an answer to every reset call')
    try:
        client.wait_for(lambda: _estop_requests(client) - before >= calls // 2, 10.0,
                        'the driver counting every e-stop')
    except AssertionError:
        pass   # reported below as fewer than sent
    return {'estops_published': calls // 2, 'estops_counted_by_driver':
            _estop_requests(client) - before, 'resets_refused':
            len(client.of('callFailure')) - failures}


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
            client.send('subscribe', topic='/diagnostics')
            client.wait_for(lambda: _estop_requests(client) is not None, 30.0, 'diagnostics')
            topic_rounds = [_topic_round(client, args.calls) for _ in range(args.rounds)]
        finally:
            if client is not None:
                client.close()
            for process in processes:
                process.terminate()
            for process in processes:
                process.wait(30)
    for label, results in (('calls', rounds), ('estop_request', topic_rounds)):
        for number, result in enumerate(results, 1):
            print(f'{label} round {number}: {result}')
        for key in results[0]:
            print(f'{label} median {key}: {statistics.median(r[key] for r in results):g}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

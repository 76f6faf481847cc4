"""An independent Foxglove client for the tests (test/foxglove_client/client.js, Node.js).

Foxglove's reference protocol client and Foxglove's CDR codec, in another language: what
it decodes was encoded by rclpy and forwarded by our server, so neither side's
misunderstanding of the protocol or of CDR can hide behind the other.
"""

import json
from pathlib import Path
import shutil
import subprocess
import threading
import time

import pytest

CLIENT = Path(__file__).parent / 'foxglove_client' / 'client.js'
# The standard ros2msg text of geometry_msgs/msg/Twist, written out here, not taken from
# our code: the client encodes with it.
TWIST_DEFINITION = '\n'.join([
    'Vector3 linear', 'Vector3 angular', '=' * 80, 'MSG: geometry_msgs/Vector3',
    'float64 x', 'float64 y', 'float64 z'])


def client_or_skip() -> str:
    """Return the node binary, or skip: the test needs Node.js and `npm ci` of the client."""
    node = shutil.which('node')
    if node is None or not (CLIENT.parent / 'node_modules' / '@foxglove').is_dir():
        pytest.skip('Node.js or test/foxglove_client/node_modules missing: run scripts/setup.sh')
    return node


class FoxgloveClient:
    """Runs client.js against a server; collects its events; sends it commands."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.process = subprocess.Popen([client_or_skip(), str(CLIENT), url],
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True)
        self.events: list[dict] = []
        self.changed = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.process.stdout:
            try:
                event = json.loads(line)
            except ValueError:
                event = {'event': 'output', 'line': line.rstrip()}
            with self.changed:
                self.events.append(event)
                self.changed.notify_all()

    def send(self, op: str, **fields) -> None:
        self.process.stdin.write(json.dumps({'op': op, **fields}) + '\n')
        self.process.stdin.flush()

    def of(self, kind: str, topic: str | None = None) -> list[dict]:
        with self.changed:
            return [e for e in self.events if e['event'] == kind
                    and (topic is None or e.get('topic') == topic)]

    def wait_for(self, condition, timeout: float, what: str):
        """Wait (on the event condition, no bare sleep) until condition() is truthy."""
        deadline = time.monotonic() + timeout
        with self.changed:
            while not (result := condition()):
                left = deadline - time.monotonic()
                if left <= 0 or self.process.poll() is not None:
                    raise AssertionError(f'timed out waiting for {what}; client events: '
                                         f'{self.events[-5:]}')
                self.changed.wait(min(left, 0.5))
        return result

    def channels(self) -> dict[str, dict]:
        return {c['topic']: c for e in self.of('channels') for c in e['channels']}

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.stdin.close()
            try:
                self.process.wait(5.0)
            except subprocess.TimeoutExpired:
                self.process.kill()

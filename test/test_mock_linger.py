"""mock_hardware's stop_linger_s: stopped while its host talks, it serves until the host stops.

ros2 launch stops the driver and the mock at the same moment; the driver's park needs a
device that is still there.
"""

import threading
import time

import pytest
import serial

from flipper_control.hardware.mock_server import HOST_QUIET_S
from flipper_control.hardware.protocol import Command

pytestmark = [pytest.mark.system, pytest.mark.timeout(60)]

GET_POSITION_0 = bytes([Command.GET_POSITION, 0])   # compact protocol, channel 0
TALK_S = 0.8


def _talk(link: str, until: float, replies: list[float]) -> None:
    """Ask channel 0's position at 50 Hz until `until`, as a host; note each reply's time."""
    with serial.Serial(link, timeout=0.05) as port:
        while time.monotonic() < until:
            try:
                port.write(GET_POSITION_0)
                answered = len(port.read(2)) == 2
            except serial.SerialException:   # the device went away (linger 0)
                return
            if answered:
                replies.append(time.monotonic())
            time.sleep(0.02)   # the host's pace, not a wait for an event


@pytest.mark.parametrize('linger_s', [0.0, 3.0])
def test_a_stopped_mock_serves_while_its_host_talks_then_stops(graph, probe, tmp_path, linger_s):
    link = tmp_path / 'maestro'
    mock = graph.start('mock_hardware', '-p', f'link_path:={link}', '-p',
                       f'stop_linger_s:={linger_s}')
    graph.wait_until(link.exists, 10.0, 'the mock pty')
    replies: list[float] = []
    stopped = time.monotonic()
    host = threading.Thread(target=_talk, args=(str(link), stopped + TALK_S, replies))
    host.start()
    graph.stop(mock)   # its own stop, as on SIGINT
    took = time.monotonic() - stopped
    host.join()
    if linger_s:
        assert TALK_S <= took < TALK_S + HOST_QUIET_S + 0.5, took
        assert replies and replies[-1] > stopped + TALK_S - 0.1   # answered to the end
    else:
        assert took < TALK_S / 2, took

"""A Swim goal whose client dies: gait_phase parks the robot and aborts the goal.

Under a namespace of its own: any ActionClient of the same action (a probe's, the session
node's Swimmer) is a feedback subscriber too, and would keep the goal's client "present".
"""

import shutil
import signal
import subprocess
import time

import pytest

from flipper_control.nodes.gait_phase import SWIM_CLIENT_GONE_S
from flipper_control.phases import Phase

pytestmark = [pytest.mark.system, pytest.mark.timeout(60)]

NAMESPACE = 'goal_client'
LEASE_S = 3.0   # config/fastdds_profile.xml leaseDuration: a killed client is dropped then


def test_a_swim_goal_whose_client_is_killed_parks_and_aborts(graph, probe):
    gait = graph.start('gait_phase', namespace=NAMESPACE)
    client = subprocess.Popen([shutil.which('flipperctl'), '--namespace', NAMESPACE, 'swim',
                               '0', '--preset', 'forward_85'], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    try:
        graph.wait_until(lambda: gait.active_goal is not None and gait.machine.phase
                         != Phase.IDLE, 30.0, 'the goal swimming')
        client.send_signal(signal.SIGKILL)   # no cancel: the process is just gone
        killed = time.monotonic()
        client.wait(10.0)
        graph.wait_until(lambda: "the Swim goal's client left" in graph.log_text(),
                         LEASE_S + SWIM_CLIENT_GONE_S + 5.0, 'the client noticed gone')
        graph.wait_until(lambda: gait.active_goal is None and gait.machine.phase == Phase.IDLE,
                         10.0, 'parked and the goal ended')
    finally:
        if client.poll() is None:
            client.kill()
            client.wait()
    assert time.monotonic() - killed < LEASE_S + SWIM_CLIENT_GONE_S + 5.0
    assert gait.machine.strokes_done >= 1   # it swam until then, and stopped at a safe point

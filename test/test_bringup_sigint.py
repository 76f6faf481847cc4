"""bringup on SIGINT: gait stops, servos park (seen at the mock), all exit in bounded time.

In its own module so that no other bringup shares the ROS domain while it runs.
"""

import math
from pathlib import Path
import shutil
import signal
import time

import pytest
from ros_helpers import NodeProcess, spin_until
from swimmer import Swimmer

from flipper_control.tools.bringup import STOP_SETTLE_S, STOP_TIMEOUT_OVERRIDES_S, STOP_TIMEOUT_S
from flipper_interfaces_msgs.msg import GaitParams

# bringup waits for the driver's group (the driver parks 0.5 s: its timeout is the longest),
# settles, then for the mock's group; a clean exit (code 0) means no child needed its kill.
# Its own exit (rclpy shutdown, the liveness thread) is given 1.5 s. Typical here 1.3-1.6 s;
# 2.14 s, 2.85 s and (with state_publisher, a sixth child) 3.25 s seen in fresh-clone runs
# with the untimed tests beside, each with exit code 0: no child needed its kill.
BRINGUP_EXIT_S = 1.5
STOP_BOUND_S = (STOP_TIMEOUT_OVERRIDES_S['servo_driver'] + STOP_SETTLE_S + STOP_TIMEOUT_S
                + BRINGUP_EXIT_S)

pytestmark = [pytest.mark.system, pytest.mark.timeout(120)]


def test_bringup_exits_cleanly_on_sigint_with_servos_parked(ros_node, tmp_path):
    process = NodeProcess([shutil.which('bringup'), '--link', str(tmp_path / 'maestro'),
                           '--runs-dir', str(tmp_path), '--foxglove-port', '0'])
    try:
        swimmer = Swimmer(ros_node).ready()
        assert swimmer.call(GaitParams(mode=GaitParams.MODE_HOLD, left_spread=2.0,
                                       right_spread=2.0, swing_amplitude=0.3,
                                       push_velocity=1.0, recover_velocity=1.0)).success
        spin_until(ros_node, lambda: swimmer.mock and abs(
            swimmer.mock[-1][1]['left_spread_servo'] - 1.0) < 0.02, 10.0, 'the held pose')
        started = time.monotonic()
        process.process.send_signal(signal.SIGINT)
        # Spun meanwhile: the mock's readings of the park must not fall out of the history.
        spin_until(ros_node, lambda: process.process.poll() is not None, 5.0, 'bringup exit')
        code, elapsed = process.process.returncode, time.monotonic() - started
        swimmer.observe(0.2)   # the mock's last readings after the stop
    finally:
        process.stop()
    assert code == 0, process.output()
    assert elapsed < STOP_BOUND_S, elapsed
    powered = [p for _, p in swimmer.mock if not math.isnan(p['left_spread_servo'])]
    assert all(abs(powered[-1][name]) < 0.02 for name in powered[-1]), f'not parked: {powered[-1]}'
    last = swimmer.mock[-1][1]
    assert all(math.isnan(last[name]) for name in last), f'pulses still on: {last}'
    assert 'Traceback' not in process.output()
    assert not Path(tmp_path / 'maestro').exists()

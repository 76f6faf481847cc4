"""gait_phase on SCHED_FIFO (realtime_priority 50 in the shipped params), as an OS process.

The control path's tick and its DDS threads run at the driver's priority; the Swim goal's
prediction (about 0.1 s of model work) must not, or it would hold a core from the rest.
"""

import os
from pathlib import Path

import pytest
from ros_helpers import executable, NodeProcess, thread_policies, wait_for, wait_for_output

pytestmark = pytest.mark.system

PARAMS = Path(__file__).resolve().parents[1] / 'config' / 'flipper_params.yaml'


@pytest.mark.skipif(os.geteuid() != 0, reason='SCHED_FIFO needs root or CAP_SYS_NICE')
def test_the_gaits_process_runs_sched_fifo_but_its_predictor():
    with NodeProcess([executable('gait_phase'), '--ros-args', '--params-file',
                      str(PARAMS)]) as gait:
        wait_for_output(gait, 'SCHED_FIFO priority 50 on every thread of gait_phase', 30.0)
        pid = gait.process.pid
        # The predictor's one thread starts with the node (the twist map), on SCHED_OTHER.
        wait_for(lambda: thread_policies(pid).count(os.SCHED_OTHER) == 1, 20.0,
                 'the predictor on normal scheduling')
        policies = thread_policies(pid)
        assert policies.count(os.SCHED_FIFO) == len(policies) - 1 >= 5, policies
        assert gait.stop() == 0
        assert 'Traceback' not in gait.output()

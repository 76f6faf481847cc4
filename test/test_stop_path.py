"""A node process stops in bounded time whatever a library does in its teardown."""

from datetime import timedelta
import signal
import time

import pytest
from ros_helpers import NodeProcess, wait_for_output

from flipper_control.nodes.common import HARD_EXIT_MARGIN_S, TEARDOWN_BOUND_S

pytestmark = [pytest.mark.system, pytest.mark.timeout(60)]

# The bound holds on a loaded 2-core machine: the timer thread needs only the GIL, which
# a Python loop gives up every 5 ms; 5 s of slack covers a start-up still importing.
SLACK_S = 5.0


def test_a_teardown_that_never_returns_ends_after_the_bound_and_says_so():
    with NodeProcess.peer('stuck_teardown.py', 'python') as node:
        wait_for_output(node, 'spinning')
        node.process.send_signal(signal.SIGINT)
        wait_for_output(node, 'parked')
        stopped = time.monotonic()
        node.process.send_signal(signal.SIGTERM)   # a second signal neither cuts nor hangs
        code = node.process.wait(TEARDOWN_BOUND_S + SLACK_S)
        took = time.monotonic() - stopped
        assert code == 0, node.output()
        assert took == pytest.approx(TEARDOWN_BOUND_S, abs=SLACK_S / 2)
        assert (f'stuck_teardown.py: the teardown took longer than {TEARDOWN_BOUND_S:.0f} s '
                '(after the park and pulses off); exiting anyway') in node.output()
        assert 'Traceback' not in node.output()


def test_a_teardown_that_holds_the_gil_is_ended_by_the_c_watchdog():
    with NodeProcess.peer('stuck_teardown.py', 'gil') as node:
        wait_for_output(node, 'spinning')
        node.process.send_signal(signal.SIGINT)
        wait_for_output(node, 'parked')
        code = node.process.wait(TEARDOWN_BOUND_S + HARD_EXIT_MARGIN_S + SLACK_S)
        assert code == 1, node.output()
        hard_bound = timedelta(seconds=int(TEARDOWN_BOUND_S + HARD_EXIT_MARGIN_S))
        assert f'Timeout ({hard_bound})!' in node.output()   # faulthandler's own stack dump


def test_bringup_whose_ros_teardown_never_returns_ends_after_the_bound_and_says_so():
    with NodeProcess.peer('stuck_bringup_teardown.py') as process:
        wait_for_output(process, 'closing')
        closing = time.monotonic()
        code = process.process.wait(TEARDOWN_BOUND_S + SLACK_S)
        took = time.monotonic() - closing
        assert code == 0, process.output()
        assert took == pytest.approx(TEARDOWN_BOUND_S, abs=SLACK_S / 2)
        assert (f'stuck_bringup_teardown.py: the teardown took longer than '
                f'{TEARDOWN_BOUND_S:.0f} s (after every node stopped); exiting anyway'
                in process.output())

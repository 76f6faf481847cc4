"""nodes/common.Lane: the driver's command path and the gait's tick, off the executor.

In this process (the rig, test/inprocess.py): a lane on a probe node of its own, with DDS.
"""

import threading

import pytest
from ros_helpers import spin_until
from std_msgs.msg import Float64

from flipper_control.nodes.common import Lane

pytestmark = [pytest.mark.system, pytest.mark.beside]


@pytest.fixture
def owner(graph, probe):
    node = graph.new_probe('lane_owner')
    yield node
    graph._unspin(node)
    node.destroy_node()


def test_a_callback_that_raises_is_logged_and_the_lane_takes_the_next_message(owner, probe,
                                                                             capfd):
    taken, threads = [], set()

    def take(message: Float64) -> None:
        threads.add(threading.current_thread().name)
        if message.data < 0:
            raise ValueError('negative on purpose')
        taken.append(message.data)

    lane = Lane(owner, 'test')
    lane.subscribe(Float64, 'lane_test', take, 10)
    lane.start()
    try:
        publisher = probe.create_publisher(Float64, 'lane_test', 10)
        spin_until(probe, lambda: publisher.get_subscription_count() >= 1, 10.0, 'the lane')
        for value in (1.0, -1.0, 2.0):
            publisher.publish(Float64(data=value))
        spin_until(probe, lambda: taken == [1.0, 2.0], 5.0, 'both good messages, in order')
    finally:
        lane.close()
    assert threads == {'test-lane'}   # on the lane's own thread, not an executor's
    assert 'ValueError in the test lane: negative on purpose' in capfd.readouterr().err
    lane.close()   # a second close does nothing (servo_driver finishes twice on an error)
    assert lane.closed


def test_a_lane_timer_ticks_on_its_thread_and_close_ends_the_thread(owner, probe):
    ticks = []
    lane = Lane(owner, 'ticks')
    lane.timer(0.01, lambda: ticks.append(1))
    lane.start()
    spin_until(probe, lambda: len(ticks) >= 5, 5.0, 'five ticks at 100 Hz')
    lane.close()   # returns once the thread has ended: no tick can follow
    assert not lane._thread.is_alive()


def test_a_late_lane_timer_skips_the_ticks_it_missed_instead_of_bursting(owner, probe):
    # As rcl's timers do: a tick that overran five periods is followed by one tick a period
    # on, not by five at once (a burst of stale commands). <= 2 allows one late wake-up.
    import time

    calls = []

    def tick() -> None:
        calls.append(time.monotonic())
        if len(calls) == 3:
            time.sleep(0.1)   # five periods
            calls.append(None)

    lane = Lane(owner, 'late')
    lane.timer(0.02, tick)
    lane.start()
    spin_until(probe, lambda: len(calls) >= 8, 5.0, 'ticks after the late one')
    lane.close()
    slow_end = calls.index(None)
    after = [t for t in calls[slow_end + 1:] if t is not None]
    returned = calls[slow_end - 1] + 0.1
    assert sum(t < returned + 0.01 for t in after) <= 2, [t - returned for t in after]


@pytest.mark.parametrize('with_subscription', [False, True], ids=['monotonic', 'wait set'])
def test_a_paused_lane_calls_no_timer_until_resumed(owner, probe, with_subscription):
    # foxglove_server pauses its forward lane while no client watches: no wake-ups then.
    import time

    ticks = []
    lane = Lane(owner, 'paused')
    lane.timer(0.01, lambda: ticks.append(time.monotonic()))
    if with_subscription:   # a subscription puts the timers on the wait set's path
        lane.subscribe(Float64, 'lane_paused', lambda _: None, 10)
    lane.pause()
    lane.start()
    try:
        spin_until(probe, lambda: lane._thread.is_alive(), 5.0, 'the lane thread')
        time.sleep(0.1)   # ten periods in which a paused lane must not tick
        assert ticks == [] and lane.paused
        resumed = time.monotonic()
        lane.resume()
        spin_until(probe, lambda: len(ticks) >= 3, 5.0, 'ticks after resume')
        assert ticks[0] >= resumed
        lane.pause()
        paused = time.monotonic()
        time.sleep(0.1)
        assert sum(t > paused + 0.005 for t in ticks) == 0, 'a tick after pause'
    finally:
        lane.close()
    assert not lane._thread.is_alive()

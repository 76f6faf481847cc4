"""nodes/common's spin: a node's Done, a stop signal and a shutdown end it at once.

Its wait is a backstop of SPIN_PERIOD_S (1 s), so an end that waited for it would show.
"""

import os
import threading
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from flipper_control.nodes.common import _spin, Done, SPIN_PERIOD_S

pytestmark = [pytest.mark.ros, pytest.mark.beside]


class Finishing(Node):
    """A node that ends by itself, as a replay at the end of its bag."""

    def __init__(self, context: Context) -> None:
        super().__init__('finishing', context=context, start_parameter_services=False)
        self.done = Done()


class FinishingOnEvents(Finishing):
    EVENTS_EXECUTOR = True   # nodes/common._executor: the events executor


@pytest.fixture
def context():
    context = Context()
    rclpy.init(context=context)
    yield context
    context.try_shutdown()


def _spin_until(context: Context, kind: type, end) -> float:
    """Spin a node of kind, call end(node, signal pipe); return the seconds the spin took."""
    node = kind(context)
    stop, (read_end, write_end) = threading.Event(), os.pipe()

    def spin() -> None:
        try:
            _spin([node], stop, read_end, [])
        except ExternalShutdownException:   # a shutdown's end, taken by run_nodes
            pass
    spinner = threading.Thread(target=spin)
    try:
        spinner.start()
        time.sleep(0.2)   # the executor is in its wait (nothing else can be waited on)
        started = time.monotonic()
        end(node, write_end)
        spinner.join(5.0)
        assert not spinner.is_alive(), 'the spin did not end'
        # Detached: destroy_node must not wake the shut-down executor (the spin's futures
        # keep it alive; rclpy's events executor once blocked there with the GIL held).
        assert node.executor is None
        return time.monotonic() - started
    finally:
        node.destroy_node()
        os.close(read_end)
        os.close(write_end)


@pytest.mark.parametrize('kind', [Finishing, FinishingOnEvents])
@pytest.mark.parametrize('end', ['done', 'stop signal', 'shutdown'])
def test_the_spin_ends_at_once_not_at_its_backstop(context, kind, end):
    actions = {'done': lambda node, pipe: threading.Thread(target=node.done.set).start(),
               'stop signal': lambda node, pipe: os.write(pipe, b'\0'),
               'shutdown': lambda node, pipe: context.shutdown()}
    assert _spin_until(context, kind, actions[end]) < SPIN_PERIOD_S / 2


def test_done_wakes_each_waiter_once_set():
    done, woken = Done(), []
    done.on_set(lambda: woken.append(1))
    assert not woken and not done.is_set()
    done.set()
    assert woken == [1] and done.is_set()


class Ticking(Node):
    """A node that runs on, as the estimator beside a recorder in flipper_container."""

    def __init__(self, context: Context) -> None:
        super().__init__('ticking', context=context, start_parameter_services=False)
        self.ticks = 0
        self.create_timer(0.01, self._tick)

    def _tick(self) -> None:
        self.ticks += 1


class TickingOnEvents(Ticking):
    EVENTS_EXECUTOR = True   # with FinishingOnEvents: the events executor for both


@pytest.mark.parametrize('kind, other', [(Finishing, Ticking),
                                         (FinishingOnEvents, TickingOnEvents)])
def test_a_composed_nodes_done_ends_it_alone_and_the_others_spin_on(context, kind, other):
    finishing, ticking = kind(context), other(context)
    finishing.finish = lambda: finished.append(time.monotonic())
    finished, ended = [], []
    stop, (read_end, write_end) = threading.Event(), os.pipe()
    spinner = threading.Thread(target=_spin, args=([ticking, finishing], stop, read_end, ended))
    try:
        spinner.start()
        time.sleep(0.2)
        set_at = time.monotonic()
        finishing.done.set()
        deadline = time.monotonic() + 5.0
        while not finished and time.monotonic() < deadline:
            time.sleep(0.01)
        assert finished and finished[0] - set_at < SPIN_PERIOD_S / 2, 'not finished at once'
        assert ended == [finishing]
        ticks = ticking.ticks
        time.sleep(0.3)
        assert spinner.is_alive() and ticking.ticks > ticks, 'the other node stopped too'
        os.write(write_end, b'\0')   # a stop signal ends the rest
        spinner.join(5.0)
        assert not spinner.is_alive() and len(finished) == 1
    finally:
        for node in (finishing, ticking):
            node.destroy_node()
        os.close(read_end)
        os.close(write_end)


def test_the_spins_wait_future_does_not_grow_with_each_turn(context, monkeypatch):
    # rclpy adds a callback to the future at every spin_once_until_future_complete: one
    # future for the whole spin grew by a callback a turn (301 after 3 s at 100 Hz).
    from flipper_control.nodes import common

    wakes = []
    renew = common._SignalWake.renew
    monkeypatch.setattr(common._SignalWake, 'renew',
                        lambda self: wakes.append(self) or renew(self))
    node = Ticking(context)
    stop, (read_end, write_end) = threading.Event(), os.pipe()
    spinner = threading.Thread(target=_spin, args=([node], stop, read_end, []))
    try:
        spinner.start()
        deadline = time.monotonic() + 5.0
        while node.ticks < 30 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert node.ticks >= 30
        assert len(wakes[-1].ended._callbacks) <= 1
        os.write(write_end, b'\0')
        spinner.join(5.0)
        assert not spinner.is_alive()
    finally:
        node.destroy_node()
        os.close(read_end)
        os.close(write_end)

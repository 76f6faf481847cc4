"""The I/O thread over a real pty against the mock Maestro: slow and silent devices."""

from dataclasses import replace
import os
from pathlib import Path
import threading
import time

from driver_helpers import CALIBRATION, CONFIG, safe_targets
import pytest

from flipper_control.hardware.driver_core import DriverCore, Health, PULSES_OFF
from flipper_control.hardware.driver_io import DriverIO
from flipper_control.hardware.mock_device import MockMaestro
from flipper_control.hardware.mock_server import MockServer
from flipper_control.hardware.protocol import Command
from flipper_control.hardware.pty_port import PtyPort
from flipper_control.hardware.serial_link import SerialLink

pytestmark = pytest.mark.pty


class Bench:
    """Driver core + I/O thread on one end of a pty, the mock device on the other."""

    def __init__(self, tmp_path, reply_latency_s: float, feedback_hz: float = 50.0,
                 config=CONFIG) -> None:
        self.device = MockMaestro(reply_latency_s=reply_latency_s)
        self.device_lock = threading.Lock()
        self.port = PtyPort(str(tmp_path / 'maestro'))
        self.port.open()
        self.server = MockServer(self.device, self.port, self.device_lock)
        self.server.start()
        self.core = DriverCore(CALIBRATION, config)
        self.lock = threading.Lock()
        self.feedback: list[tuple[float, dict]] = []
        self.logs: list[str] = []
        link = SerialLink(str(self.port.link))
        link.open()
        self.core.connected_at(time.monotonic())
        self.io = DriverIO(self.core, link, self.lock, 1.0 / feedback_hz, 0.05,
                           lambda angles: self.feedback.append((time.monotonic(), angles)),
                           lambda level, text: self.logs.append(f'{level}: {text}'))
        self.io.start()
        with self.lock:
            self.core.activate()

    def command(self, swing: float) -> float:
        """Command as servo_driver's command lane does: written on this thread, else a wake."""
        sent = time.monotonic()
        with self.lock:
            self.core.command((1.0, swing, 1.0, swing), sent)
        if not self.io.write_now():
            self.io.wake()
        return sent

    def io_thread_cpu_s(self) -> float:
        """CPU seconds (user + system) the I/O thread has used."""
        fields = self._io_task('stat').rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')

    def io_thread_wakeups(self) -> int:
        """Count the times the I/O thread slept and was woken (voluntary switches)."""
        line = next(line for line in self._io_task('status').splitlines()
                    if line.startswith('voluntary_ctxt_switches'))
        return int(line.split()[1])

    def _io_task(self, name: str) -> str:
        return Path(f'/proc/self/task/{self.io._thread.native_id}/{name}').read_text()

    def frames(self, command: Command) -> list:
        with self.device_lock:
            return [r for r in self.device.received if r.frame.command == command]

    def wait(self, condition, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, f'timed out waiting for {what}; {self.logs}'
            time.sleep(0.002)

    def close(self) -> None:
        self.io.stop()
        self.io.link.close()
        self.server.stop()
        self.port.close()


@pytest.fixture
def make_bench(tmp_path):
    benches = []

    def make(**kwargs) -> Bench:
        benches.append(Bench(tmp_path, **kwargs))
        return benches[-1]
    yield make
    for bench in benches:
        bench.close()


def _latencies(bench: Bench, count: int, period_s: float) -> list[float]:
    """Send count commands with distinct swings; latency until each frame reached the mock."""
    joint = CALIBRATION.joints['left_swing']
    latencies = []
    for index in range(count):
        swing = -0.5 + index * (1.0 / count)
        target = joint.to_target(swing)
        sent = bench.command(swing)
        bench.wait(lambda target=target: any(r.frame.values[1] == target
                               for r in bench.frames(Command.SET_MULTIPLE_TARGETS)[-3:]),
                   1.0, f'command {index}')
        arrived = next(r.stamp for r in reversed(bench.frames(Command.SET_MULTIPLE_TARGETS))
                       if r.frame.values[1] == target)
        latencies.append(arrived - sent)
        time.sleep(period_s)
    return latencies


def test_feedback_reads_every_joint_in_one_exchange_with_a_slow_device(make_bench):
    bench = make_bench(reply_latency_s=0.002)
    bench.command(0.3)
    bench.wait(lambda: len(bench.feedback) >= 10, 3.0, 'ten feedback replies')
    assert abs(bench.feedback[-1][1]['left_swing'] - 0.3) < 0.01
    # 50 Hz of one exchange each: about 10 exchanges in 0.2 s, not 40 single round trips
    start = len(bench.feedback)
    time.sleep(0.5)   # a measurement window: feedback exchanges counted over 0.5 s
    assert 15 <= len(bench.feedback) - start <= 30
    assert bench.core.counters.reply_timeouts == 0 and bench.core.counters.invalid_replies == 0


def test_feedback_rides_with_commands_at_its_own_rate(make_bench):
    # The query goes in the command's write: the device and the I/O thread wake once for
    # both, and the thread only for the replies (it polled every 10 ms before). The driver's
    # defaults: feedback at 20 Hz, the gait's commands at 50 Hz.
    bench = make_bench(reply_latency_s=0.002, feedback_hz=20.0)
    bench.command(0.0)
    bench.wait(lambda: len(bench.feedback) >= 2, 2.0, 'feedback')
    with bench.device_lock:
        bench.device.received.clear()
    start, wakeups = len(bench.feedback), bench.io_thread_wakeups()
    for index in range(50):   # 50 Hz commands for a second, each frame different
        bench.command(-0.3 + index * 0.012)
        time.sleep(0.02)
    wakeups, replies = bench.io_thread_wakeups() - wakeups, len(bench.feedback) - start
    exchanges = bench.frames(Command.GET_ERRORS)   # one per exchange, after its positions
    targets = {r.stamp for r in bench.frames(Command.SET_MULTIPLE_TARGETS)}
    riding = sum(r.stamp in targets for r in exchanges)
    assert 17 <= replies <= 24, replies   # 20 Hz over about 1.05 s: 21
    assert riding >= 0.8 * len(exchanges), (riding, len(exchanges))
    # Polling every 10 ms was over 100 wake-ups in the window (5 per reply); a wait for the
    # GIL counts too, so under load a wake-up for a reply counts about twice.
    assert wakeups <= 3.5 * replies, (wakeups, replies)


def test_commands_are_not_delayed_by_a_slow_or_silent_device(make_bench):
    bench = make_bench(reply_latency_s=0.002)
    slow = _latencies(bench, 30, 0.01)
    bench.device.faults.silent = True
    silent = _latencies(bench, 30, 0.01)
    # Generous bounds for a shared machine (bench/command_latency.py measures the tail); a
    # command waiting on the silent device's reply timeout would take 50 ms or more.
    for latencies in (slow, silent):
        assert sorted(latencies)[len(latencies) // 2] < 0.005 and max(latencies) < 0.05, \
            latencies
    bench.wait(lambda: bench.core.health(time.monotonic())[0] == Health.ERROR, 2.0,
               'the silent device reported as an error')
    assert bench.core.counters.reply_timeouts >= 5


def test_a_silent_device_does_not_make_the_io_thread_spin(make_bench):
    # While a query waits for its reply timeout (50 ms) the next feedback time (20 ms) passes;
    # that time was taken as a deadline, and the thread spun until the timeout.
    bench = make_bench(reply_latency_s=0.002)
    bench.device.faults.silent = True
    bench.wait(lambda: bench.core.counters.reply_timeouts >= 2, 2.0, 'two reply timeouts')
    start, timeouts = bench.io_thread_cpu_s(), bench.core.counters.reply_timeouts
    time.sleep(0.5)   # a measurement window: the thread's CPU over half a silent second
    assert bench.io_thread_cpu_s() - start < 0.1
    assert bench.core.counters.reply_timeouts - timeouts >= 5   # still asking, 50 ms apart


@pytest.mark.parametrize('case', ['silent device', 'slow feedback, short timeout'])
def test_watchdog_fires_on_time(make_bench, case):
    # With 1 Hz feedback the thread sleeps long: the first command must move its wait to
    # the watchdog's deadline (its 0.1 s backstop would be late for a 30 ms timeout).
    config = CONFIG if case == 'silent device' else replace(CONFIG, command_timeout_s=0.03)
    bench = make_bench(reply_latency_s=0.002, config=config,
                       feedback_hz=50.0 if case == 'silent device' else 1.0)
    bench.device.faults.silent = case == 'silent device'
    if not bench.device.faults.silent:   # the first reply: the thread begins a long wait
        bench.wait(lambda: bench.feedback, 2.0, 'the first reply')
    sent = bench.command(0.4)
    bench.wait(lambda: bench.frames(Command.SET_MULTIPLE_TARGETS)
               and bench.frames(Command.SET_MULTIPLE_TARGETS)[-1].frame.values
               == safe_targets(), 1.0, 'the safe pose')
    elapsed = bench.frames(Command.SET_MULTIPLE_TARGETS)[-1].stamp - sent
    assert config.command_timeout_s <= elapsed <= config.command_timeout_s + 0.04, elapsed


def test_estop_reaches_the_device_at_once(make_bench):
    bench = make_bench(reply_latency_s=0.002)
    bench.command(0.4)
    bench.wait(lambda: bench.frames(Command.SET_MULTIPLE_TARGETS), 1.0, 'the command sent')
    start = time.monotonic()
    with bench.lock:
        bench.core.estop('test')
    bench.io.wake()
    bench.wait(lambda: bench.frames(Command.SET_MULTIPLE_TARGETS)[-1].frame.values == PULSES_OFF,
               0.5, 'pulses off')
    assert bench.frames(Command.SET_MULTIPLE_TARGETS)[-1].stamp - start < 0.02


def test_a_vanished_port_is_noticed_and_reconnected_with_setup_and_target(make_bench):
    bench = make_bench(reply_latency_s=0.002)
    bench.command(0.2)
    bench.wait(lambda: len(bench.feedback) >= 2, 2.0, 'feedback')
    bench.port.close()
    bench.wait(lambda: not bench.core.connected, 1.0, 'the link loss')
    with bench.device_lock:
        bench.device.received.clear()
    bench.port.open()
    bench.wait(lambda: bench.core.connected and bench.frames(Command.SET_MULTIPLE_TARGETS),
               5.0, 'reconnect and resend')
    assert bench.frames(Command.SET_SPEED), 'setup frames after the reconnect'
    assert bench.core.counters.disconnects == 1 and bench.io.failure is None

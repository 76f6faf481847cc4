"""The one thread that owns the serial port: targets out, feedback in, reconnect.

ros2_control's read/write cycle, in one thread: callbacks only hand the core new state and
wake this thread, so a slow or silent device costs the feedback path, never a command.
Each cycle: apply the core's time rules, write the newest frame if it changed, send the
feedback queries back to back when due, and wait (select) for replies, a wake-up or the
next deadline: a reply's, the feedback's or the core's next time rule (no polling). A new
target is written as soon as it arrives, even while replies are due: the command lane writes
it itself (write_now), under the port lock this thread holds for every port operation but
its wait, so a command costs no hand-over to this thread. A feedback exchange due within
half a period rides in the command's write, so the device and this thread wake once for
both; without commands the exchanges keep their own times.
"""

from collections.abc import Callable
import math
import os
import select
import threading
import time

from flipper_control.hardware.driver_core import DriverCore
from flipper_control.hardware.errors import MaestroError
from flipper_control.hardware.serial_link import SerialLink

MAX_WAIT_S = 0.1            # a backstop: the waits end at the rules' own deadlines
RECONNECT_POLL_S = 0.02
FEEDBACK_SLACK = 0.5        # of a period: an exchange rides with a command this near its time


class DriverIO:
    """Run `core` against `link` in a thread; `lock` guards the core against callbacks."""

    def __init__(self, core: DriverCore, link: SerialLink, lock: threading.Lock,
                 feedback_period_s: float, reply_timeout_s: float,
                 on_feedback: Callable[[dict[str, float]], None],
                 log: Callable[[str, str], None],
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.core, self.link, self.lock = core, link, lock
        self.feedback_period_s = feedback_period_s
        self.reply_timeout_s = reply_timeout_s
        self.on_feedback, self.log, self.clock = on_feedback, log, clock
        self._wake_read, self._wake_write = os.pipe()
        os.set_blocking(self._wake_write, False)
        self._running = False
        self._thread: threading.Thread | None = None
        self._query_sent_at = 0.0
        # When the query behind the newest valid reply was sent (clock s): a reply to a
        # query sent before some moment proves nothing about the device after it.
        self.answered_query_at = -math.inf
        self._reply = bytearray()
        self._expected = 0              # reply bytes still due; 0 = no query outstanding
        self._reply_deadline = 0.0
        self._next_feedback = 0.0
        self._waiting_until = math.inf   # the end of this thread's wait (under the core lock)
        self.failure: BaseException | None = None
        self._port_lock = threading.Lock()   # the port and the reply state; never over a wait

    # Control from other threads.
    def start(self) -> None:
        self._running = True
        self._thread = threading.Thread(target=self._run, name='servo_io', daemon=True)
        self._thread.start()

    def wake(self) -> None:
        """Make the thread act now (a new command or e-stop) instead of at its next cycle."""
        if self._wake_write < 0:
            return   # stopped
        try:
            os.write(self._wake_write, b'\0')
        except BlockingIOError:
            pass   # a wake-up is already pending

    def write_now(self) -> bool:
        """Write the newest frame from the caller's thread (a new command); False if none was.

        A due feedback query goes in the same write. This thread is woken only if the
        command moved a time rule before the end of its wait (the first command's watchdog);
        if False, the caller wakes it (wake), and its cycle writes what is due.
        """
        with self._port_lock:
            written = self._running and self.link.is_open and self._send(self.clock(), True)
        self.rules_changed()
        return written

    def rules_changed(self) -> None:
        """Wake this thread if a callback moved a core deadline before the end of its wait."""
        with self.lock:
            sooner = self.core.next_rule_at() < self._waiting_until
        if sooner:
            self.wake()

    def stop(self, timeout_s: float = 1.0) -> None:
        self._running = False
        self.wake()
        if self._thread is not None:
            self._thread.join(timeout_s)
        fds, self._wake_read, self._wake_write = (self._wake_read, self._wake_write), -1, -1
        if self._thread is None or not self._thread.is_alive():
            for fd in fds:
                os.close(fd)

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def wait_until(self, condition: Callable[[], bool], timeout_s: float) -> bool:
        """Poll a core condition (under the lock) until true or timeout; for transitions."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                if condition():
                    return True
            time.sleep(0.005)
        return False

    # The thread.
    def _run(self) -> None:
        try:
            while self._running:
                self._cycle()
        except Exception as error:  # a bug must not leave the port silently unattended
            self.failure = error
            self.log('error', f'I/O thread stopped: {type(error).__name__}: {error}')

    def _cycle(self) -> None:
        now = self.clock()
        with self.lock:
            events = self.core.step(now)
        for event in events:   # state changes (e-stop, watchdog): rare, never throttled
            self.log('event', event)
        with self._port_lock:
            was_open = self.link.is_open
            if was_open:
                self._send(now, False)
            else:
                reopened = self._reconnect(now)
        if was_open:
            self._wait(now)
        elif not reopened:
            self._sleep_or_wake(RECONNECT_POLL_S)

    def _reconnect(self, now: float) -> bool:
        """Try to reopen the port; return whether it opened (else the caller sleeps)."""
        if not self.link.try_reconnect(now):
            return False
        self._reply.clear()
        self._expected = 0
        with self.lock:
            self.core.connected_at(now)
        self.log('info', f'connected to {self.link.port}')
        return True

    def _send(self, now: float, riding: bool) -> bool:
        """Write the core's output and a due feedback query at once; True if output was due.

        riding: for a command (write_now): a query goes only with a frame.
        """
        with self.lock:
            data = self.core.output(now)
        query = self._feedback_query(now, riding) if data or not riding else b''
        if (data or query) and self.link.is_open:
            self._guarded(self.link.write, data + query, writing=True)
        return bool(data)

    def _feedback_query(self, now: float, riding: bool) -> bytes:
        """Return the feedback query if an exchange is due (riding: with a command), else b''.

        Each exchange keeps its time on a schedule of the feedback period: one riding with
        a command goes up to half a period early, one alone goes half a period late, so the
        average rate is the feedback rate either way.
        """
        if self._expected and now > self._reply_deadline:
            with self.lock:
                self.core.reply_timeout()
            self._expected = 0
            self._reply.clear()
        slack = FEEDBACK_SLACK * self.feedback_period_s
        due = self._next_feedback + (-slack if riding else slack)
        if self._expected or now < due or now - self._query_sent_at < slack:
            return b''
        self._next_feedback = max(self._next_feedback + self.feedback_period_s, now)
        stray = self._guarded(self.link.read_available)
        if stray:   # bytes nobody asked for: a late reply or a noisy device
            with self.lock:
                self.core.invalid_reply(now)
        if not self.link.is_open:   # that read found the port gone
            return b''
        with self.lock:
            query, self._expected = self.core.feedback_query()
        self._reply.clear()
        self._reply_deadline = now + self.reply_timeout_s
        self._query_sent_at = now
        return query

    def _wait(self, now: float) -> None:
        # While a query is outstanding the next one waits for its reply or its timeout: a
        # feedback time passed meanwhile is no deadline (it made a silent device a busy loop).
        due = self._reply_deadline if self._expected else (
            self._next_feedback + FEEDBACK_SLACK * self.feedback_period_s)
        with self.lock:
            self._waiting_until = min(now + MAX_WAIT_S, due, self.core.next_rule_at())
        timeout = max(0.0, self._waiting_until - self.clock())
        with self._port_lock:
            if not self.link.is_open:
                return
            port = self.link.fileno()
        try:
            ready, _, _ = select.select([self._wake_read, port], [], [], timeout)
        except (OSError, ValueError):   # the command lane's write failed and closed the port
            return
        if self._wake_read in ready:
            os.read(self._wake_read, 4096)
        with self._port_lock:
            if self.link.is_open and port in ready:
                self._take(self._guarded(self.link.read_available, True) or b'')

    def _take(self, data: bytes) -> None:
        now = self.clock()
        if not self._expected:
            if data:
                with self.lock:
                    self.core.invalid_reply(now)
            return
        self._reply += data
        if len(self._reply) < self._expected:
            return
        reply, extra = bytes(self._reply[:self._expected]), len(self._reply) > self._expected
        self._reply.clear()
        self._expected = 0
        with self.lock:
            angles = self.core.feedback_reply(reply, now)
            if extra:
                self.core.invalid_reply(now)
        if angles is not None:
            self.answered_query_at = self._query_sent_at
            self.on_feedback(angles)

    def _guarded(self, operation: Callable, *args, writing: bool = False):
        """Run a port operation; a failure marks the link lost (the port is then closed)."""
        try:
            return operation(*args)
        except MaestroError as error:
            with self.lock:
                if writing:
                    self.core.counters.write_errors += 1
                self.core.link_lost()
            self.link.close()
            self.log('error', f'{error}; reconnecting')
            return None

    def _sleep_or_wake(self, timeout_s: float) -> None:
        ready, _, _ = select.select([self._wake_read], [], [], timeout_s)
        if ready:
            os.read(self._wake_read, 4096)

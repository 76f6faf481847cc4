"""The mock Maestro's serial side: a pty served by a thread, replies sent when they are due.

Reading never waits for a reply to go out: replies wait in a queue for their due time (the
device's reply latency), as a real Maestro keeps taking commands while a USB reply is in
flight. Shared by the mock_hardware node and the benchmarks.
"""

from collections import deque
from collections.abc import Callable
import threading
import time

from flipper_control.hardware.mock_device import MockMaestro
from flipper_control.hardware.pty_port import PtyPort

IDLE_POLL_S = 0.01
STOP_POLL_S = 0.1   # with no reply due the read waits this long: how soon stop() is seen
HOST_QUIET_S = 0.2   # no byte from the host this long: it has let go (its feedback is 50 Hz)


class MockServer:
    """Feed `device` from `port` in a thread; `lock` guards the device against other users."""

    def __init__(self, device: MockMaestro, port: PtyPort, lock: threading.Lock,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.device, self.port, self.lock, self.clock = device, port, lock, clock
        self._due: deque[tuple[float, bytes]] = deque()
        self._running = False
        self._thread: threading.Thread | None = None
        self.last_heard = float('-inf')   # clock() when the host's last bytes arrived

    def start(self) -> None:
        self._running = True
        self._thread = threading.Thread(target=self._run, name='mock_maestro', daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 1.0) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout_s)

    def serve_while_talked_to(self, at_most_s: float) -> None:
        """Keep serving until the host has been quiet HOST_QUIET_S, or at most at_most_s."""
        deadline = self.clock() + at_most_s
        while self.clock() < deadline and self.clock() - self.last_heard < HOST_QUIET_S:
            time.sleep(IDLE_POLL_S)   # the server thread serves meanwhile; this only waits

    def drop_pending(self) -> None:
        """Forget replies not yet sent (the link went down)."""
        self._due.clear()

    def _run(self) -> None:
        while self._running:
            now = self.clock()
            while self._due and self._due[0][0] <= now:
                self.port.write(self._due.popleft()[1])
            timeout = STOP_POLL_S if not self._due else max(0.0, self._due[0][0] - now)
            if not self.port.is_open:
                self._due.clear()
                time.sleep(IDLE_POLL_S)
                continue
            data = self.port.read(timeout)
            if data:
                self.last_heard = self.clock()
                with self.lock:
                    self._due.extend(self.device.feed(data, self.clock()))

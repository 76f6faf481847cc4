"""Playing messages back at their recorded timing, without ROS: the schedule and the waits.

replay (nodes/replay.py) gives the publishing and the /clock; this owns when each happens.
"""

from collections.abc import Callable, Iterable
import threading
import time

CLOCK_PERIOD_S = 0.01   # /clock while waiting for the next message: 100 Hz, as ros2 bag play


def play(messages: Iterable, start_ns: int, rate: float, stop: threading.Event,
         publish: Callable[[object], None],
         tick: Callable[[int], None] | None = None) -> bool:
    """Publish each message at its recorded time; return False if stop came first.

    A message is due (log_time_ns - start_ns) / rate after the call. While waiting,
    tick(bag time in ns) is called every CLOCK_PERIOD_S, so a /clock keeps running between
    sparse messages.
    """
    wall_start = time.monotonic()
    last_tick = -float('inf')
    for message in messages:
        due = wall_start + (message.log_time_ns - start_ns) / 1e9 / rate
        while True:
            now = time.monotonic()
            if stop.is_set():
                return False
            if tick is not None and now - last_tick >= CLOCK_PERIOD_S:
                # Woken late, the clock stops at the message it is about to publish: /clock
                # never runs ahead of the data it times.
                tick(message.log_time_ns - max(int((due - now) * rate * 1e9), 0))
                last_tick = now
            if now >= due:
                break
            stop.wait(min(due - now, CLOCK_PERIOD_S))
        publish(message)
    return True

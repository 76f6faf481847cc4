"""A Maestro emulator core: the device side of the protocol, with servo dynamics and faults.

Time is passed in (feed(data, now), step(now)), so it is tested without sleeping. Like a
real Maestro, Get Position returns the ramped commanded pulse, not a measured shaft angle.
Speed limits are in (0.25 us)/(10 ms), acceleration in (0.25 us)/(10 ms)/(80 ms).
"""

from collections import deque
from dataclasses import dataclass, field
import random

from flipper_control.hardware.protocol import (
    Command,
    Frame,
    FrameParser,
    MaestroErrorBits,
)

TICK_S = 0.010          # speed unit period
ACCEL_PERIOD_S = 0.080  # acceleration unit period


@dataclass
class Channel:
    target: int = 0       # quarter-us; 0 = no pulses
    position: float = 0.0
    velocity: float = 0.0  # quarter-us per 10 ms
    speed: int = 0
    acceleration: int = 0
    home: int = 0
    stuck: bool = False


SLOW_REPLY_S = 0.2   # the 'slow' fault's extra reply delay
DEVICE_FAULTS = ('garbage', 'slow', 'silent', 'stuck_channel')


@dataclass
class Faults:
    garbage: bool = False     # replies replaced by random bytes
    reply_delay_s: float = 0.0   # slow answers
    silent: bool = False      # never answers


@dataclass
class ReceivedFrame:
    stamp: float
    frame: Frame


@dataclass
class MockMaestro:
    """State of an emulated Maestro with channel_count channels."""

    channel_count: int = 12
    crc: bool = False
    device_number: int = 12
    serial_timeout_s: float = 0.0     # 0 = disabled, as shipped
    reply_latency_s: float = 0.0      # per query, in order (docs/hardware.md: USB round trip)
    log_size: int = 100_000
    channels: list[Channel] = field(init=False)
    errors: int = 0
    faults: Faults = field(default_factory=Faults)
    received: deque = field(init=False)

    def __post_init__(self) -> None:
        self.channels = [Channel() for _ in range(self.channel_count)]
        self.received = deque(maxlen=self.log_size)
        self._parser = FrameParser(crc=self.crc, device_number=self.device_number)
        self._last_byte: float | None = None
        self._last_step: float | None = None
        self._timed_out = False
        self._last_reply_due = 0.0

    def feed(self, data: bytes, now: float) -> list[tuple[float, bytes]]:
        """Take received bytes; return replies as (time to send, bytes)."""
        self.step(now)
        self._last_byte = now
        self._timed_out = False
        before = (self._parser.protocol_errors, self._parser.crc_errors)
        replies = []
        for frame in self._parser.feed(data):
            self.received.append(ReceivedFrame(now, frame))
            reply = self._execute(frame)
            if reply and not self.faults.silent:
                if self.faults.garbage:
                    reply = bytes(random.getrandbits(8) for _ in range(len(reply)))
                due = max(now + self.reply_latency_s + self.faults.reply_delay_s,
                          self._last_reply_due)   # replies leave in order
                self._last_reply_due = due
                replies.append((due, reply))
        if self._parser.protocol_errors != before[0]:
            self.errors |= MaestroErrorBits.SERIAL_PROTOCOL
        if self._parser.crc_errors != before[1]:
            self.errors |= MaestroErrorBits.SERIAL_CRC
        return replies

    def _execute(self, frame: Frame) -> bytes:
        command = frame.command
        if command in (Command.SET_TARGET, Command.SET_MULTIPLE_TARGETS):
            for offset, value in enumerate(frame.values):
                self._set_target(frame.channel + offset, value)
        elif command == Command.SET_SPEED:
            self._channel(frame.channel, lambda c: setattr(c, 'speed', frame.values[0]))
        elif command == Command.SET_ACCELERATION:
            self._channel(frame.channel, lambda c: setattr(c, 'acceleration', frame.values[0]))
        elif command == Command.GET_POSITION:
            if 0 <= frame.channel < self.channel_count:
                return round(self.channels[frame.channel].position).to_bytes(2, 'little')
            return b'\x00\x00'
        elif command == Command.GET_MOVING_STATE:
            moving = any(round(c.position) != c.target for c in self.channels if c.target)
            return bytes((1 if moving else 0,))
        elif command == Command.GET_ERRORS:
            value, self.errors = self.errors, 0
            return value.to_bytes(2, 'little')
        elif command == Command.GO_HOME:
            self._go_home()
        return b''

    def _channel(self, index: int, action) -> None:
        if 0 <= index < self.channel_count:
            action(self.channels[index])
        else:
            self.errors |= MaestroErrorBits.SERIAL_PROTOCOL

    def _set_target(self, index: int, value: int) -> None:
        def apply(channel: Channel) -> None:
            channel.target = value
            if value == 0 or channel.position == 0:
                channel.position = float(value)  # pulses start (or stop) at once
                channel.velocity = 0.0
        self._channel(index, apply)

    def _go_home(self) -> None:
        for channel in self.channels:
            channel.target = channel.home
            if channel.home == 0:
                channel.position = 0.0

    def inject(self, fault: str, channel: int = 0) -> None:
        """Start a device fault (DEVICE_FAULTS); ValueError for an unknown one or channel."""
        if fault == 'garbage':
            self.faults.garbage = True
        elif fault == 'slow':
            self.faults.reply_delay_s = SLOW_REPLY_S
        elif fault == 'silent':
            self.faults.silent = True
        elif fault == 'stuck_channel':
            if not 0 <= channel < self.channel_count:
                raise ValueError(f'channel {channel} outside 0..{self.channel_count - 1}')
            self.channels[channel].stuck = True
        else:
            raise ValueError(f'unknown device fault {fault!r}; known: {", ".join(DEVICE_FAULTS)}')

    def clear_faults(self) -> None:
        """End every fault: replies as normal, no channel stuck."""
        self.faults = Faults()
        for channel in self.channels:
            channel.stuck = False

    def step(self, now: float) -> None:
        """Advance the servo outputs to time now (s) under the speed/acceleration limits."""
        if (self.serial_timeout_s > 0 and self._last_byte is not None and not self._timed_out
                and now - self._last_byte > self.serial_timeout_s):
            self.errors |= MaestroErrorBits.SERIAL_TIMEOUT
            self._timed_out = True
            self._go_home()
        if self._last_step is None:
            self._last_step = now
            return
        ticks = max(now - self._last_step, 0.0) / TICK_S
        self._last_step = now
        for channel in self.channels:
            _move(channel, ticks)

    def positions(self) -> list[int]:
        return [round(c.position) for c in self.channels]


def _move(channel: Channel, ticks: float) -> None:
    if channel.stuck or channel.target == 0:
        return
    error = channel.target - channel.position
    if channel.speed == 0 and channel.acceleration == 0:
        channel.position = float(channel.target)
        return
    limit = channel.speed * ticks if channel.speed else abs(error)
    if channel.acceleration:
        channel.velocity = min(channel.velocity + channel.acceleration * ticks * TICK_S
                               / ACCEL_PERIOD_S, channel.speed or float('inf'))
        limit = min(limit, channel.velocity * ticks)
    step = max(-limit, min(limit, error))
    channel.position += step
    if channel.position == channel.target:
        channel.velocity = 0.0

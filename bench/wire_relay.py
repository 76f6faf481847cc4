"""A relay pty between servo_driver and the device: replies delayed, target frames timed.

Run by bench/command_latency.py --relay (its own process, so that it is an independent
probe at the wire): python bench/wire_relay.py DEVICE_LINK RELAY_LINK [--reply-delay-ms 2]

The driver opens RELAY_LINK (a pty); this process opens DEVICE_LINK with pyserial and
forwards every byte the driver writes at once, and every byte the device answers
--reply-delay-ms later (a Mini Maestro's USB round trip). SIGUSR1 makes the device silent for
--silent-s: its answers are dropped, as from a device that stopped answering. Each Set
Multiple Targets frame is recognised from Pololu's documented bytes (user's guide 0J40,
section 5: compact 0x9F N first low high ...; Pololu protocol 0xAA device 0x1F N first ...),
by this file's own scanner, not the package's parser, and printed on stdout when its last
byte arrives: `<CLOCK_MONOTONIC ns> <first channel> <target> ...`.
"""

import argparse
from collections import deque
import os
import pty
import select
import signal
import sys
import time
import tty

import serial

SET_MULTIPLE_TARGETS = 0x9F
POLOLU_START = 0xAA


class TargetFrameScanner:
    """Pick Set Multiple Targets frames out of the driver's byte stream.

    Any other command is skipped byte by byte: its data bytes have the MSB clear, so they
    never look like a start.
    """

    def __init__(self, crc: bool) -> None:
        self.crc = crc
        self.buffer = bytearray()

    def feed(self, data: bytes) -> list[list[int]]:
        """Return [first channel, targets...] of each frame completed by data."""
        self.buffer += data
        frames = []
        while self.buffer:
            start = self._frame_start()
            if start is None:
                self.buffer.clear()
                break
            del self.buffer[:start]
            header = 3 if self.buffer[0] == POLOLU_START else 1
            if len(self.buffer) < header + 2:
                break
            count, first = self.buffer[header], self.buffer[header + 1]
            end = header + 2 + 2 * count + (1 if self.crc else 0)
            if len(self.buffer) < end:
                break
            body = self.buffer[header + 2: header + 2 + 2 * count]
            frames.append([first, *(body[i] | body[i + 1] << 7 for i in range(0, len(body), 2))])
            del self.buffer[:end]
        return frames

    def _frame_start(self) -> int | None:
        for index, byte in enumerate(self.buffer):
            if byte == SET_MULTIPLE_TARGETS:
                return index
            if byte == POLOLU_START and (len(self.buffer) < index + 3
                                         or self.buffer[index + 2] == SET_MULTIPLE_TARGETS & 0x7F):
                return index
        return None


def open_relay_pty(link: str) -> int:
    """Open a raw pty whose slave the driver opens through `link`; return the master fd."""
    master, slave = pty.openpty()
    tty.setraw(slave)
    if os.path.lexists(link):
        os.unlink(link)
    os.symlink(os.ttyname(slave), link)
    return master


def relay(device: serial.Serial, master: int, delay_s: float, silent_s: float,
          crc: bool) -> None:
    scanner = TargetFrameScanner(crc)
    pending: deque[tuple[float, bytes]] = deque()
    silent_until = [0.0]
    signal.signal(signal.SIGUSR1, lambda *_: silent_until.__setitem__(
        0, time.monotonic() + silent_s))
    stopping = []
    for number in (signal.SIGTERM, signal.SIGINT):
        signal.signal(number, lambda *_: stopping.append(True))
    while not stopping:
        now = time.monotonic()
        while pending and pending[0][0] <= now:
            os.write(master, pending.popleft()[1])
        timeout = max(0.0, pending[0][0] - now) if pending else 0.05
        try:
            ready, _, _ = select.select([master, device.fd], [], [], timeout)
        except InterruptedError:
            continue
        if master in ready:
            try:
                data = os.read(master, 4096)
            except OSError:   # the driver closed the port (it reopens it)
                data = b''
                time.sleep(0.01)
            stamp = time.monotonic_ns()
            if data:
                device.write(data)
                for frame in scanner.feed(data):
                    sys.stdout.write(f'{stamp} {" ".join(map(str, frame))}\n')
                sys.stdout.flush()
        if device.fd in ready:
            answer = device.read(device.in_waiting or 1)
            if time.monotonic() >= silent_until[0]:
                pending.append((time.monotonic() + delay_s, answer))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('device_link')
    parser.add_argument('relay_link')
    parser.add_argument('--reply-delay-ms', type=float, default=2.0)
    parser.add_argument('--silent-s', type=float, default=5.0,
                        help='how long the device stays silent after a SIGUSR1')
    parser.add_argument('--crc', action='store_true', help='frames end with a CRC-7 byte')
    args = parser.parse_args()
    try:
        device = serial.Serial(args.device_link, timeout=0)
    except serial.SerialException as error:
        sys.exit(f'wire_relay: cannot open the device: {error}')
    try:
        master = open_relay_pty(args.relay_link)
    except OSError as error:
        device.close()
        sys.exit(f'wire_relay: cannot make the relay link {args.relay_link}: {error.strerror}')
    try:
        relay(device, master, args.reply_delay_ms * 1e-3, args.silent_s, args.crc)
    finally:
        os.close(master)
        device.close()
        if os.path.islink(args.relay_link):
            os.unlink(args.relay_link)


if __name__ == '__main__':
    main()

"""A serial port (pyserial) with read/write timeouts, exact reads and bounded reconnect."""

import errno
import os
import select
import termios
import time

import serial

from flipper_control.hardware.errors import MaestroTimeout, SerialLinkError

# What a vanished or broken port raises: OS errors, pyserial's, and termios' own (tcflush).
PORT_ERRORS = (OSError, serial.SerialException, termios.error)
BAUD_RANGE = (9600, 200000)   # what the Maestro's UART takes; its USB port ignores the rate


class SerialLink:
    """Owns one port; open() raises SerialLinkError naming the port and the reason."""

    def __init__(self, port: str, baud: int = 115200, timeout_s: float = 0.05,
                 backoff_min_s: float = 0.1, backoff_max_s: float = 2.0) -> None:
        self.port = port
        self.baud = baud
        self.timeout_s = timeout_s
        self.backoff_min_s = backoff_min_s
        self.backoff_max_s = backoff_max_s
        self._serial: serial.Serial | None = None
        self._backoff = backoff_min_s
        self._next_attempt = 0.0
        self.reconnects = 0

    @property
    def is_open(self) -> bool:
        return self._serial is not None and self._serial.is_open

    def open(self) -> None:
        try:
            self._serial = serial.Serial(self.port, self.baud, timeout=self.timeout_s,
                                         write_timeout=self.timeout_s, exclusive=True)
        except serial.SerialException as error:
            self._serial = None
            raise SerialLinkError(f'cannot open serial port {self.port}: '
                                  f'{_reason(error)}') from error
        self._serial.reset_input_buffer()
        self._backoff = self.backoff_min_s

    def close(self) -> None:
        if self._serial is not None:
            try:
                self._serial.close()
            except PORT_ERRORS:
                pass
        self._serial = None

    def try_reconnect(self, now: float | None = None) -> bool:
        """One reconnect attempt if the backoff allows; True when the port is open again."""
        now = time.monotonic() if now is None else now
        if self.is_open:
            return True
        if now < self._next_attempt:
            return False
        try:
            self.open()
        except SerialLinkError:
            self._backoff = min(self._backoff * 2, self.backoff_max_s)
            self._next_attempt = now + self._backoff
            return False
        self.reconnects += 1
        return True

    def write(self, data: bytes) -> None:
        """Write every byte within timeout_s or raise SerialLinkError (the port is then closed).

        Not pyserial's write: with a write timeout it raised "Write timeout" after a write
        that had completed whenever the call took longer than the timeout (a thread that got
        the GIL back late), which closed a working link under load. Here a write fails only
        if bytes are still unwritten at the deadline: a device that stopped reading.
        """
        if not self.is_open:
            raise SerialLinkError(f'serial port {self.port} is not open')
        try:
            left = self._write_until(data, time.monotonic() + self.timeout_s)
        except PORT_ERRORS as error:
            self.close()
            raise SerialLinkError(f'{self.port}: write failed: {error}') from error
        if left:
            self.close()
            raise SerialLinkError(f'{self.port}: wrote {len(data) - left} of {len(data)} '
                                  f'bytes in {self.timeout_s:g} s')

    def _write_until(self, data: bytes, deadline: float) -> int:
        """Write what the port takes (pyserial opens it non-blocking) until deadline.

        Return the number of bytes left unwritten.
        """
        port, view = self._serial.fileno(), memoryview(data)
        while view:
            try:
                view = view[os.write(port, view):]
            except BlockingIOError:
                pass
            wait_s = max(0.0, deadline - time.monotonic())
            if view and not select.select([], [port], [], wait_s)[1]:
                break
        return len(view)

    def read_exactly(self, count: int) -> bytes:
        """Read count bytes or raise MaestroTimeout after the read timeout."""
        if not self.is_open:
            raise SerialLinkError(f'serial port {self.port} is not open')
        try:
            data = self._serial.read(count)
        except PORT_ERRORS as error:
            self.close()
            raise SerialLinkError(f'{self.port}: read failed: {error}') from error
        if len(data) != count:
            raise MaestroTimeout(f'{self.port}: expected {count} reply bytes within '
                                 f'{self.timeout_s:g} s, got {len(data)}')
        return data

    def fileno(self) -> int:
        """Return the port's file descriptor, for select() in the I/O thread."""
        if not self.is_open:
            raise SerialLinkError(f'serial port {self.port} is not open')
        return self._serial.fileno()

    def read_available(self, readable: bool = False) -> bytes:
        """Whatever bytes have arrived, without waiting (b'' if none).

        readable: select() said the port is readable. A hung-up port is readable with
        nothing waiting; reading then raises, so the caller sees the port vanish.
        """
        if not self.is_open:
            raise SerialLinkError(f'serial port {self.port} is not open')
        try:
            waiting = self._serial.in_waiting
            if waiting or readable:
                return self._serial.read(max(waiting, 1))
            return b''
        except PORT_ERRORS as error:
            self.close()
            raise SerialLinkError(f'{self.port}: read failed: {error}') from error

    def discard_input(self) -> None:
        if self.is_open:
            try:
                self._serial.reset_input_buffer()
            except PORT_ERRORS:
                self.close()


def _reason(error: serial.SerialException) -> str:
    code = getattr(error, 'errno', None)
    if code == errno.ENOENT:
        return 'no such device (is it plugged in? is the mock running?)'
    if code == errno.EACCES:
        return 'permission denied (add your user to the dialout group)'
    if code in (errno.EBUSY, errno.EAGAIN) or 'lock' in str(error).lower():
        return 'port is busy (another program has it open)'
    return str(error)

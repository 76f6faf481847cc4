"""A pseudo-terminal that looks like a serial device, with a stable symlink to it."""

import os
from pathlib import Path
import select
import tty

MOCK_LINK = '/tmp/flipper_maestro'   # the mock's symlink for the root namespace


def mock_link_path(robot: str = '') -> str:
    """Return the mock's symlink for a robot name (namespace.robot_name): one per robot."""
    return f'{MOCK_LINK}_{robot}' if robot else MOCK_LINK


class PtyPort:
    """Device side (master fd) of a pty; clients open `link` with pyserial."""

    def __init__(self, link: str) -> None:
        self.link = Path(link)
        self._master: int | None = None
        self._slave: int | None = None

    @property
    def is_open(self) -> bool:
        return self._master is not None

    def open(self) -> str:
        """Create the pty and point the symlink at it; return the device path."""
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        device = os.ttyname(self._slave)
        if self.link.is_symlink() or self.link.exists():
            self.link.unlink()
        self.link.symlink_to(device)
        return device

    def close(self) -> None:
        """Close both ends (clients see the port vanish) and remove the symlink."""
        for fd in (self._master, self._slave):
            if fd is not None:
                os.close(fd)
        self._master = self._slave = None
        if self.link.is_symlink():
            self.link.unlink()

    def read(self, timeout_s: float) -> bytes:
        """Bytes the client wrote, or b'' after timeout_s."""
        if self._master is None:
            return b''
        try:  # the port may be closed by a fault injection while we wait
            ready, _, _ = select.select([self._master], [], [], timeout_s)
            return os.read(self._master, 4096) if ready else b''
        except (OSError, TypeError, ValueError):
            return b''

    def write(self, data: bytes) -> None:
        """Send bytes to the client; dropped if the port was closed meanwhile."""
        try:
            if self._master is not None:
                os.write(self._master, data)
        except OSError:
            pass

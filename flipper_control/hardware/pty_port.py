"""A pseudo-terminal that looks like a serial device, with a stable symlink to it."""

import os
from pathlib import Path
import select
import tty

from flipper_control.hardware.errors import SerialLinkError

PTY_DIR = Path('/dev/pts')   # where os.openpty's devices live on Linux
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
        """Create the pty and point the symlink at it; return the device path.

        Raise SerialLinkError, before creating anything, if the link path is not ours to
        replace (see check_link).
        """
        self.check_link()
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        device = os.ttyname(self._slave)
        if self.link.is_symlink():
            self.link.unlink()
        self.link.symlink_to(device)
        return device

    def check_link(self) -> None:
        """Allow only a free path, a dangling symlink or a symlink to a pty (a mock's).

        A user's file, directory or a link to either is never replaced or deleted.
        """
        link = self.link
        if not link.is_symlink():
            if link.exists():
                kind = 'directory' if link.is_dir() else 'file'
                raise SerialLinkError(f'mock link {link} is an existing {kind}, not a symlink '
                                      'the mock made: choose another path')
            return
        target = Path(os.readlink(link))
        if link.exists() and target.parent != PTY_DIR:
            raise SerialLinkError(f'mock link {link} points at {target}, not at a pty: '
                                  'choose another path')

    def close(self) -> None:
        """Close both ends (clients see the port vanish) and remove the symlink."""
        device = os.ttyname(self._slave) if self._slave is not None else None
        for fd in (self._master, self._slave):
            if fd is not None:
                os.close(fd)
        self._master = self._slave = None
        if device and self.link.is_symlink() and os.readlink(self.link) == device:
            self.link.unlink()   # only our own link: another mock may have taken the path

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

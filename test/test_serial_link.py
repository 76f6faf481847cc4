"""SerialLink (pyserial) against the mock device core on a real pseudo-terminal."""

import sys
import threading
import time

import pytest

from flipper_control.hardware.errors import MaestroTimeout, SerialLinkError
from flipper_control.hardware.mock_device import MockMaestro
from flipper_control.hardware.protocol import Command, decode_u16, encode, Frame
from flipper_control.hardware.pty_port import PtyPort
from flipper_control.hardware.serial_link import SerialLink

pytestmark = pytest.mark.pty


@pytest.fixture
def device(tmp_path):
    """Serve a MockMaestro on a pty from a thread; yield (port, device)."""
    port = PtyPort(str(tmp_path / 'maestro'))
    port.open()
    maestro = MockMaestro()
    running = True

    def serve() -> None:
        while running:
            data = port.read(0.01)
            for _, reply in maestro.feed(data, time.monotonic()) if data else ():
                port.write(reply)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield port, maestro
    running = False
    thread.join(1.0)
    port.close()


def test_round_trip_over_the_pty(device):
    port, maestro = device
    link = SerialLink(str(port.link))
    link.open()
    link.write(encode(Frame(Command.SET_TARGET, 3, (6000,))))
    link.write(encode(Frame(Command.GET_POSITION, 3)))
    assert decode_u16(link.read_exactly(2)) == 6000
    link.close()


def test_missing_port_is_named(tmp_path):
    with pytest.raises(SerialLinkError, match=f'cannot open serial port {tmp_path}/none: no such'):
        SerialLink(str(tmp_path / 'none')).open()


def test_busy_port_is_reported(device):
    port, _ = device
    first = SerialLink(str(port.link))
    first.open()
    with pytest.raises(SerialLinkError, match='busy'):
        SerialLink(str(port.link)).open()
    first.close()


def test_silent_device_times_out(device):
    port, maestro = device
    maestro.faults.silent = True
    link = SerialLink(str(port.link), timeout_s=0.05)
    link.open()
    link.write(encode(Frame(Command.GET_ERRORS)))
    with pytest.raises(MaestroTimeout, match='expected 2 reply bytes'):
        link.read_exactly(2)


def test_reconnect_backs_off_and_recovers(device, tmp_path):
    port, _ = device
    link = SerialLink(str(port.link), backoff_min_s=0.1, backoff_max_s=0.4)
    link.open()
    port.close()
    with pytest.raises(SerialLinkError):
        for _ in range(3):   # the first write after the pty vanished may still succeed
            link.write(b'\x84\x00\x70\x2e')
            time.sleep(0.01)
    assert not link.is_open
    link.discard_input()                            # no error once closed
    assert not link.try_reconnect(now=0.0)          # port still gone: backoff 0.2 s
    assert not link.try_reconnect(now=0.1)          # inside the backoff: no attempt
    port.open()
    assert link.try_reconnect(now=0.25) and link.reconnects == 1


def test_discarding_input_on_a_vanished_port_never_raises(device):
    port, _ = device
    link = SerialLink(str(port.link))
    link.open()
    port.close()
    link.discard_input()   # tcflush on a hung-up pty may raise termios.error (EIO): caught
    with pytest.raises(SerialLinkError):
        for _ in range(3):
            link.write(b'\x84\x00\x70\x2e')
            time.sleep(0.01)
    assert not link.is_open


@pytest.mark.parametrize('kind', ['file', 'directory', 'link_to_a_file'])
def test_the_mock_never_replaces_or_deletes_a_users_path(tmp_path, kind):
    link = tmp_path / 'maestro'
    mine = tmp_path / 'notes.txt'
    mine.write_text('pool log')
    {'file': lambda: link.write_text('calibration'), 'directory': link.mkdir,
     'link_to_a_file': lambda: link.symlink_to(mine)}[kind]()
    port = PtyPort(str(link))
    with pytest.raises(SerialLinkError, match=f'mock link {link} (is an existing|points at)'):
        port.open()
    port.close()
    assert not port.is_open and mine.read_text() == 'pool log'
    assert link.is_dir() if kind == 'directory' else (link.exists() or link.is_symlink())
    if kind == 'file':
        assert link.read_text() == 'calibration'


@pytest.mark.parametrize('stale', ['dangling', 'an_old_pty'])
def test_a_stale_link_is_replaced_and_only_our_own_link_removed(tmp_path, stale):
    link = tmp_path / 'maestro'
    old = PtyPort(str(link))
    if stale == 'dangling':
        link.symlink_to(tmp_path / 'gone')
    else:
        old.open()
    port = PtyPort(str(link))
    device = port.open()
    assert str(link.readlink()) == device
    old.close()   # the old mock ending must not take the new mock's link away
    assert link.is_symlink()
    port.close()
    assert not link.is_symlink()


@pytest.fixture
def unread_port(tmp_path):
    """Yield a pty nobody reads: the device end of a board that stopped taking bytes."""
    port = PtyPort(str(tmp_path / 'stuck'))
    port.open()
    yield port
    port.close()


def test_a_device_that_stops_reading_fails_the_write_in_its_timeout(unread_port):
    link = SerialLink(str(unread_port.link), timeout_s=0.05)
    link.open()
    started = time.monotonic()
    with pytest.raises(SerialLinkError, match=r'wrote \d+ of 1000000 bytes in 0.05 s'):
        link.write(bytes(1_000_000))
    assert time.monotonic() - started < 1.0 and not link.is_open


def test_a_complete_write_is_no_timeout_when_the_gil_came_back_late(device):
    # pyserial's own write raised "Write timeout" after writing every byte when the call
    # took longer than the timeout: here a thread holds the GIL for 0.2 s at a time, so
    # the writer gets it back late after each os.write. Under load that closed a good link.
    port, maestro = device
    link = SerialLink(str(port.link), timeout_s=0.05)
    link.open()
    running, interval = True, sys.getswitchinterval()

    def hold_the_gil() -> None:
        while running:
            pass
    sys.setswitchinterval(0.2)
    holder = threading.Thread(target=hold_the_gil, daemon=True)
    try:
        holder.start()
        for index in range(5):
            link.write(encode(Frame(Command.SET_TARGET, 3, (4000 + index,))))
    finally:
        running = False
        sys.setswitchinterval(interval)
        holder.join(2.0)
    assert link.is_open
    deadline = time.monotonic() + 2.0
    while [r.frame.values[0] for r in maestro.received] != [4000, 4001, 4002, 4003, 4004]:
        assert time.monotonic() < deadline, [r.frame for r in maestro.received]
        time.sleep(0.01)   # the device thread takes the bytes

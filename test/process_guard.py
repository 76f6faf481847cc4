"""pytest plugin: no test leaves a process behind.

Every process a test starts inherits FLIPPER_TEST_SESSION (set here) and the session's
ROS_DOMAIN_ID. After each test's teardown, one that started during the test and is still
alive fails the test, named, and is killed. A process started under a module fixture may
outlive its test; it is checked when the module's fixtures are torn down, charged to the
test it started in.
"""

import os
from pathlib import Path
import signal

import pytest

SESSION_ENV = 'FLIPPER_TEST_SESSION'
# A job started for the session in the background (the workspace build) carries this; the
# test that owns it waits for it and kills it on failure.
BACKGROUND_ENV = 'FLIPPER_TEST_BACKGROUND'
os.environ[SESSION_ENV] = str(os.getpid())   # per process: each xdist worker has its own


def _ours(pid: int, background: bool = False) -> str | None:
    """Return a live process's command line if it carries this session's marks, else None.

    A background job's processes count only if background is set.
    """
    try:
        environ = Path(f'/proc/{pid}/environ').read_bytes().split(b'\0')
        if Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0] == 'Z':
            return None
        cmdline = Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode(
            errors='replace').strip()
    except (OSError, IndexError):
        return None
    marks = {f'{SESSION_ENV}={os.environ[SESSION_ENV]}'.encode()}
    if 'ROS_DOMAIN_ID' in os.environ:
        marks.add(f'ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]}'.encode())
    if not background and f'{BACKGROUND_ENV}=1'.encode() in environ:
        return None
    return cmdline if marks & set(environ) else None


def session_processes(background: bool = False) -> dict[int, str]:
    """PID -> command line of every live process of this test session but pytest itself."""
    found = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            if (cmdline := _ours(int(entry.name), background)) is not None:
                found[int(entry.name)] = cmdline
    return found


_before: dict[int, int | None] = {}   # pid -> start time of the processes before the test


def _started_at(pid: int) -> int | None:
    """Return a process's start time (ticks since boot): a reused pid is another process."""
    try:
        return int(Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[19])
    except (OSError, IndexError, ValueError):
        return None
_pending: dict[int, tuple[str, str]] = {}   # pid -> (test that started it, command line)


def _kill(pids) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_setup(item: pytest.Item):
    _before.clear()
    _before.update({pid: _started_at(pid) for pid in session_processes()})
    return (yield)


@pytest.hookimpl(wrapper=True, trylast=True)
def pytest_runtest_teardown(item: pytest.Item, nextitem: pytest.Item | None):
    result = yield
    alive = session_processes()
    for pid, cmdline in alive.items():
        if pid not in _pending and (pid not in _before or _before[pid] != _started_at(pid)):
            _pending[pid] = (item.nodeid, cmdline)
    module_ends = nextitem is None or nextitem.module is not item.module
    overdue = {pid: started for pid, started in _pending.items()
               if pid in alive and (module_ends or started[0] == item.nodeid and not
                                    _module_scoped_fixtures_active(item))}
    for pid in [p for p in _pending if p not in alive]:
        del _pending[pid]
    if overdue:
        _kill(overdue)
        for pid in overdue:
            _pending.pop(pid, None)
        pytest.fail('processes left running (killed now): ' + '; '.join(
            f'pid {pid} started in {test}: {cmdline}'
            for pid, (test, cmdline) in overdue.items()), pytrace=False)
    return result


def _module_scoped_fixtures_active(item: pytest.Item) -> bool:
    """Whether a fixture of module or wider scope (one that may own a process) is in use."""
    return any(defs[-1].scope in ('module', 'package', 'session')
               for name, defs in item._fixtureinfo.name2fixturedefs.items() if defs)


def pytest_sessionfinish(session: pytest.Session) -> None:
    """Kill whatever of the session is still running when pytest ends (already reported)."""
    _kill(session_processes(background=True))

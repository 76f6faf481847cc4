"""Two workers (pytest-xdist, scripts/test.sh): timed tests on one, the rest beside them.

The timed tests run on one worker, in order. A timed test bounds a latency or a period (a
watchdog, a park, a stroke's phases); with timed tests on both cores, latencies reached
0.2 s and such tests failed. The unit and install layers and the `beside` modules bound
nothing: they run on the second worker, at a lower CPU priority while they run, so they
take what the timed tests leave of the two cores.

xdist's own loadgroup does not group under pytest 9 (the group suffix it adds to node ids
no longer reaches its scheduler), so the split is a scheduler of ours: xdist's loadscope
with one scope for every timed test. Each worker writes the untimed node ids it collected
to a file its controller reads (the controller collects nothing).
"""

import json
import os
from pathlib import Path

import pytest

BESIDE_MARKERS = ('unit', 'install', 'beside')
BESIDE_NICENESS = 19   # the timed tests first, always
TIMED_SCOPE = 'timed'

_beside: set[str] = set()


def _beside_file(controller_pid: int) -> Path:
    return Path(f'/tmp/flipper_control_beside_{controller_pid}.json')


def under_workers() -> bool:
    return bool(os.environ.get('PYTEST_XDIST_WORKER'))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    _beside.update(item.nodeid for item in items
                   if any(item.get_closest_marker(name) for name in BESIDE_MARKERS))
    if under_workers():   # every worker collects every test: the same list from each
        path = _beside_file(os.getppid())
        draft = path.with_suffix(f'.{os.getpid()}')
        draft.write_text(json.dumps(sorted(_beside)))
        draft.replace(path)


def pytest_runtest_logstart(nodeid: str, location) -> None:
    """Lower this worker's priority for an untimed test, restore it for a timed one."""
    if not under_workers():
        return
    try:   # back to 0 needs root (CI's and the developers' machines run as root)
        os.setpriority(os.PRIO_PROCESS, 0, BESIDE_NICENESS if nodeid in _beside else 0)
    except PermissionError:
        pass


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config: pytest.Config, log):
    from xdist.scheduler import LoadScopeScheduling

    class TimedApart(LoadScopeScheduling):
        """loadscope: every timed test in one scope, each untimed module in its own."""

        def _split_scope(self, nodeid: str) -> str:
            if not _beside:
                path = _beside_file(os.getpid())
                _beside.update(json.loads(path.read_text()))
                path.unlink(missing_ok=True)
            return nodeid.rsplit('::', 1)[0] if nodeid in _beside else TIMED_SCOPE

    return TimedApart(config, log)

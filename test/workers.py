"""Two workers (pytest-xdist, scripts/test.sh): timed tests on one, the rest beside them.

The timed tests run on one worker, in order. A timed test bounds a latency or a period (a
watchdog, a park, a stroke's phases); with timed tests on both cores, latencies reached
0.2 s and such tests failed. The unit and install layers and the `beside` modules bound
nothing: they run on the second worker under SCHED_IDLE (their child processes too), so
they take only what the timed tests leave of the two cores; at nice 10 and at nice 19
bringup's stop in a timed test still took 3.6 s and 2.8 s, against 1.3-1.6 s alone.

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
    """Run an untimed test (and what it starts) only on idle CPU; a timed one normally."""
    if not under_workers():
        return
    policy = os.SCHED_IDLE if nodeid in _beside else os.SCHED_OTHER
    try:
        os.sched_setscheduler(0, policy, os.sched_param(0))
    except PermissionError:   # leaving SCHED_IDLE may need root (CI's and ours are root)
        pass


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config: pytest.Config, log):
    from xdist.scheduler import LoadScopeScheduling

    class TimedApart(LoadScopeScheduling):
        """loadscope: every timed test in one scope, on a worker of its own.

        The worker that takes the timed scope takes untimed ones only after it, and the
        other worker only untimed ones: no worker goes back from SCHED_IDLE to a timed test
        (threads it started while idle, a DDS participant's, would stay idle).
        """

        timed_node = None

        def _split_scope(self, nodeid: str) -> str:
            if not _beside:
                path = _beside_file(os.getpid())
                _beside.update(json.loads(path.read_text()))
                path.unlink(missing_ok=True)
            return nodeid.rsplit('::', 1)[0] if nodeid in _beside else TIMED_SCOPE

        def _assign_work_unit(self, node) -> None:
            if TIMED_SCOPE in self.workqueue and self.timed_node in (None, node):
                self.timed_node = node
                self.workqueue.move_to_end(TIMED_SCOPE, last=False)
            elif next(iter(self.workqueue)) == TIMED_SCOPE:
                self.workqueue.move_to_end(TIMED_SCOPE)   # for the timed worker alone
                if next(iter(self.workqueue)) == TIMED_SCOPE:
                    return
            super()._assign_work_unit(node)

    return TimedApart(config, log)

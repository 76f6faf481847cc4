"""Test session isolation: a ROS domain of its own, discovery kept on this host."""

import fcntl
import os
from pathlib import Path
import random

# Every test fails that leaves a process of this session running (test/process_guard.py).
from process_guard import (  # noqa: F401 (hooks, found by name)
    pytest_runtest_setup,
    pytest_runtest_teardown,
    pytest_sessionfinish,
)
import pytest
from workers import (  # noqa: F401 (hooks, found by name)
    pytest_collection_modifyitems,
    pytest_runtest_logstart,
    pytest_xdist_make_scheduler,
    under_workers,
)

from flipper_control.dds import configure_dds

_DOMAIN_LOCK_DIR = Path('/tmp/flipper_control_domains')


def _reserve_domain_id() -> tuple[int, object]:
    """Hold a lock on a free ROS domain id so parallel sessions on one host never share DDS."""
    _DOMAIN_LOCK_DIR.mkdir(exist_ok=True)
    candidates = list(range(1, 101))
    random.shuffle(candidates)
    for domain_id in candidates:
        handle = open(_DOMAIN_LOCK_DIR / f'{domain_id}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        return domain_id, handle
    raise RuntimeError('no free ROS domain id in 1..100 on this host')


# Set at import, before any test creates a context or starts a subprocess.
ROS_DOMAIN_ID, _domain_lock = _reserve_domain_id()
os.environ['ROS_DOMAIN_ID'] = str(ROS_DOMAIN_ID)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
configure_dds()   # the test process's participants as our processes' (no SHM, 0.5 s)


def _interfaces_built() -> bool:
    try:
        from flipper_interfaces_msgs.msg import FlipperCommand  # noqa: F401
    except ImportError:
        return False
    return True


INTERFACES_BUILT = _interfaces_built()
_left_out: list[str] = []


def pytest_ignore_collect(collection_path: Path, config: pytest.Config) -> bool | None:
    """Without the colcon install tree, leave out the modules that need it to import.

    The unit tests (`-m unit`) then run on a fresh clone with only the venv; every other
    module needs scripts/setup.sh's build, and is named in the report header as left out.
    With `-m unit`, a module that never names the unit marker is not imported at all.
    """
    if collection_path.suffix != '.py' or not collection_path.name.startswith('test_'):
        return None
    if config.option.markexpr == 'unit' and 'mark.unit' not in collection_path.read_text():
        return True   # no unit test in it: `-m unit` need not import it (rclpy, DDS, ...)
    if INTERFACES_BUILT:
        return None
    import importlib
    try:
        importlib.import_module(collection_path.stem)
    except (ImportError, OSError, AttributeError) as error:   # OSError: no AMENT_PREFIX_PATH
        if not any(word in str(error) for word in ('flipper_interfaces_msgs', 'AMENT_PREFIX')):
            raise
        _left_out.append(collection_path.stem)
        return True
    return None


def pytest_report_header(config: pytest.Config) -> str:
    header = f'ROS_DOMAIN_ID={ROS_DOMAIN_ID} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST'
    if not INTERFACES_BUILT:
        header += ('\nno colcon install tree (flipper_interfaces_msgs not built): only modules '
                   'that import without it are collected; scripts/setup.sh builds it')
    return header


def _node_on_own_context(name: str):
    """Yield a node on a fresh rclpy context of its own; everything is shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node(name[:45].replace('[', '_').replace(']', '_').replace('-', '_')
                             .replace('.', '_'), context=context)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


@pytest.fixture
def ros_node(request: pytest.FixtureRequest):
    """Yield a test's own node (own context: one DDS participant) to talk to processes."""
    yield from _node_on_own_context(f'test_{request.node.name}')


@pytest.fixture(scope='module')
def module_ros_node(request: pytest.FixtureRequest):
    """Yield one node for a whole module: discovery of the processes it watches is paid once."""
    yield from _node_on_own_context(f'test_{request.module.__name__}')


@pytest.fixture(scope='module')
def graph():
    """Yield the module's in-process rig (test/inprocess.py): own context, executor thread."""
    from inprocess import close_graph, open_graph

    rig = open_graph()
    try:
        yield rig
    finally:
        close_graph(rig)


@pytest.fixture
def probe(graph):
    """Yield the rig's probe node for one test; stop the nodes the test started after it."""
    module_nodes = len(graph.nodes)   # a module fixture's node set stays up
    graph.forget_log()                # what process tests before it logged is not its own
    try:
        yield graph.probe
    finally:
        graph.reset(keep=module_nodes)


def pytest_collection_finish(session: pytest.Session) -> None:
    """Start each selected module's background job (start_in_background), e.g. a build.

    It runs at the lowest CPU priority while the other tests run; the module's test then
    collects its result.
    """
    if under_workers():   # each worker collects every test: the test's fixture starts it
        return
    started = set()
    for item in session.items:
        start = getattr(item.module, 'start_in_background', None)
        if start is not None and item.module not in started:
            started.add(item.module)
            start()


@pytest.fixture
def small_disk(tmp_path):
    """Mount a 2 MiB filesystem (tmpfs; needs root, as CI has) for one test."""
    import subprocess

    mount = tmp_path / 'disk'
    mount.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=2m', 'tmpfs', str(mount)],
                          capture_output=True, text=True)
    if done.returncode:
        pytest.skip(f'cannot mount a small tmpfs here: {done.stderr.strip()}')
    try:
        yield mount
    finally:
        subprocess.run(['umount', '-l', str(mount)], check=True)

"""Helpers for tests that run DDS: peer processes and bounded waits (never bare sleeps)."""

from collections.abc import Callable, Sequence
import contextlib
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

PEERS = Path(__file__).parent / 'peers'


class NodeProcess:
    """A node (or any command) in its own OS process, stopped with SIGINT on exit."""

    def __init__(self, command: Sequence[str], env: dict[str, str] | None = None) -> None:
        self.command = list(command)
        self._log = tempfile.NamedTemporaryFile(prefix='flipper_proc_', suffix='.log')
        self.process = subprocess.Popen(
            self.command, stdout=self._log, stderr=subprocess.STDOUT,
            env={**os.environ, **(env or {})})

    @classmethod
    def peer(cls, script: str, *args: str) -> 'NodeProcess':
        """Start a throwaway peer from test/peers with this interpreter."""
        return cls([sys.executable, str(PEERS / script), *args])

    def output(self) -> str:
        self._log.flush()
        return Path(self._log.name).read_text(errors='replace')

    def stop(self, timeout: float = 5.0, signal_first: bool = True) -> int:
        """SIGINT (unless already signalled), then SIGKILL after timeout; return the exit code."""
        if self.process.poll() is None:
            if signal_first:
                self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout)
        return self.process.returncode

    def __enter__(self) -> 'NodeProcess':
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
        self._log.close()


POLL_S = 0.05   # how often a wait re-checks a file another process writes


def thread_policies(pid: int) -> list[int]:
    """Return the scheduling policy (os.SCHED_*) of every thread of a process."""
    return [os.sched_getscheduler(int(task.name))
            for task in Path(f'/proc/{pid}/task').iterdir()]


def wait_for(condition: Callable[[], object], timeout: float, what: str,
             action: Callable[[], object] | None = None):
    """Poll condition (calling action between polls) until truthy; return its value.

    TimeoutError names what. For state outside DDS (a file, a child's output); spin_until
    is the one for topics.
    """
    deadline = time.monotonic() + timeout
    while not (result := condition()):
        if time.monotonic() > deadline:
            raise TimeoutError(f'timed out after {timeout:.1f} s waiting for {what}')
        if action is not None:
            action()
        time.sleep(POLL_S)
    return result


def wait_for_path(path: Path, timeout: float = 30.0) -> None:
    """Wait for a path another process creates (the mock's pty link, a bag file)."""
    wait_for(Path(path).exists, timeout, f'{path} to appear')


def wait_for_output(process: 'NodeProcess', text: str, timeout: float = 30.0,
                    action: Callable[[], object] | None = None) -> None:
    """Wait for text in a child's output (calling action between polls, e.g. a publish)."""
    try:
        wait_for(lambda: text in process.output(), timeout, f'{text!r} in the output', action)
    except TimeoutError as error:
        raise TimeoutError(f'{error}; output so far:\n{process.output()}') from None


class DriverDiagnostics:
    """One robot's servo_driver status on /diagnostics: values, message and level."""

    def __init__(self, node: Node, namespace: str = '') -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        from flipper_control.namespace import driver_status

        self.values: dict[str, str] = {}
        self.hardware_id = ''
        self._status_of = lambda message: driver_status(message, namespace)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_message, 10)

    def _on_message(self, message) -> None:
        status = self._status_of(message)   # other robots share /diagnostics
        if status is not None:
            self.values = {kv.key: kv.value for kv in status.values}
            self.values['message'], self.values['level'] = status.message, status.level[0]
            self.hardware_id = status.hardware_id

    def get(self, key: str, default=None):
        return self.values.get(key, default)

    def __getitem__(self, key: str):
        return self.values[key]

    def __contains__(self, key: str) -> bool:
        return key in self.values

    def clear(self) -> None:
        """Forget the values, so a wait sees only a status published after this."""
        self.values = {}

    def __repr__(self) -> str:
        return repr(self.values)


def spin_peer(node: Node, executor=None) -> None:
    """Spin a peer script's node until SIGINT, then tear down (the Jazzy main() form)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    executor = executor or SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def spin_until(node: Node, condition: Callable[[], bool], timeout: float,
               what: str = 'condition') -> None:
    """Spin node until condition() is true; raise TimeoutError naming what was awaited.

    A probe of the in-process rig is spun by the rig's thread: this then waits on it.
    """
    from inprocess import graph_of

    if (graph := graph_of(node)) is not None:
        graph.wait_until(condition, timeout, what)
        return
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    deadline = time.monotonic() + timeout
    try:
        while not condition():
            if time.monotonic() > deadline:
                raise TimeoutError(f'timed out after {timeout:.1f} s waiting for {what}')
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.remove_node(node)
        executor.shutdown()


def spin_until_future(node: Node, future, timeout: float, what: str = 'future'):
    """Spin until a future is done and return its result."""
    spin_until(node, future.done, timeout, what)
    return future.result()


def wait_for_publisher(node: Node, topic: str, timeout: float = 10.0) -> None:
    spin_until(node, lambda: node.count_publishers(topic) > 0, timeout, f'a publisher on {topic}')


GRAPH_POLL_S = 0.01   # rclpy's own wait_for_service/wait_for_server re-check each 0.25 s


def wait_for_graph(ready: Callable[[], bool], context, timeout: float, what: str) -> None:
    """Wait until a graph query (service or action server ready) is true.

    Discovery updates rmw's graph cache on its own thread, so no spinning is needed; in the
    rig the query is re-checked at each executor turn, elsewhere every GRAPH_POLL_S.
    """
    from inprocess import graph_of_context

    if (graph := graph_of_context(context)) is not None:
        graph.wait_until(ready, timeout, what)
        return
    deadline = time.monotonic() + timeout
    while not ready():
        if time.monotonic() > deadline:
            raise TimeoutError(f'timed out after {timeout:.1f} s waiting for {what}')
        time.sleep(GRAPH_POLL_S)


def wait_for_service(client, timeout: float = 10.0) -> None:
    wait_for_graph(client.service_is_ready, client.context, timeout, f'service {client.srv_name}')


def wait_for_server(client, node: Node, name: str, timeout: float = 10.0) -> None:
    """Wait for an action server to be discovered (wait_for_action also proves replies)."""
    wait_for_graph(client.server_is_ready, node.context, timeout, f'action server {name}')


def wait_for_action(client, node: Node, action_type, name: str, timeout: float = 10.0) -> None:
    """Wait for an action server, then for its reply path to this node.

    A goal sent as soon as the server is discovered can be answered before the server's
    reply writer has matched us, and is lost. As flipperctl does (tools/flipperctl.py,
    _prove_reply_path): a result request for an unknown goal is idempotent, so it is
    retried until answered; its reader is announced after the action client's, and
    discovery is ordered, so the goal's reply path is matched too.
    """
    wait_for_server(client, node, name, timeout)
    probe = node.create_client(action_type.Impl.GetResultService, f'{name}/_action/get_result')
    deadline = time.monotonic() + timeout
    try:
        while True:
            future = probe.call_async(action_type.Impl.GetResultService.Request())
            try:
                spin_until(node, future.done, min(1.0, deadline - time.monotonic()),
                           f'{name} to answer')
                return
            except TimeoutError:
                probe.remove_pending_request(future)
                if time.monotonic() >= deadline:
                    raise
    finally:
        node.destroy_client(probe)


def fill_message(message, values: dict):
    """Set the fields of a ROS message from a nested dict (lists for arrays); return it."""
    for name, value in values.items():
        if isinstance(value, dict):
            fill_message(getattr(message, name), value)
        else:
            setattr(message, name, value)
    return message


def assert_message_fields(message, values: dict, path: str = '') -> None:
    """Assert every field named in values has that value in message (recursively)."""
    for name, expected in values.items():
        actual = getattr(message, name)
        if isinstance(expected, dict):
            assert_message_fields(actual, expected, f'{path}{name}.')
        elif isinstance(expected, list | tuple):
            assert list(actual) == list(expected), f'{path}{name}: {list(actual)} != {expected}'
        else:
            assert actual == expected, f'{path}{name}: {actual!r} != {expected!r}'


def declared_executables() -> dict[str, str]:
    """Read EXECUTABLES (name -> module:function) from setup.py without running setup()."""
    import ast

    tree = ast.parse((Path(__file__).resolve().parents[1] / 'setup.py').read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and node.targets[0].id == 'EXECUTABLES':
            return dict(ast.literal_eval(node.value))
    raise AssertionError('setup.py has no EXECUTABLES')


def executable(name: str) -> str:
    """Path of an installed flipper_control executable (scripts/env.sh puts them on PATH)."""
    import shutil

    path = shutil.which(name)
    assert path, f'{name} is not on PATH (source scripts/env.sh)'
    return path


@contextlib.contextmanager
def mock_on_pty(folder: Path, maestro):
    """Serve a mock Maestro device on a pty in this process; yield the pty's symlink."""
    import threading

    from flipper_control.hardware.mock_server import MockServer
    from flipper_control.hardware.pty_port import PtyPort
    port = PtyPort(str(folder / 'maestro'))
    port.open()
    server = MockServer(maestro, port, threading.Lock())
    server.start()
    try:
        yield port.link
    finally:
        server.stop()
        port.close()


def run_main(main: Callable[[list[str]], int], *args: str) -> subprocess.CompletedProcess:
    """Run a tool's main(argv) in this process, as a user's shell would see it.

    stdout and stderr are captured, argparse's SystemExit is its exit code: the checks of
    a subprocess run, without a Python start-up each (the exit codes of the executables
    themselves keep a few subprocess tests). The signal handlers and the environment a
    tool sets for its process are put back.
    """
    import io

    out, err = io.StringIO(), io.StringIO()
    handlers = {number: signal.getsignal(number) for number in (signal.SIGINT, signal.SIGTERM)}
    environ = dict(os.environ)   # a tool may set its DDS transport for its process
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exit_:
            code = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 1)
        finally:
            for number, handler in handlers.items():
                signal.signal(number, handler)
            os.environ.clear()
            os.environ.update(environ)
    return subprocess.CompletedProcess(['main', *args], code or 0, out.getvalue(),
                                       err.getvalue())

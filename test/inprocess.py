"""The in-process test rig: our nodes in the test process, on one executor thread.

As rosbag2_py's test_transport does it: a Context of its own (one DDS participant), an
executor spinning on a thread, nodes built from their classes with the same `--ros-args`
a process would get, and waits that wake on each executor turn, bounded by a timeout.
A probe node stands for the user (subscriptions, clients, publishers); ros_helpers'
spin_until and spin_until_future wait on the rig when the probe is on it.
"""

from collections.abc import Callable, Sequence
from pathlib import Path
import threading

from rcl_interfaces.msg import Log
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from flipper_control.nodes import node_class
from flipper_control.nodes.common import finish_node

TURN_S = 0.02   # the executor's longest wait, so waiters re-check conditions on time too


class _NotifyingExecutor(SingleThreadedExecutor):
    """A SingleThreadedExecutor that wakes the rig's waiters after every turn."""

    def __init__(self, context: Context, changed: threading.Condition) -> None:
        super().__init__(context=context)
        self.changed = changed

    def spin_once(self, timeout_sec: float | None = None) -> None:
        super().spin_once(timeout_sec)
        with self.changed:
            self.changed.notify_all()


class InProcessGraph:
    """Nodes of ours and a probe node on one executor thread in this process."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)   # domain and discovery range from conftest
        self.changed = threading.Condition()
        self.executor = _NotifyingExecutor(self.context, self.changed)
        self.nodes: list[Node] = []
        self.errors: list[BaseException] = []   # what a callback raised: a crash, as a process
        self.log: list[Log] = []                 # /rosout of this graph's nodes
        self._log_node = Node('rig_log', context=self.context, start_parameter_services=False,
                              enable_rosout=False)
        self._log_node.create_subscription(Log, '/rosout', self.log.append, 1000)
        self.executor.add_node(self._log_node)
        self.probe = self.new_probe('probe')
        self._running = True
        self._thread = threading.Thread(target=self._spin, name='rig-executor', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=TURN_S)
            except Exception as error:   # a node process would have died of it
                self.errors.append(error)

    def log_text(self) -> str:
        """Return the /rosout lines of this graph's nodes so far, one per line."""
        return '\n'.join(m.msg for m in self.log)

    def assert_healthy(self) -> None:
        """No callback of any node raised (as `process.poll() is None` for a process)."""
        assert not self.errors, f'a callback raised: {self.errors!r}'

    def new_probe(self, name: str) -> Node:
        """Add a plain node for the test's own subscriptions, clients and publishers."""
        probe = Node(name, context=self.context, start_parameter_services=False)
        self.executor.add_node(probe)
        return probe

    def start(self, name: str, *ros_args: str, namespace: str = '') -> Node:
        """Build one of our nodes by executable name, with a process's --ros-args list."""
        node = node_class(name)(namespace=namespace or None, context=self.context,
                                cli_args=['--ros-args', *ros_args], use_global_arguments=False)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def start_command(self, argv: Sequence[str]) -> Node:
        """Build a node from a bringup command line (`python -m flipper_control.nodes.X ...`)."""
        module = next(a for a in argv if a.startswith('flipper_control.nodes.'))
        ros_args = list(argv[list(argv).index('--ros-args') + 1:])
        return self.start(module.rsplit('.', 1)[1], *ros_args)

    def start_set(self, run_dir: Path, *bringup_args: str) -> list[Node]:
        """Build the node set bringup would start with these arguments, in its order."""
        from flipper_control.tools.bringup import node_set

        return [self.start_command(child.argv) for child in node_set(list(bringup_args),
                                                                     run_dir)]

    def stop(self, node: Node) -> None:
        """Take a node off the executor (after its running callback ends), then finish it."""
        self.executor.remove_node(node)
        self.after_turn()
        finish_node(node)
        self.nodes.remove(node)

    def after_turn(self, timeout: float = 5.0) -> None:
        """Return once the executor thread has run a task: no earlier callback still runs."""
        ran = threading.Event()
        self.executor.create_task(ran.set)
        self.wait_until(ran.is_set, timeout, 'an executor turn')

    def wait_until(self, condition: Callable[[], object], timeout: float, what: str):
        """Wait (woken by each executor turn) until condition() is truthy; return it."""
        result = None

        def check() -> bool:
            nonlocal result
            result = condition()
            return bool(result)
        with self.changed:
            if not self.changed.wait_for(check, timeout):
                raise TimeoutError(f'timed out after {timeout:.1f} s waiting for {what}')
        return result

    def reset(self, keep: int = 0) -> None:
        """Per test: stop the nodes it started, forget the log, give a fresh probe.

        The first `keep` nodes (a module fixture's set) stay up.
        """
        for node in reversed(self.nodes[keep:]):
            self.stop(node)
        self.log.clear()
        self.errors.clear()
        self.executor.remove_node(self.probe)
        self.after_turn()
        self.probe.destroy_node()
        self.probe = self.new_probe('probe')

    def close(self) -> None:
        for node in reversed(self.nodes):
            self.stop(node)
        self._running = False
        self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.probe.destroy_node()
        self._log_node.destroy_node()
        rclpy.try_shutdown(context=self.context)


_graph_of_context: dict[int, InProcessGraph] = {}


def graph_of(node: Node) -> InProcessGraph | None:
    """Return the rig a node belongs to, if any (spin_until waits on it, not spinning)."""
    return _graph_of_context.get(id(node.context))


def open_graph() -> InProcessGraph:
    graph = InProcessGraph()
    _graph_of_context[id(graph.context)] = graph
    return graph


def close_graph(graph: InProcessGraph) -> None:
    _graph_of_context.pop(id(graph.context), None)
    graph.close()

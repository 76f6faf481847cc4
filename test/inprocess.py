"""The in-process test rig: our nodes in the test process, each spun on a thread.

As rosbag2_py's test_transport does it: a Context of its own (one DDS participant),
executors spinning on threads, nodes built from their classes with the same `--ros-args`
a process would get, and waits that wake on each executor turn, bounded by a timeout.
A probe node stands for the user (subscriptions, clients, publishers); ros_helpers'
spin_until and spin_until_future wait on the rig when the probe is on it.
"""

from collections.abc import Callable, Sequence
from pathlib import Path
import threading
import time

from rcl_interfaces.msg import Log
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from flipper_control.nodes import node_class
from flipper_control.nodes.common import finish_node

TURN_S = 0.05   # an executor's longest wait, so waiters re-check conditions on time too


class _NodeThread:
    """One node on a SingleThreadedExecutor of its own, spun on a thread.

    One executor per node, not one for all: rclpy rebuilds the wait set from every entity
    of its nodes (parameter services, QoS event handlers, ...) at each wake-up, so one
    executor for the whole set paid every node's entities on every message (a core, idle).
    After each turn it wakes the graph's waiters.
    """

    def __init__(self, node: Node, graph: 'InProcessGraph') -> None:
        self.node, self.graph = node, graph
        self.executor = SingleThreadedExecutor(context=graph.context)
        self.executor.add_node(node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, name=f'rig-{node.get_name()}',
                                        daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running and self.graph.context.ok():
            try:
                self.executor.spin_once(timeout_sec=TURN_S)
            except Exception as error:   # a node process would have died of it
                self.graph.errors.append(error)
            with self.graph.changed:
                self.graph.changed.notify_all()

    def stop(self) -> None:
        """Return once the thread has ended: no callback of the node runs any more."""
        self._running = False
        self.executor.wake()
        self._thread.join(timeout=5.0)
        self.executor.remove_node(self.node)
        self.executor.shutdown(timeout_sec=1.0)


class InProcessGraph:
    """Nodes of ours and a probe node in this process, each spun on a thread of its own."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)   # domain and discovery range from conftest
        self.changed = threading.Condition()
        self.nodes: list[Node] = []
        self._threads: dict[int, _NodeThread] = {}
        self.errors: list[BaseException] = []   # what a callback raised: a crash, as a process
        self.log: list[Log] = []                 # /rosout since the test began
        self._log_names: set[str] = set()       # the loggers of this graph's nodes
        self._log_node = Node('rig_log', context=self.context, start_parameter_services=False,
                              enable_rosout=False)
        self._log_since_ns = time.time_ns()
        self._log_node.create_subscription(Log, '/rosout', self._on_log, 1000)
        self._spin(self._log_node)
        self.probe = self.new_probe('probe')

    def _spin(self, node: Node) -> None:
        self._threads[id(node)] = _NodeThread(node, self)

    def _unspin(self, node: Node) -> None:
        self._threads.pop(id(node)).stop()

    def _on_log(self, message: Log) -> None:
        """Keep the lines logged since this test began.

        /rosout carries every node of the domain: a previous test's process (a `replay`
        too) may still be heard after it ended, with its older stamps.
        """
        if message.stamp.sec * 1_000_000_000 + message.stamp.nanosec >= self._log_since_ns:
            self.log.append(message)

    def log_text(self) -> str:
        """Return the /rosout lines of this graph's nodes so far, one per line.

        Only this graph's loggers: a process test of the same module (a `replay` process
        too) is heard on the same domain, and its lines must not end a wait here.
        """
        return '\n'.join(m.msg for m in list(self.log) if m.name in self._log_names)

    def forget_log(self) -> None:
        """Start the log afresh: a test sees only what was logged since it began."""
        self.log.clear()
        self._log_since_ns = time.time_ns()

    def assert_healthy(self) -> None:
        """No callback of any node raised (as `process.poll() is None` for a process)."""
        assert not self.errors, f'a callback raised: {self.errors!r}'

    def new_probe(self, name: str) -> Node:
        """Add a plain node for the test's own subscriptions, clients and publishers."""
        probe = Node(name, context=self.context, start_parameter_services=False)
        self._spin(probe)
        return probe

    def start(self, name: str, *ros_args: str, namespace: str = '') -> Node:
        """Build one of our nodes by executable name, with a process's --ros-args list.

        realtime_priority is 0 here (the driver's, the gait's): it sets the scheduling of the
        whole process, which in the rig is pytest (test_servo_driver.py and test_swim.py
        check it in a node process).
        """
        if name in ('servo_driver', 'gait_phase'):
            ros_args = (*ros_args, '-p', 'realtime_priority:=0')
        node = node_class(name)(namespace=namespace or None, context=self.context,
                                cli_args=['--ros-args', *ros_args], use_global_arguments=False)
        self.nodes.append(node)
        self._log_names.add(node.get_logger().name)
        self._spin(node)
        return node

    def start_command(self, argv: Sequence[str]) -> list[Node]:
        """Build the nodes of a bringup command line: a node's or flipper_container's."""
        split = list(argv).index('--ros-args')
        module = next(a for a in argv if a.startswith('flipper_control.'))
        names = (argv[argv.index(module) + 1:split] if module.endswith('.container')
                 else [module.rsplit('.', 1)[1]])
        return [self.start(name, *argv[split + 1:]) for name in names]

    def start_set(self, run_dir: Path, *bringup_args: str) -> list[Node]:
        """Build the node set bringup would start with these arguments, in its order."""
        from flipper_control.tools.bringup import node_set

        return [node for child in node_set(list(bringup_args), run_dir)
                for node in self.start_command(child.argv)]

    def stop(self, node: Node) -> None:
        """Stop a node's thread (its running callback ends first), then finish it."""
        self._unspin(node)
        finish_node(node)
        self.nodes.remove(node)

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
        self.forget_log()
        self._log_names = {n.get_logger().name for n in self.nodes}
        self.errors.clear()
        self._unspin(self.probe)
        self.probe.destroy_node()
        self.probe = self.new_probe('probe')

    def close(self) -> None:
        for node in reversed(self.nodes):
            self.stop(node)
        for node in (self.probe, self._log_node):
            self._unspin(node)
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


_graph_of_context: dict[int, InProcessGraph] = {}


def graph_of(node: Node) -> InProcessGraph | None:
    """Return the rig a node belongs to, if any (spin_until waits on it, not spinning)."""
    return graph_of_context(node.context)


def graph_of_context(context: Context) -> InProcessGraph | None:
    return _graph_of_context.get(id(context))


def open_graph() -> InProcessGraph:
    graph = InProcessGraph()
    _graph_of_context[id(graph.context)] = graph
    return graph


def close_graph(graph: InProcessGraph) -> None:
    _graph_of_context.pop(id(graph.context), None)
    graph.close()

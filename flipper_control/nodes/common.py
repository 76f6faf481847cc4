"""Shared node plumbing: the Jazzy main() form and descriptor helpers."""

from collections.abc import Callable
import contextlib
import ctypes
from dataclasses import fields
import faulthandler
import os
from pathlib import Path
import signal
import sys
import threading
import time
from typing import TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
import yaml

from flipper_control.dds import configure_dds, DiscoveryError
from flipper_control.hardware.pty_port import mock_link_path
from flipper_control.hardware.realtime import make_process_realtime
from flipper_control.namespace import frame_id, robot_name
from flipper_control.nodes import STOP_REQUESTED
from flipper_control.stop_signals import STOP_SIGNALS
from flipper_control.yaml_file import safe_load, yaml_problem

T = TypeVar('T')
# The parameter of every node that runs the model (estimator, gait_phase, mock_hardware).
GEOMETRY_OVERLAY_HELP = ('geometry overlay YAML of fitted constants over the geometry file '
                         '(flipper_model fit --out); empty = none')


def declare_realtime_priority(node: Node) -> None:
    """Declare realtime_priority (the control path's nodes: servo_driver, gait_phase)."""
    node.declare_parameter('realtime_priority', 0, describe(
        'SCHED_FIFO priority of this process (DDS, executor and lane threads); needs root, '
        'CAP_SYS_NICE or an rtprio limit, else a warning and normal scheduling; 0 = off',
        True, int_range=(0, 99)))


def apply_realtime_priority(node: Node) -> None:
    """Make every thread of the process SCHED_FIFO at the node's realtime_priority.

    The threads made afterwards inherit it. Refused (no privilege), the node says so once
    and runs on with normal scheduling.
    """
    priority = node.get_parameter('realtime_priority').value
    if not priority:
        return
    failure = make_process_realtime(priority)
    if failure:
        node.get_logger().warn(
            f'realtime_priority {priority} not applied ({failure}): running with normal '
            'scheduling; grant CAP_SYS_NICE or an rtprio limit (docs/hardware.md), or set '
            'realtime_priority 0')
    else:
        node.get_logger().info(f'SCHED_FIFO priority {priority} on every thread of '
                               f'{node.get_name()}')


def describe(description: str, read_only: bool = False, float_range: tuple | None = None,
             int_range: tuple | None = None) -> ParameterDescriptor:
    """Build a ParameterDescriptor with an optional range."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if float_range:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(float_range[0]), to_value=float(float_range[1]), step=0.0)]
    if int_range:
        descriptor.integer_range = [IntegerRange(from_value=int_range[0], to_value=int_range[1],
                                                 step=1)]
    return descriptor


def read_parameters(node: Node, kind: type[T]) -> T:
    """Build a node's frozen parameter dataclass: each field read from the parameter of its name.

    Read once after the declarations; a runtime change goes through the node's on-set
    callback, which replaces the dataclass (dataclasses.replace) when it accepts the change.
    """
    return kind(**{item.name: node.get_parameter(item.name).value for item in fields(kind)})


def robot_frame(node: Node, frame: str) -> str:
    """Return the frame_id of one of the robot's frames under the node's namespace."""
    return frame_id(node.get_namespace(), frame)


# servo_driver's latched e-stop state (std_msgs/Bool): gait_phase stops on True and, after
# False, waits for a new start or goal. Transient local: a late subscriber hears it at once.
ESTOP_STATE_TOPIC = 'estop_state'
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# A std_msgs/Bool true here engages the e-stop, as the estop service does (false is ignored).
# The topic for clients whose service calls are rate-limited (Foxglove's SDK refuses a
# client's 33rd call in a handler; it never refuses a client's message).
ESTOP_REQUEST_TOPIC = 'estop_request'
# estop, reset_estop and estop_request, both ends: ROS's default depth keeps 10 requests,
# and a burst of calls beyond that lost e-stop requests in the driver's queue.
ESTOP_SERVICE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.VOLATILE)


def refuse_sim_time_change(parameters) -> SetParametersResult:
    """Refuse use_sim_time at run time on the robot side; set it at start (--ros-args).

    Switched on with no /clock, every node-clock timer stops: the gait stopped commanding,
    bringup stopped the set, the recorder stamped messages at time 0.
    """
    if any(p.name == 'use_sim_time' for p in parameters):
        return SetParametersResult(successful=False, reason=(
            'use_sim_time is fixed at start on the robot side: restart the node with '
            '-p use_sim_time:=true'))
    return SetParametersResult(successful=True)


def qos_for(publishers, depth: int) -> QoSProfile:
    """Match the publishers: best effort if any is, transient local only if all are."""
    reliability = (ReliabilityPolicy.BEST_EFFORT if any(
        p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for p in publishers)
        else ReliabilityPolicy.RELIABLE)
    durability = (DurabilityPolicy.TRANSIENT_LOCAL if publishers and all(
        p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers)
        else DurabilityPolicy.VOLATILE)
    return QoSProfile(depth=depth, reliability=reliability, durability=durability)


def polled_node(node: Node, role: str = 'polled') -> Node:
    """Return a hidden side node `_<node>_<role>` for subscriptions off the node's executor.

    rclpy's executor pays a fixed cost per wake-up (it rebuilds its wait set from every
    entity): at a few hundred messages/s that cost, not the messages, is what a recorder or
    a viewer spends (docs/benchmarks.md). DDS still fills the side node's subscriptions; a
    timer of the node drains them with take_all, one wake-up per period (or a
    Lane waits on it).
    """
    return Node(f'_{node.get_name()}_{role}', namespace=node.get_namespace(),
                context=node.context, start_parameter_services=False, enable_rosout=False)


class Lane:
    """Subscriptions and timers on a side node, waited on by a thread with its own wait set.

    For the paths that must not wait behind a node's executor, which rebuilds its wait set
    from every entity it holds (services, parameters, actions) and runs each callback as a
    task: servo_driver's commands, gait_phase's control tick. The thread waits on this
    lane's entities and a guard condition only, as rclpy.wait_for_message does, and calls
    back in order. Callbacks run on the thread: what they touch must be safe beside the
    node's executor. An exception in one is logged and the lane goes on (the driver's
    watchdog stays armed). Add entities, then start(); pause() and resume() stop and
    restart its timers (foxglove_server while no client watches); close() ends it.
    """

    def __init__(self, node: Node, name: str) -> None:
        self._owner, self._name = node, name
        self.node = polled_node(node, name)
        self._wake = self.node.create_guard_condition(lambda: None)
        self._subscriptions: list = []   # rclpy's, each with its callback
        self._periodic: list[tuple[float, Callable, object]] = []   # period s, callback, clock
        self._timers: list = []   # rcl timers, made at start() on the wait set's path
        self._changed = threading.Event()   # wakes the monotonic path's wait: close, pause
        self._running = False
        self._paused = False
        self._thread: threading.Thread | None = None

    def subscribe(self, msg_type, topic: str, callback: Callable, qos, raw: bool = False) -> None:
        """Call back with each message taken, or its serialized bytes if raw."""
        self._subscriptions.append(self.node.create_subscription(msg_type, topic, callback, qos,
                                                                 raw=raw))

    def timer(self, period_s: float, callback: Callable, clock=None) -> None:
        """Add a timer, on the owner's clock by default (so sim time follows the node)."""
        self._periodic.append((period_s, callback, clock or self._owner.get_clock()))

    def start(self) -> 'Lane':
        """Start the thread: timers alone and off sim time tick on the monotonic clock.

        Such a lane needs no wait set: a plain timed wait costs less per tick than rcl's
        (gait_phase: about 0.4 % of a core at 50 Hz, docs/benchmarks.md, "Round 5"), and
        the monotonic clock does not jump.
        On sim time the timers are rcl timers, which follow /clock.
        """
        self._running = True
        monotonic = not self._subscriptions and not any(
            getattr(clock, 'ros_time_is_active', False) for *_, clock in self._periodic)
        if not monotonic:
            self._timers = [self.node.create_timer(period_s, callback, clock=clock)
                            for period_s, callback, clock in self._periodic]
            for timer in self._timers if self._paused else ():
                timer.cancel()
        self._thread = threading.Thread(target=self._tick if monotonic else self._run,
                                        name=f'{self._name}-lane', daemon=True)
        self._thread.start()
        return self

    def _tick(self) -> None:
        """Call each timer's callback at its period on the monotonic clock, in due order.

        A callback late by more than a period skips the missed calls, as rcl's timers do.
        """
        due = [time.monotonic() + period_s for period_s, *_ in self._periodic]
        while self._running and self.node.context.ok():
            index = min(range(len(due)), key=due.__getitem__)
            paused = self._paused   # read before the wait: a change after it sets _changed
            if self._changed.wait(None if paused else max(0.0, due[index] - time.monotonic())):
                self._changed.clear()
                if paused and not self._paused:   # resumed: a full period to the next call
                    due = [time.monotonic() + period_s for period_s, *_ in self._periodic]
                continue
            period_s, callback, _ = self._periodic[index]
            late_periods = (time.monotonic() - due[index]) // period_s
            due[index] += period_s * (1 + max(0.0, late_periods))
            self._guarded(callback, ())

    def _run(self) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation

        wait_set = rclpy_implementation.WaitSet(len(self._subscriptions), 1, len(self._timers),
                                                0, 0, 0, self.node.context.handle)
        while self._running and self.node.context.ok():
            try:
                ready = self._wait(wait_set)
            except (RCLError, RuntimeError):   # the context or the handles went during close
                break
            for callback, argument in ready:
                self._guarded(callback, argument)
        wait_set.destroy_when_not_in_use()

    def _wait(self, wait_set) -> list[tuple[Callable, tuple]]:
        """Wait once; return the callbacks due, with their arguments, in order."""
        with contextlib.ExitStack() as held:
            for entity in (*self._subscriptions, *self._timers, self._wake):
                held.enter_context(entity.handle)
            wait_set.clear_entities()
            for subscription in self._subscriptions:
                wait_set.add_subscription(subscription.handle)
            for timer in self._timers:
                wait_set.add_timer(timer.handle)
            wait_set.add_guard_condition(self._wake.handle)
            wait_set.wait(int(SPIN_PERIOD_S * 1e9))
            ready = []
            for index, timer in enumerate(self._timers):
                if wait_set.is_ready('timer', index) and timer.handle.is_timer_ready():
                    timer.handle.call_timer()
                    ready.append((timer.callback, ()))
        for subscription in self._subscriptions:
            ready += [(subscription.callback, (message,))
                      for message, _info in take_all(subscription, subscription.raw)]
        return ready

    def _guarded(self, callback: Callable, argument: tuple) -> None:
        try:
            callback(*argument)
        except Exception as error:   # noqa: BLE001 - a bad message must not end the lane
            self._owner.get_logger().error(
                f'{type(error).__name__} in the {self._name} lane: {error}',
                throttle_duration_sec=2.0)

    def pause(self) -> None:
        """Stop calling the timers' callbacks (no wake-ups) until resume()."""
        self._set_paused(True)

    def resume(self) -> None:
        self._set_paused(False)

    def _set_paused(self, paused: bool) -> None:
        if paused == self._paused:
            return
        self._paused = paused
        for timer in self._timers:
            timer.cancel() if paused else timer.reset()
        self._changed.set()

    @property
    def paused(self) -> bool:
        return self._paused

    @property
    def closed(self) -> bool:
        return not self._running

    def close(self) -> None:
        """Return once the thread has ended (its callback finished); destroy the side node.

        A second close does nothing (servo_driver finishes on an error and again at exit).
        """
        if not self._running:
            return
        self._running = False
        self._changed.set()
        self._wake.trigger()
        if self._thread is not None:
            self._thread.join(timeout=TEARDOWN_BOUND_S)
        self.node.destroy_node()


def arrival_ns(node: Node, info: dict, sim_time: bool | None = None) -> int:
    """Return when a taken message arrived (ns).

    DDS's receive time; under sim time the node clock's now (replayed bags carry their time).
    sim_time: the node's use_sim_time, when the caller has read it once for many messages.
    """
    if node.get_parameter('use_sim_time').value if sim_time is None else sim_time:
        return node.get_clock().now().nanoseconds
    return info.get('received_timestamp') or time.time_ns()


def call_and_wait(client, request, timeout_s: float):
    """Call a service from a thread the executor does not run; its answer, or None in time.

    Waits on an event the executor sets, so the caller must not be the executor's thread.
    """
    future = client.call_async(request)
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    if not done.wait(timeout_s):
        client.remove_pending_request(future)
        return None
    return future.result()


def take_all(subscription, raw: bool = False) -> list[tuple]:
    """Take every queued message of a subscription: (message or bytes, info dict) each."""
    taken = []
    with subscription.handle:
        while (item := subscription.handle.take_message(subscription.msg_type, raw)) is not None:
            taken.append(item)
    return taken


def port_or_mock_link(node: Node, port: str) -> str:
    """Return port, or for '' the mock's symlink of the node's robot (one per namespace)."""
    return port or mock_link_path(robot_name(node.get_namespace()))


class ConfigurationError(Exception):
    """A node cannot start with its parameters; main() prints one line and exits 2."""


# rclpy.experimental.EventsExecutor (C++, no wait set rebuilt per wake-up) runs the same
# callbacks for 0.42 of SingleThreadedExecutor's CPU (docs/benchmarks.md), but not with the
# same semantics: a timer's events queue while its callback runs and fire after the timer is
# destroyed, guard conditions are refused, and an action server once stopped answering. A
# node class that is safe on it says EVENTS_EXECUTOR = True (consumers, the mock); a process
# runs on it only if every node in it does.
EXECUTORS = ('events', 'single', 'multi')
DEFAULT_EXECUTOR = 'single'


def declare_executor(node: Node) -> None:
    """Declare the read-only `executor` parameter that run_node spins the node with."""
    node.declare_parameter('executor', DEFAULT_EXECUTOR, describe(
        'events = rclpy.experimental.EventsExecutor, single = SingleThreadedExecutor, '
        'multi = MultiThreadedExecutor (see docs/benchmarks.md)', read_only=True))
    if node.get_parameter('executor').value not in EXECUTORS:
        raise ConfigurationError(f'executor must be one of {EXECUTORS}, got '
                                 f'{node.get_parameter("executor").value!r}')


def _executor(nodes: list[Node]):
    """Return the first node's `executor` if declared; else events if every node takes it."""
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor

    first = nodes[0]
    if first.has_parameter('executor'):
        name = first.get_parameter('executor').value
    else:
        name = ('events' if all(getattr(node, 'EVENTS_EXECUTOR', False) for node in nodes)
                else DEFAULT_EXECUTOR)
    return {'events': EventsExecutor, 'multi': MultiThreadedExecutor}.get(
        name, SingleThreadedExecutor)(context=first.context)


def _one_line(error: Exception) -> str:
    """Pick the informative line of an rcl/rclpy error (they carry rcutils backtraces)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    return next((line for line in lines if 'params file' in line or 'parameter' in line),
                lines[0] if lines else type(error).__name__)


def params_files(argv: list[str]) -> list[str]:
    """Return the --params-file arguments of a ROS command line, in order."""
    return [path for flag, path in zip(argv, argv[1:]) if flag == '--params-file']


def check_params_files(argv: list[str]) -> None:
    """Raise ConfigurationError for a --params-file that is missing or not YAML mappings.

    rcl would print its own error lines and a backtrace; this says it in one line first.
    """
    for path in params_files(argv):
        try:
            content = safe_load(Path(path).read_text())
        except OSError as error:
            raise ConfigurationError(f'params file {path}: {error.strerror}') from error
        except yaml.YAMLError as error:
            raise ConfigurationError(f'params file {path}: {yaml_problem(error)}') from error
        if not isinstance(content, dict) or not all(
                isinstance(v, dict) and isinstance(v.get('ros__parameters'), dict)
                for v in content.values()):
            raise ConfigurationError(f'params file {path}: expected <node name>: '
                                     f'{{ros__parameters: {{...}}}} mappings')


# The longest wait of an executor or a lane: a backstop only, since a stop signal, a shutdown,
# a node's Done and a lane's close end them at once (each poll wakes a process for nothing).
SPIN_PERIOD_S = 1.0
SUPERVISOR_PID_ENV = 'FLIPPER_SUPERVISOR_PID'   # set by bringup for its children
PR_SET_PDEATHSIG = 1   # linux/prctl.h


def die_with_supervisor() -> None:
    """Get SIGTERM when bringup dies, even by SIGKILL, so no node runs on orphaned.

    SIGTERM takes the node's normal stop path: servo_driver parks, then stops pulses.
    """
    supervisor = os.environ.get(SUPERVISOR_PID_ENV)
    if not supervisor or not sys.platform.startswith('linux'):
        return
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != int(supervisor):   # it died before prctl took effect
        os.kill(os.getpid(), signal.SIGTERM)


def _install_stop_signals(stop: threading.Event) -> int:
    """Make each stop signal set stop; return a pipe's read end the C handler writes at once."""
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    signal.set_wakeup_fd(write_end)
    for number in STOP_SIGNALS:
        signal.signal(number, lambda *_: stop.set())
    return read_end


class Done(threading.Event):
    """A node's own end (a replay finished, a recording stopped); setting it wakes the spin."""

    def __init__(self) -> None:
        super().__init__()
        self._wakers: list[Callable[[], None]] = []

    def on_set(self, wake: Callable[[], None]) -> None:
        """Call wake when this is set (at once if it already is)."""
        self._wakers.append(wake)
        if self.is_set():
            wake()

    def set(self) -> None:
        super().set()
        for wake in self._wakers:
            wake()


class _SpinEnd(Future):
    """The future a spin waits on, holding only the newest of the executor's callbacks.

    rclpy's spin_once_until_future_complete adds a wake callback to it at every call: one
    future for a node's life grew by one a turn, without end (test_spin.py).
    """

    _newest: Callable | None = None

    def add_done_callback(self, callback: Callable) -> None:
        previous, self._newest = self._newest, callback
        if previous is not None:
            self.remove_done_callback(previous)
        super().add_done_callback(callback)


class _SignalWake:
    """End the spin from a thread when a stop signal arrives (or a node's Done is set).

    Python runs a signal handler only once the executor's wait returns, so a thread reads
    the wake-up pipe, completes the future the spin waits for and wakes the executor (its
    own guard condition, or the events executor's queue): a wake alone does not end an
    rclpy spin_once, which waits again until work or its timeout. The end and close share a
    lock: the thread never wakes an executor the main thread is shutting down (the suspect
    of a destroy_node that never returned, with the signals already ignored).
    """

    def __init__(self, executor, read_end: int, stop: threading.Event) -> None:
        self._executor, self._read_end, self._stop = executor, read_end, stop
        self.ended = _SpinEnd()
        self._lock = threading.Lock()
        threading.Thread(target=self._watch, name='stop-signal', daemon=True).start()

    def _watch(self) -> None:
        os.read(self._read_end, 1)
        self._stop.set()
        self.end()

    def end(self) -> None:
        with self._lock:
            if self._executor is not None:
                if not self.ended.done():
                    self.ended.set_result(True)
                self._executor.wake()

    def renew(self) -> None:
        """Wait afresh: a node's Done ended the last wait, and the others spin on.

        Only then: the executor keeps its wait across turns while the future is the same
        (a new one each turn made it wait anew, and a guard condition it had seen was lost:
        Swim goals that never ended, fresh clone 94).
        """
        with self._lock:
            if self.ended.done():
                self.ended = _SpinEnd()

    def close(self) -> None:
        with self._lock:
            self._executor = None


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Spin a node in the Jazzy form; a bad configuration exits 2 with one line."""
    return run_nodes(lambda built: built.append(factory()), args, [factory])


def run_nodes(build: Callable[[list[Node]], None], args: list[str] | None = None,
              classes: list[type] = ()) -> int:
    """Spin nodes on one executor (a node process, or flipper_container's composed set).

    build appends them to the list in start order, so the ones built before a failure
    are still finished; they stop in reverse (the driver, built first, parks last). A bad
    configuration exits 2 with one line. The process publishes synchronously if every
    class of `classes` says SYNCHRONOUS_PUBLICATION (dds.configure_dds).
    """
    try:
        configure_dds(synchronous_publication=bool(classes) and all(
            getattr(kind, 'SYNCHRONOUS_PUBLICATION', False) for kind in classes))
        check_params_files(sys.argv if args is None else args)
    except (ConfigurationError, DiscoveryError) as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    try:   # our own handlers: rclpy's shut the context down under a running callback
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as error:   # e.g. a params file that is not valid YAML
        print(f'error: cannot start: {_one_line(error)}', file=sys.stderr)
        return 2
    stop = STOP_REQUESTED   # may be set already: a signal during the imports
    wakeup = _install_stop_signals(stop)
    die_with_supervisor()
    nodes: list[Node] = []
    ended: list[Node] = []   # finished on their own Done, the others running on
    try:
        build(nodes)
        _spin(nodes, stop, wakeup, ended)
    except ConfigurationError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    except (InvalidParameterTypeException, InvalidParameterValueException) as error:
        files = params_files(sys.argv if args is None else args)
        source = f' (from -p or {", ".join(files)})' if files else ''
        print(f'error: bad parameter{source}: {_one_line(error)}', file=sys.stderr)
        return 2
    except ExternalShutdownException:
        pass
    finally:
        _finish(nodes[::-1], ended)
    return _exit_code(nodes)   # a node that ends by itself may report a failure


def _exit_code(nodes: list[Node]) -> int:
    return max((getattr(node, 'exit_code', 0) for node in nodes), default=0)


def _spin(nodes: list[Node], stop: threading.Event, wakeup: int, ended: list[Node]) -> None:
    """Spin until a stop signal, an external shutdown, or every node's own `done` Event.

    A node whose Done is set (a recording stopped) is finished and appended to ended, and
    the others spin on: in flipper_container the estimator outlives a full disk. The
    executor is shut down and released here, before the nodes are destroyed: one collected
    later touches destroyed handles (an "Exception ignored" traceback at exit).
    """
    executor = _executor(nodes)
    for node in nodes:
        executor.add_node(node)
    wake = _SignalWake(executor, wakeup, stop)
    for node in nodes:
        if (until := getattr(node, 'done', None)) is not None:
            until.on_set(wake.end)
    try:
        while nodes[0].context.ok() and not stop.is_set():
            wake.renew()   # before the check: a Done set from here on ends the next wait
            for node in [n for n in nodes if n not in ended and _is_done(n)]:
                node.executor = None   # Node's setter: removed, and its reference dropped
                _own_finish(node)
                ended.append(node)
            if len(ended) == len(nodes):
                break
            # spin_until_future_complete would pass a new timeout each turn, and rclpy then
            # builds a new wait per callback instead of taking all that one wait found.
            executor.spin_once_until_future_complete(wake.ended, timeout_sec=SPIN_PERIOD_S)
    finally:
        wake.close()
        # Detach the nodes first: the spin's futures keep the executor alive, and a node
        # still holding it wakes it in destroy_node, which once blocked in rclpy's events
        # executor, shut down, with the GIL held (fresh clone 92: the recorder exit 1).
        for node in nodes:
            node.executor = None
        executor.shutdown(timeout_sec=1.0)


def _is_done(node: Node) -> bool:
    return getattr(node, 'done', None) is not None and node.done.is_set()


TEARDOWN_BOUND_S = 2.0   # after the park and pulses off: destroying the node and context
HARD_EXIT_MARGIN_S = 1.0   # then the C-level backstop (faulthandler) if Python is stuck


def finish_node(node: Node) -> None:
    """Run a node's own stop (park servos, close files, ...), then destroy it.

    The stop path of a node built in-process (the test rig); a node process takes the same
    two steps in _finish, with its signals ignored and the teardown bounded.
    """
    _own_finish(node)
    node.destroy_node()


def _own_finish(node: Node | None) -> None:
    getattr(node, 'finish', lambda: None)()


def exit_when_overdue(bound_s: float, exit_code: Callable[[], int],
                      safe: str = 'after the park and pulses off') -> Callable[[], None]:
    """Exit the process anyway if the teardown has not ended within bound_s (and say so).

    The hardware is safe by then (safe: what made it so); what is left is rclpy and DDS
    freeing handles, which must not keep a process an operator cannot stop (a node, or
    bringup after its children). A Python thread says so and exits with exit_code();
    should the GIL never come free, faulthandler's C watchdog dumps the stacks and exits
    1 HARD_EXIT_MARGIN_S later. Return the cancel of both.
    """
    def overdue() -> None:
        print(f'{Path(sys.argv[0]).name}: the teardown took longer than {bound_s:.0f} s '
              f'({safe}); exiting anyway', file=sys.stderr, flush=True)
        sys.stdout.flush()
        os._exit(exit_code())
    timer = threading.Timer(bound_s, overdue)
    timer.daemon = True
    timer.start()
    faulthandler.dump_traceback_later(bound_s + HARD_EXIT_MARGIN_S, exit=True)

    def cancel() -> None:
        timer.cancel()
        faulthandler.cancel_dump_traceback_later()
    return cancel


def _finish(nodes: list[Node], finished: list[Node]) -> None:
    """Park servos, close files, ... on any exit, in order; then destroy them and the context.

    The finished ones (ended on their own Done) are only destroyed.
    """
    # A second Ctrl-C must not cut the park short (pulses would stay on): the finish is
    # bounded (park_s <= 5 s), the teardown after it by TEARDOWN_BOUND_S.
    for number in STOP_SIGNALS:
        signal.signal(number, signal.SIG_IGN)
    for node in nodes:
        if node not in finished:
            _own_finish(node)
    cancel_overdue = exit_when_overdue(TEARDOWN_BOUND_S, lambda: _exit_code(nodes))
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown()
    cancel_overdue()

"""bringup: the whole node set, with the mock hardware by default, supervised as processes.

One OS process per node, but the estimator and the recorder share a flipper_container (see
docs/operating.md for why), each started in its own session so a Ctrl-C reaches bringup
first and the stop runs in a safe order: gait, estimator, recorder and servo_driver (which
parks the servos), then the mock. It also supervises: arguments checked first, a dead or
stalled child reported and the set stopped, children that die with it (docs/operating.md).
"""

import argparse
from dataclasses import dataclass
import math
import os
from pathlib import Path
import signal
import stat
import subprocess
import sys
import time

import rclpy
from rclpy.signals import SignalHandlerOptions

from flipper_control.dds import configure_dds, DiscoveryError
from flipper_control.hardware.errors import SerialLinkError
from flipper_control.hardware.pty_port import mock_link_path, PtyPort
from flipper_control.model.errors import ModelError
from flipper_control.model.geometry import load_geometry
from flipper_control.namespace import (
    namespace_ros_args,
    NamespaceError,
    robot_name,
    robot_namespace,
)
from flipper_control.nodes.common import (
    check_params_files,
    ConfigurationError,
    exit_when_overdue,
    SUPERVISOR_PID_ENV,
    TEARDOWN_BOUND_S,
)
from flipper_control.stop_signals import STOP_SIGNALS
from flipper_control.tools.liveness import DEFAULT_STALL_TIMEOUT_S, HEARTBEATS, LivenessWatch
from flipper_control.yaml_file import config_dir

STOP_TIMEOUT_S = 0.6
# servo_driver holds the safe pose park_s (0.5 s) before it stops pulses and exits.
STOP_TIMEOUT_OVERRIDES_S = {'servo_driver': 1.5, 'flipper_container': 1.5}
STOP_SETTLE_S = 0.1   # lets the mock publish the parked pose before it is stopped
START_TIMEOUT_S = 30.0
FOXGLOVE_ADDRESS_FILE = 'foxglove_address'   # in the run folder: ws:// address, app link
FOXGLOVE_DEFAULT_PORT = 8765   # Foxglove's default (as foxglove_bridge's)
# --compose: the robot side in one flipper_container (docs/architecture.md, "Composition").
COMPOSED = ('servo_driver', 'gait_phase', 'estimator')
# By default the two consumers share one (about 0.88 of their CPU apart); the recorder's own end
# (a full disk) ends it alone.
CONSUMERS = ('estimator', 'recorder')
COMPOSABLE = (*COMPOSED, 'recorder')


@dataclass
class Child:
    name: str
    argv: list[str]
    process: subprocess.Popen | None = None
    # Not worth a swim (the recorder, the estimator, a container of only those): an optional
    # child's death is said, and the set runs on (the driver, the gait and the deadman are
    # what stop a robot).
    optional: bool = False
    nodes: tuple[str, ...] = ()   # the nodes it runs, when not just its name (a container)

    def __post_init__(self) -> None:
        self.nodes = self.nodes or (self.name,)


def node_command(name: str, namespace: str, params_file: Path | None, *params: str) -> list[str]:
    arguments = [sys.executable, '-m', f'flipper_control.nodes.{name}', '--ros-args',
                 *namespace_ros_args(namespace)]
    if params_file is not None:
        arguments += ['--params-file', str(params_file)]
    for param in params:
        arguments += ['-p', param]
    return arguments


def composed(members: list[Child], names: tuple[str, ...], namespace: str,
             params: Path) -> list[Child]:
    """Replace the named children by one flipper_container running them, where the first was.

    Each child's own -p values go along (the driver's port, autostart and
    require_estop_lock; the recorder's output): no other composed node declares them.
    """
    inside = [c for c in members if c.name in names]
    settings = [arg for c in inside for flag, arg in zip(c.argv, c.argv[1:]) if flag == '-p']
    container = Child('flipper_container', [
        sys.executable, '-m', 'flipper_control.tools.container', *(c.name for c in inside),
        '--ros-args', *namespace_ros_args(namespace), '--params-file', str(params),
        *(arg for setting in settings for arg in ('-p', setting))],
        optional=all(c.optional for c in inside), nodes=tuple(c.name for c in inside))
    first = members.index(inside[0])
    return [*members[:first], container, *(c for c in members[first:] if c not in inside)]


def children(args: argparse.Namespace, run_dir: Path) -> list[Child]:
    params, namespace = Path(args.params_file), args.namespace
    port = args.hardware or args.link
    deadman = bool(args.hardware) if args.deadman is None else args.deadman
    result = []
    # The model's users: the mock's water, the gait's prediction and the estimator.
    overlay = (f'geometry_overlay:={Path(args.geometry_overlay).resolve()}',
               ) if args.geometry_overlay else ()
    if not args.hardware:
        result.append(Child('mock_hardware', node_command('mock_hardware', namespace, params,
                                                          f'link_path:={args.link}', *overlay)))
    result += [
        Child('servo_driver', node_command('servo_driver', namespace, params, f'port:={port}',
                                           'autostart:=true',
                                           f'require_estop_lock:={str(deadman).lower()}')),
        Child('gait_phase', node_command('gait_phase', namespace, params, *overlay)),
        # Not on the control path either: the robot swims on without its estimates.
        Child('estimator', node_command('estimator', namespace, params, *overlay),
              optional=True),
    ]
    if args.state_publisher:   # for ROS tools (RViz2, tf2); not worth a swim either
        result.append(Child('state_publisher', node_command('state_publisher', namespace,
                                                            params), optional=True))
    if args.record:
        result.append(Child('recorder', node_command('recorder', namespace, None,
                                                     f'output:={run_dir / "bag"}'),
                            optional=True))
    if args.foxglove:
        result.append(Child('foxglove_server', node_command(
            'foxglove_server', namespace, params, f'host:={args.foxglove_host}',
            f'port:={args.foxglove_port}',
            f'address_file:={run_dir / FOXGLOVE_ADDRESS_FILE}')))
    names = CONSUMERS if args.compose is None else tuple(filter(None, args.compose.split(',')))
    present = [c for c in result if c.name in names]
    return composed(result, names, namespace, params) if len(present) >= 2 else result


def node_set(argv: list[str], run_dir: Path) -> list[Child]:
    """Return the nodes bringup would start for argv, in its start order (mock first).

    The in-process test rig builds the same set from these command lines.
    ValueError says why the arguments cannot start a set, as bringup would.
    """
    args = _parser().parse_args(argv)
    problem = check_arguments(args)
    if problem:
        raise ValueError(problem)
    return children(args, run_dir)


def foxglove_address(run_dir: Path) -> str | None:
    """Return the live view's ws:// address once foxglove_server serves, else None."""
    try:
        return (run_dir / FOXGLOVE_ADDRESS_FILE).read_text().splitlines()[0]
    except (OSError, IndexError):
        return None


class Supervisor:
    """Start children, notice one dying, stop them all in the safe order."""

    # The driver stops with the gait: once it takes the signal it takes no command, parks,
    # then stops pulses. The mock goes last, after it has shown the parked pose.
    STOP_ORDER = (('foxglove_server', 'gait_phase', 'estimator', 'state_publisher', 'recorder',
                   'servo_driver', 'flipper_container'),
                  ('mock_hardware',))

    def __init__(self, members: list[Child], log_dir: Path) -> None:
        self.members = members
        self.log_dir = log_dir
        self.watch: LivenessWatch | None = None
        self.log_dir.mkdir(parents=True, exist_ok=True)

    def start(self, name_filter: tuple[str, ...] | None = None) -> None:
        for child in self.members:
            if child.process is None and (name_filter is None or child.name in name_filter):
                log = open(self.log_dir / f'{child.name}.log', 'w')
                child.process = subprocess.Popen(
                    child.argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                    env={**os.environ, SUPERVISOR_PID_ENV: str(os.getpid())})

    def dead(self, optional: bool = False) -> list[Child]:
        return [c for c in self.members if c.process is not None and c.optional == optional
                and c.process.poll() is not None]

    def exit_line(self, child: Child) -> str:
        log = self.log_dir / f'{child.name}.log'
        held = f' ({", ".join(child.nodes)})' if child.nodes != (child.name,) else ''
        return (f'{child.name}{held} exited with {child.process.returncode}: '
                f'{last_log_line(log)} (log: {log})')

    def failure(self) -> str | None:
        """Say which required child died or stalled (and why, as far as bringup can tell)."""
        dead = self.dead()
        if dead:
            return self.exit_line(dead[0])
        stalled = self.stalled(optional=False)
        if stalled:
            (name, silent), others = stalled[0], [n for n, _ in stalled[1:]]
            also = f'; silent since too: {", ".join(others)}' if others else ''
            return f'{stall_line(name, silent)}{also}; stopping the node set'
        return None

    def stalled(self, optional: bool) -> list[tuple[str, float]]:
        """Return the stalled nodes of the optional (or required) children, longest first."""
        of_kind = {n for c in self.members if c.optional == optional for n in c.nodes}
        return [(n, s) for n, s in (self.watch.stalled() if self.watch else []) if n in of_kind]

    def stop(self) -> dict[str, int]:
        codes = {}
        for group in self.STOP_ORDER:
            running = [c for c in self.members if c.name in group and c.process is not None]
            for child in running:
                if child.process.poll() is None:
                    child.process.send_signal(signal.SIGINT)
            # One deadline for the group, from the signal: it waits for its slowest member
            # anyway (the driver's park), and one wait after another summed their timeouts.
            deadline = time.monotonic() + max(
                (STOP_TIMEOUT_OVERRIDES_S.get(c.name, STOP_TIMEOUT_S) for c in running),
                default=0.0)
            for child in running:
                try:
                    codes[child.name] = child.process.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    child.process.kill()
                    codes[child.name] = child.process.wait()
            if running and 'servo_driver' in group:
                time.sleep(STOP_SETTLE_S)
        return codes


def stall_line(name: str, silent: float) -> str:
    """Say that a node's heartbeat topics fell silent (its process alive)."""
    topics = ', '.join('its status on /diagnostics' if topic == '/diagnostics' else topic
                       for topic, _ in HEARTBEATS[name])
    return (f'{name} stalled: nothing on {topics} for {silent:.1f} s (its process is alive '
            'but not working)')


def _wait_for_path(path: Path, timeout: float, supervisor: Supervisor, stop: dict) -> bool:
    deadline = time.monotonic() + timeout
    while not path.exists():
        if time.monotonic() > deadline or supervisor.failure() or stop['requested']:
            return False
        time.sleep(0.05)
    return True


def last_log_line(path: Path) -> str:
    """Return the last non-empty line of a child's log: its one-line error, if it gave one."""
    try:
        lines = [line for line in path.read_text(errors='replace').splitlines() if line.strip()]
    except OSError:
        return ''
    return lines[-1].strip() if lines else ''


def check_arguments(args: argparse.Namespace) -> str | None:
    """Return why the node set cannot start with these arguments, or None."""
    try:
        args.namespace = robot_namespace(args.namespace)
    except NamespaceError as error:
        return str(error)
    args.link = args.link or mock_link_path(robot_name(args.namespace))
    if not 0 <= args.foxglove_port <= 65535:
        return (f'--foxglove-port must be within 0..65535 (0 = any free port), got '
                f'{args.foxglove_port}')
    if not (math.isfinite(args.stall_timeout) and args.stall_timeout > 0):
        return f'--stall-timeout must be a number of seconds > 0, got {args.stall_timeout}'
    names = (args.compose or '').split(',')
    if args.compose and (len(set(names)) < 2 or not set(names) <= set(COMPOSABLE)):
        return (f'--compose takes two or more of {",".join(COMPOSABLE)}, comma-separated, '
                f'got {args.compose!r}')
    try:
        check_params_files(['--params-file', args.params_file])
    except ConfigurationError as error:
        return str(error)
    if args.geometry_overlay:
        try:
            load_geometry(None, args.geometry_overlay)
        except ModelError as error:
            return str(error)
    if args.hardware:
        try:
            mode = os.stat(args.hardware).st_mode
        except OSError as error:
            return f'serial port {args.hardware}: {error.strerror}'
        if not stat.S_ISCHR(mode):
            return (f'serial port {args.hardware} is not a character device (a Maestro is '
                    f'/dev/ttyACM0 or /dev/serial/by-id/...)')
    else:
        try:
            PtyPort(args.link).check_link()
        except SerialLinkError as error:
            return str(error)
    return None


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='bringup', description=__doc__.splitlines()[0])
    parser.add_argument('--hardware', metavar='PORT',
                        help='drive a real Maestro on PORT (e.g. /dev/ttyACM0), not the mock')
    parser.add_argument('--namespace', default='', metavar='NAME',
                        help='run the set under this ROS namespace (one per robot, e.g. robot1)')
    parser.add_argument('--link', default='', help="the mock's pty symlink (default "
                        f'{mock_link_path()}, or {mock_link_path("<robot>")} with --namespace)')
    parser.add_argument('--params-file', default=str(config_dir() / 'flipper_params.yaml'))
    parser.add_argument('--demo', action='store_true',
                        help='run the mock swim demo (forward, turn, stop), then exit')
    parser.add_argument('--runs-dir', default=os.environ.get('FLIPPER_RUNS_DIR', 'runs'),
                        help='where the run folder (logs, bag, demo plots) goes')
    parser.add_argument('--no-record', dest='record', action='store_false',
                        help='do not record every topic to <run folder>/bag')
    parser.add_argument('--foxglove-host', default='127.0.0.1', metavar='ADDRESS',
                        help='address of the Foxglove live view (default 127.0.0.1, this '
                        'computer only; 0.0.0.0 opens it, with its e-stop and cmd_vel, to the '
                        'network)')
    parser.add_argument('--foxglove-port', type=int, default=FOXGLOVE_DEFAULT_PORT,
                        metavar='PORT', help=f'its port (default {FOXGLOVE_DEFAULT_PORT}; 0 = '
                        'any free port, printed once it serves)')
    parser.add_argument('--no-state-publisher', dest='state_publisher', action='store_false',
                        help='do not start state_publisher (robot_description, /tf, '
                             '/tf_static for ROS tools)')
    parser.add_argument('--compose', nargs='?', const=','.join(COMPOSED), metavar='NODES',
                        help=f'run these nodes (default {",".join(COMPOSED)}) in one '
                             'flipper_container process, on one executor; without it '
                             f'{" and ".join(CONSUMERS)} share one')
    parser.add_argument('--no-compose', dest='compose', action='store_const', const='',
                        help='run every node in a process of its own')
    parser.add_argument('--geometry-overlay', metavar='YAML', help='fitted constants '
                        '(flipper_model fit --out) for the mock, the gait and the estimator')
    parser.add_argument('--no-foxglove', dest='foxglove', action='store_false',
                        help='do not start the Foxglove live view (foxglove_server)')
    parser.add_argument('--deadman', action=argparse.BooleanOptionalAction,
                        help='the driver activates only once it hears `flipperctl deadman` '
                        '(require_estop_lock; default: on with --hardware, off on the mock)')
    parser.add_argument('--stall-timeout', type=float, default=DEFAULT_STALL_TIMEOUT_S,
                        metavar='S', help='a node silent this long on all its heartbeat '
                        f'topics is stalled: stop the set (default {DEFAULT_STALL_TIMEOUT_S:g})')
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    problem = check_arguments(args)
    try:
        configure_dds()   # before the children: they inherit what it sets
    except DiscoveryError as error:
        problem = problem or str(error)
    if problem:
        print(f'bringup: error: {problem}', file=sys.stderr)
        return 2
    robot = robot_name(args.namespace)
    run_dir = Path(args.runs_dir) / time.strftime(f'run-{robot}{"-" * bool(robot)}%Y%m%d-%H%M%S')
    supervisor = Supervisor(children(args, run_dir), run_dir / 'logs')
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    code = 1
    try:
        supervisor.watch = LivenessWatch([n for c in supervisor.members for n in c.nodes],
                                         args.namespace,
                                         args.stall_timeout)
        code = _run(args, run_dir, supervisor)
        return code
    finally:
        close_ros(supervisor.watch, code)


def close_ros(watch: LivenessWatch | None, exit_code: int) -> None:
    """Close the liveness watch and rclpy, bounded as a node's teardown is.

    Once every child has stopped: Fast DDS once hung here for good, in a publisher's
    destructor (`ResourceEvent::unregister_timer`), with bringup deaf to SIGINT and SIGTERM.
    """
    cancel = exit_when_overdue(TEARDOWN_BOUND_S, lambda: exit_code, 'after every node stopped')
    if watch is not None:
        watch.close()
    rclpy.try_shutdown()
    cancel()


def _supervise(supervisor: Supervisor, stop: dict) -> int:
    """Wait for Ctrl-C or a failure; say when the set is up, and the driver's problems."""
    said, up, shown, lost = '', False, False, set()
    while not stop['requested']:
        for child in supervisor.dead(optional=True):
            if child.name not in lost:
                lost.add(child.name)
                supervisor.watch.forget(child.nodes)   # its silence is said, not a stall
                print(f'bringup: {supervisor.exit_line(child)}; the robot runs on without it',
                      file=sys.stderr, flush=True)
        for name, silent in supervisor.stalled(optional=True):   # said once, then not watched
            supervisor.watch.forget((name,))
            print(f'bringup: {stall_line(name, silent)}; the robot runs on without it',
                  file=sys.stderr, flush=True)
        if not shown and (address := foxglove_address(supervisor.log_dir.parent)):
            shown = True
            print(f'bringup: Foxglove live view at {address} (Foxglove: Open connection -> '
                  'Foxglove WebSocket)', flush=True)
        failure = supervisor.failure()
        if failure:
            print(f'bringup: {failure}', file=sys.stderr, flush=True)
            return 1
        if not up and supervisor.watch.all_heard():
            up = True
            print(f'bringup: all nodes up ({", ".join(supervisor.watch.watched)} heard)',
                  flush=True)
        problem = supervisor.watch.driver_problem
        if problem and problem != said:
            print(f'bringup: servo_driver: {problem}', file=sys.stderr, flush=True)
        said = problem
        time.sleep(0.05)
    return 0


def _run(args: argparse.Namespace, run_dir: Path, supervisor: Supervisor) -> int:
    stop = {'requested': False}

    def request_stop(signum, frame) -> None:
        stop['requested'] = True

    for number in STOP_SIGNALS:
        signal.signal(number, request_stop)
    if not args.hardware:   # the driver opens the mock's pty at configure: wait for it
        supervisor.start(('mock_hardware',))
        if not _wait_for_path(Path(args.link), START_TIMEOUT_S, supervisor, stop):
            supervisor.stop()
            print(f'bringup: error: mock_hardware did not create {args.link}; see '
                  f'{run_dir / "logs" / "mock_hardware.log"}', file=sys.stderr)
            return 1
    supervisor.start()
    print(f'bringup: started {", ".join(c.name for c in supervisor.members)}; '
          f'logs in {run_dir / "logs"}', flush=True)
    code = 0
    try:
        if args.demo:
            from flipper_control.tools.demo import run_demo
            code = run_demo(run_dir, stop, supervisor, args.namespace)
        else:
            code = _supervise(supervisor, stop)
    finally:
        started = time.monotonic()
        codes = supervisor.stop()
        print(f'bringup: stopped in {time.monotonic() - started:.2f} s '
              f'({", ".join(f"{k} {v}" for k, v in codes.items())})', flush=True)
        if args.record and (run_dir / 'bag' / 'metadata.yaml').exists():
            print(f'bringup: bag of the run: {(run_dir / "bag").resolve()} '
                  f'(flipper_bag info {run_dir / "bag"})', flush=True)
    return code


if __name__ == '__main__':
    sys.exit(main())

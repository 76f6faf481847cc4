"""flipperctl: operate a running flipper_control set (degrees accepted here, labelled)."""

import argparse
import math
import signal
import sys
import time

from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters
import rclpy
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from flipper_control.dds import configure_dds, DiscoveryError
from flipper_control.namespace import driver_status, NamespaceError, robot_namespace
from flipper_control.phases import phase_name
from flipper_control.stop_signals import STOP_SIGNALS
from flipper_control.tools import EARLY_SIGNALS, EXIT_INTERRUPTED
from flipper_control.tools.arguments import number_in
from flipper_interfaces_msgs.action import Swim
from flipper_interfaces_msgs.msg import FlipperEstimate, GaitParams, GaitState
from flipper_interfaces_msgs.srv import SetGait

MODES = {'stop': GaitParams.MODE_STOP, 'swim': GaitParams.MODE_SWIM, 'hold': GaitParams.MODE_HOLD}
CALL_ATTEMPT_S = 1.0
SPIN_S = 0.05   # a signal is acted on within this (Python runs its handler between spins)
# After a cancel: the gait parks at the end of the push or within 1 s (gait/machine.py
# MAX_STOP_DELAY_S), then the result comes back; a second signal stops waiting.
PARK_WAIT_S = 5.0
TRIGGERS = {'start': 'flipper/start', 'stop': 'flipper/stop', 'estop': 'estop',
            'reset-estop': 'reset_estop'}


class CtlError(Exception):
    """A one-line failure for the operator."""


class Interrupted(Exception):
    """SIGINT or SIGTERM arrived while flipperctl was waiting."""


class Ctl:
    """flipperctl's node, with its own SIGINT/SIGTERM handling.

    rclpy's handler would shut the context down, and a goal could then not be cancelled.
    """

    def __init__(self, timeout: float, namespace: str) -> None:
        self.timeout = timeout
        self.namespace = namespace
        self.signals = EARLY_SIGNALS   # appended to by the handlers (early and on_signal)
        self.handled = 0   # signals acted on so far
        self.node = rclpy.create_node('flipperctl', namespace=namespace or '/')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def on_signal(self, signum: int, _frame) -> None:
        self.signals.append(signum)

    def spin_until(self, done, timeout: float) -> bool:
        """Spin until done() or timeout; raise Interrupted on a signal not yet acted on."""
        deadline = time.monotonic() + timeout
        while not done() and time.monotonic() < deadline:
            if len(self.signals) > self.handled:
                self.handled = len(self.signals)
                raise Interrupted
            self.executor.spin_once(timeout_sec=SPIN_S)
        return done()

    def wait(self, future, what: str):
        if not self.spin_until(future.done, self.timeout):
            raise CtlError(f'no answer from {what} within {self.timeout:g} s')
        return future.result()

    def call(self, kind, name: str, request):
        """Call a service, retrying: a new client's first request can be lost in DDS.

        The server's reply writer may not have matched the client yet; every request here
        is idempotent, so a retry is safe.
        """
        client = self.node.create_client(kind, name)
        if not self.spin_until(client.service_is_ready, self.timeout):
            raise CtlError(f'service {self.resolve(name)} is not available (is bringup '
                           'running?)')
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            future = client.call_async(request)
            if self.spin_until(future.done, min(CALL_ATTEMPT_S, deadline - time.monotonic())):
                return future.result()
            client.remove_pending_request(future)
        raise CtlError(f'no answer from {self.resolve(name)} within {self.timeout:g} s')

    def resolve(self, name: str) -> str:
        return self.node.resolve_service_name(name)


def gait_from_args(args: argparse.Namespace) -> GaitParams:
    """GaitParams from flags (degrees at this edge) or a preset name."""
    params = GaitParams(mode=MODES[args.mode], preset=args.preset or '')
    if args.preset:
        return params
    values = {'left_spread': math.radians(args.left_deg), 'closed_spread':
              math.radians(args.closed_deg), 'right_spread': math.radians(
                  args.right_deg if args.right_deg is not None else args.left_deg),
              'swing_amplitude': args.amplitude, 'push_velocity': args.push,
              'recover_velocity': args.recover, 'glide_duration': args.glide}
    for name, value in values.items():
        setattr(params, name, float(value))
    return params


def _set_gait(ctl: Ctl, args) -> int:
    response = ctl.call(SetGait, 'flipper/set_gait', SetGait.Request(params=gait_from_args(args)))
    applied = response.applied
    print(f'{"applied" if response.success else "rejected"}: {response.message}')
    print(f'  in force: left {math.degrees(applied.left_spread):.0f} deg, right '
          f'{math.degrees(applied.right_spread):.0f} deg, push {applied.push_velocity:.2f} rad/s')
    return 0 if response.success else 1


UINT32_MAX = 2**32 - 1   # Swim.Goal.strokes
RATE_HZ = number_in(1.0, 1000.0, 'Hz')   # deadman --rate


def _stroke_count(text: str) -> int:
    """Parse a stroke count the Swim goal's uint32 holds (0 = until stopped)."""
    try:
        count = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a whole number') from None
    if not 0 <= count <= UINT32_MAX:
        raise argparse.ArgumentTypeError(f'{count} is outside 0..{UINT32_MAX}')
    return count


def _prove_reply_path(ctl: Ctl, action: str) -> None:
    """Have the action server answer us once before the goal, which must not be resent.

    A new client's first request is lost when the server's reply writer has not yet matched
    the client's reader (a goal answered into the void: "no answer within 10 s"). A result
    request for an unknown goal is idempotent and retried (Ctl.call); its reader is announced
    after the action client's, and discovery is reliable and in order, so once it is
    answered the goal's reply path is matched too.
    """
    ctl.call(Swim.Impl.GetResultService, f'{action}/_action/get_result',
             Swim.Impl.GetResultService.Request())


def _swim(ctl: Ctl, args) -> int:
    client = ActionClient(ctl.node, Swim, 'flipper/swim')
    if not ctl.spin_until(client.server_is_ready, ctl.timeout):
        raise CtlError(f'action {ctl.resolve("flipper/swim")} is not available (is bringup '
                       'running?)')
    goal = Swim.Goal(params=gait_from_args(args), strokes=args.strokes)
    goal.params.mode = GaitParams.MODE_SWIM
    _prove_reply_path(ctl, 'flipper/swim')

    def feedback(message) -> None:
        f = message.feedback
        total = args.strokes or 'inf'
        print(f'\r  stroke {f.stroke}/{total}  {phase_name(f.phase):<8} predicted '
              f'{f.predicted_distance * 100:6.1f} cm', end='', flush=True)

    sent = client.send_goal_async(goal, feedback_callback=feedback)
    try:
        handle = ctl.wait(sent, 'flipper/swim')
    except Interrupted:   # the goal may be accepted already: take the answer, then cancel
        if not ctl.spin_until(sent.done, ctl.timeout) or not sent.result().accepted:
            raise
        return _cancel(ctl, sent.result(), sent.result().get_result_async())
    if not handle.accepted:
        raise CtlError('swim goal rejected (see gait_phase log for the reason)')
    result_future = handle.get_result_async()
    try:
        ctl.spin_until(result_future.done, math.inf)
    except Interrupted:
        return _cancel(ctl, handle, result_future)
    _print_result(result_future.result().result)
    return 0


def _cancel(ctl: Ctl, handle, result_future) -> int:
    """Cancel the goal after a signal, wait (bounded) for the gait to park, exit 130."""
    print(f'\n  {signal.Signals(ctl.signals[-1]).name}: cancelling; the gait finishes at a '
          'safe point and parks', flush=True)
    try:
        cancel = handle.cancel_goal_async()
        answered = ctl.spin_until(cancel.done, ctl.timeout)
        parked = answered and ctl.spin_until(result_future.done, PARK_WAIT_S)
    except Interrupted:
        print('  second signal: not waiting for the park', file=sys.stderr)
        return EXIT_INTERRUPTED
    if not answered:
        print(f'flipperctl: error: no answer to the cancel within {ctl.timeout:g} s; the robot '
              'may still swim (flipperctl estop stops it)', file=sys.stderr)
    elif not parked:
        print(f'flipperctl: error: the goal did not end within {PARK_WAIT_S:g} s of the '
              'cancel (flipperctl estop stops it)', file=sys.stderr)
    else:
        outcome = result_future.result()
        _print_result(outcome.result, '' if outcome.status == GoalStatus.STATUS_CANCELED
                      else f' (goal status {outcome.status}, not cancelled)')
    return EXIT_INTERRUPTED


def _print_result(result: Swim.Result, note: str = '') -> None:
    print(f'\n{result.message}: {result.strokes_completed} strokes, predicted '
          f'{result.predicted_distance * 100:.1f} cm{note}', flush=True)


def _listen(ctl: Ctl) -> dict:
    """Subscribe to the three status sources; return topic -> latest message (filled by spin)."""
    heard: dict = {}

    def keep(topic: str):
        return lambda message: heard.__setitem__(topic, message)

    def keep_driver(message: DiagnosticArray) -> None:
        status = driver_status(message, ctl.namespace)   # other robots share /diagnostics
        if status is not None:
            heard['/diagnostics'] = status
    ctl.node.create_subscription(GaitState, 'flipper/gait_state', keep('gait_state'), 10)
    ctl.node.create_subscription(FlipperEstimate, 'flipper/estimate', keep('estimate'), 10)
    ctl.node.create_subscription(DiagnosticArray, '/diagnostics', keep_driver, 10)
    return heard


STATUS_SOURCES = {'gait_state': 'flipper/gait_state (is gait_phase running?)',
                  '/diagnostics': '/diagnostics from the driver (is servo_driver running?)',
                  'estimate': 'flipper/estimate (is the estimator running?)'}


def _status(ctl: Ctl, args) -> int:
    """Wait up to --timeout for every source (discovery included), then say what is missing."""
    heard = _listen(ctl)
    ctl.spin_until(lambda: len(heard) == len(STATUS_SOURCES), ctl.timeout)
    if 'gait_state' in heard:
        _print_gait(heard['gait_state'])
    if '/diagnostics' in heard:
        status = heard['/diagnostics']
        values = ', '.join(f'{kv.key}={kv.value}' for kv in status.values)
        print(f'driver: {status.message}; {values}')
    if 'estimate' in heard:
        _print_estimate(heard['estimate'])
    missing = [text for source, text in STATUS_SOURCES.items() if source not in heard]
    for text in missing:
        print(f'flipperctl: nothing on {text} within {ctl.timeout:g} s', file=sys.stderr)
    return 1 if missing else 0


def _print_gait(state: GaitState) -> None:
    p = state.params
    print(f'gait: {phase_name(state.phase)} stroke {state.stroke} ({state.phase_elapsed:.2f}/'
          f'{state.phase_duration:.2f} s); preset {p.preset or "-"}; left '
          f'{math.degrees(p.left_spread):.0f} deg, right {math.degrees(p.right_spread):.0f} deg, '
          f'push {p.push_velocity:.2f} rad/s')


def _print_estimate(estimate: FlipperEstimate) -> None:
    print(f'estimate: thrust {estimate.total_thrust:.3f} N, drag {estimate.total_drag:.3f} N, '
          f'yaw moment {estimate.yaw_moment:.4f} N*m, area '
          f'{(estimate.left.area + estimate.right.area) * 1e4:.1f} cm^2')


DEADMAN_RATE_HZ = 10.0   # well inside the driver's estop_lock_timeout_s (0.5 s by default)
DEADMAN_FIND_S = 2.0     # how long to look for the robot's servo_driver before warning


class _LockTimeoutQuery:
    """Ask the robot's servo_driver for its estop_lock_timeout_s (s) until it answers.

    Discovery can take seconds on a loaded host or a slow link, and the driver may start
    after the deadman: the question stays open for as long as the deadman runs.
    """

    def __init__(self, ctl: Ctl) -> None:
        self.client = ctl.node.create_client(GetParameters, 'servo_driver/get_parameters')
        self.future = None
        self.value: float | None = None

    def poll(self) -> float | None:
        if self.value is None and self.future is None and self.client.service_is_ready():
            self.future = self.client.call_async(
                GetParameters.Request(names=['estop_lock_timeout_s']))
        elif self.future is not None and self.future.done():
            values = self.future.result().values if self.future.result() else []
            self.future = None
            self.value = values[0].double_value if values else None
        return self.value


def _too_slow(rate_hz: float, lock_timeout: float) -> str | None:
    """Say why a deadman at rate_hz would e-stop a driver that times out after lock_timeout."""
    period = 1.0 / rate_hz
    if period <= lock_timeout / 2:   # one lost message must not e-stop the robot
        return None
    return (f'--rate {rate_hz:g} sends every {period:.2g} s, but the driver e-stops after '
            f'{lock_timeout:g} s of silence: use --rate {math.ceil(2 / lock_timeout):g} or more')


DEADMAN_STOP_REPEATS = 3   # a final "stop" sent a few times: one lost sample must not matter


def _deadman(ctl: Ctl, args) -> int:
    """Hold the robot's estop_lock released while running; engage it on a signal.

    The driver engages its e-stop when this goes silent (the link drops, the laptop sleeps)
    or true; it stays engaged until reset-estop, with this running again. A rate too slow
    for the driver's lock timeout is refused as soon as the driver answers.
    """
    publisher = ctl.node.create_publisher(Bool, 'estop_lock', 10)
    query = _LockTimeoutQuery(ctl)
    started, warned = time.monotonic(), False
    try:
        ctl.spin_until(lambda: query.poll() is not None, DEADMAN_FIND_S)
        print(f'deadman: estop_lock released at {args.rate:g} Hz on '
              f'{ctl.node.resolve_topic_name("estop_lock")}; Ctrl-C engages the e-stop',
              flush=True)
        while True:
            timeout = query.poll()
            if timeout is not None and (reason := _too_slow(args.rate, timeout)):
                print(f'flipperctl: error: {reason}', file=sys.stderr)
                return 2
            if timeout is None and not warned and time.monotonic() - started >= DEADMAN_FIND_S:
                warned = True
                print(f'flipperctl: warning: no servo_driver answered under '
                      f'{ctl.node.get_namespace()} within {DEADMAN_FIND_S:g} s (another '
                      '--namespace or ROS_DOMAIN_ID?): this deadman protects nothing until '
                      'one does', file=sys.stderr, flush=True)
            publisher.publish(Bool(data=False))
            ctl.spin_until(lambda: False, 1.0 / args.rate)
    except Interrupted:
        for _ in range(DEADMAN_STOP_REPEATS):
            publisher.publish(Bool(data=True))
            ctl.executor.spin_once(timeout_sec=SPIN_S)
        print('deadman: e-stop engaged (estop_lock true)', flush=True)
        return EXIT_INTERRUPTED


def _trigger(ctl: Ctl, args) -> int:
    response = ctl.call(Trigger, TRIGGERS[args.command], Trigger.Request())
    print(response.message)
    return 0 if response.success else 1


def _gait_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--preset', help='a preset of config/gaits.yaml (other flags ignored)')
    parser.add_argument('--mode', choices=MODES, default='swim')
    parser.add_argument('--left-deg', type=float, default=85.0, help='left push spread (deg)')
    parser.add_argument('--right-deg', type=float, help='right push spread (deg; default: left)')
    parser.add_argument('--closed-deg', type=float, default=0.0, help='closed spread (deg)')
    parser.add_argument('--amplitude', type=float, default=0.8,
                        help='swing amplitude (rad); in hold mode the held swing angle')
    parser.add_argument('--push', type=float, default=5.0, help='push swing rate (rad/s)')
    parser.add_argument('--recover', type=float, default=2.0, help='recover swing rate (rad/s)')
    parser.add_argument('--glide', type=float, default=0.3, help='glide duration (s)')


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='flipperctl', description=__doc__)
    parser.add_argument('--timeout', type=number_in(0.1, 3600.0, 's'), default=5.0,
                        help='seconds to wait for nodes')
    parser.add_argument('--namespace', default='', metavar='NAME',
                        help="the robot's namespace (bringup --namespace NAME); default: none")
    sub = parser.add_subparsers(dest='command', required=True)
    for name in TRIGGERS:
        sub.add_parser(name).set_defaults(run=_trigger)
    _gait_flags(gait := sub.add_parser('set-gait', help='replace the gait'))
    gait.set_defaults(run=_set_gait)
    swim = sub.add_parser('swim', help='swim N strokes (0 = until Ctrl-C) with progress')
    swim.add_argument('strokes', type=_stroke_count)
    _gait_flags(swim)
    swim.set_defaults(run=_swim)
    sub.add_parser('status', help='gait state, driver diagnostics, last estimate').set_defaults(
        run=_status)
    deadman = sub.add_parser('deadman', help='keep estop_lock released until Ctrl-C (which '
                             'engages the e-stop); the robot stops when this goes silent')
    deadman.add_argument('--rate', type=RATE_HZ, default=DEADMAN_RATE_HZ,
                         help=f'messages per second (default {DEADMAN_RATE_HZ:g})')
    deadman.set_defaults(run=_deadman)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        namespace = robot_namespace(args.namespace)
    except NamespaceError as error:
        parser.error(str(error))
    try:
        configure_dds()
    except DiscoveryError as error:
        parser.error(str(error))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    ctl = Ctl(args.timeout, namespace)
    for signum in STOP_SIGNALS:
        signal.signal(signum, ctl.on_signal)
    try:
        return args.run(ctl, args)
    except CtlError as error:
        print(f'flipperctl: error: {error}', file=sys.stderr)
        return 1
    except Interrupted:
        print(f'flipperctl: interrupted by {signal.Signals(ctl.signals[-1]).name}',
              file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        ctl.node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())

"""flipperctl: operate a running flipper_control set (degrees accepted here, labelled)."""

import argparse
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from std_srvs.srv import Trigger

from flipper_control.nodes.common import prefer_udp_transport
from flipper_interfaces_msgs.action import Swim
from flipper_interfaces_msgs.msg import FlipperEstimate, GaitParams, GaitState
from flipper_interfaces_msgs.srv import SetGait

PHASES = ('IDLE', 'PUSH', 'GLIDE', 'RECOVER', 'HOLD')
MODES = {'stop': GaitParams.MODE_STOP, 'swim': GaitParams.MODE_SWIM, 'hold': GaitParams.MODE_HOLD}
CALL_ATTEMPT_S = 1.0
TRIGGERS = {'start': 'flipper/start', 'stop': 'flipper/stop', 'estop': 'estop',
            'reset-estop': 'reset_estop'}


class CtlError(Exception):
    """A one-line failure for the operator."""


class Ctl:
    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self.node = rclpy.create_node('flipperctl')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def wait(self, future, what: str):
        self.executor.spin_until_future_complete(future, timeout_sec=self.timeout)
        if not future.done():
            raise CtlError(f'no answer from {what} within {self.timeout:g} s')
        return future.result()

    def call(self, kind, name: str, request):
        """Call a service, retrying: a new client's first request can be lost in DDS.

        The server's reply writer may not have matched the client yet; every request here
        is idempotent, so a retry is safe.
        """
        client = self.node.create_client(kind, name)
        if not client.wait_for_service(timeout_sec=self.timeout):
            raise CtlError(f'service {name} is not available (is bringup running?)')
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            future = client.call_async(request)
            self.executor.spin_until_future_complete(future, timeout_sec=min(
                CALL_ATTEMPT_S, max(deadline - time.monotonic(), 0.01)))
            if future.done():
                return future.result()
            client.remove_pending_request(future)
        raise CtlError(f'no answer from {name} within {self.timeout:g} s')

    def latest(self, kind, topic: str, wait_s: float):
        box = []
        self.node.create_subscription(kind, topic, box.append, 10)
        deadline = time.monotonic() + wait_s
        while not box and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return box[-1] if box else None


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


def _stroke_count(text: str) -> int:
    """Parse a stroke count the Swim goal's uint32 holds (0 = until stopped)."""
    try:
        count = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a whole number') from None
    if not 0 <= count <= UINT32_MAX:
        raise argparse.ArgumentTypeError(f'{count} is outside 0..{UINT32_MAX}')
    return count


def _swim(ctl: Ctl, args) -> int:
    client = ActionClient(ctl.node, Swim, 'flipper/swim')
    if not client.wait_for_server(timeout_sec=ctl.timeout):
        raise CtlError('action flipper/swim is not available (is bringup running?)')
    goal = Swim.Goal(params=gait_from_args(args), strokes=args.strokes)
    goal.params.mode = GaitParams.MODE_SWIM

    def feedback(message) -> None:
        f = message.feedback
        total = args.strokes or 'inf'
        print(f'\r  stroke {f.stroke}/{total}  {PHASES[f.phase]:<8} predicted '
              f'{f.predicted_distance * 100:6.1f} cm', end='', flush=True)

    handle = ctl.wait(client.send_goal_async(goal, feedback_callback=feedback), 'flipper/swim')
    if not handle.accepted:
        raise CtlError('swim goal rejected (see gait_phase log for the reason)')
    result_future = handle.get_result_async()
    try:
        while not result_future.done():
            ctl.executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        print('\n  cancelling: the gait finishes at a safe point and parks')
        ctl.wait(handle.cancel_goal_async(), 'cancel')
        while not result_future.done():
            ctl.executor.spin_once(timeout_sec=0.1)
    result = result_future.result().result
    print(f'\n{result.message}: {result.strokes_completed} strokes, predicted '
          f'{result.predicted_distance * 100:.1f} cm')
    return 0


def _status(ctl: Ctl, args) -> int:
    state = ctl.latest(GaitState, 'flipper/gait_state', ctl.timeout)
    diagnostics = ctl.latest(DiagnosticArray, 'diagnostics', 1.5)
    estimate = ctl.latest(FlipperEstimate, 'flipper/estimate', 1.0)
    if state is None:
        raise CtlError('no flipper/gait_state (is gait_phase running?)')
    p = state.params
    print(f'gait: {PHASES[state.phase]} stroke {state.stroke} ({state.phase_elapsed:.2f}/'
          f'{state.phase_duration:.2f} s); preset {p.preset or "-"}; left '
          f'{math.degrees(p.left_spread):.0f} deg, right {math.degrees(p.right_spread):.0f} deg, '
          f'push {p.push_velocity:.2f} rad/s')
    if diagnostics is not None:
        for status in diagnostics.status:
            values = ', '.join(f'{kv.key}={kv.value}' for kv in status.values)
            print(f'driver: {status.message}; {values}')
    else:
        print('driver: no diagnostics')
    if estimate is not None:
        print(f'estimate: thrust {estimate.total_thrust:.3f} N, drag {estimate.total_drag:.3f} N,'
              f' yaw moment {estimate.yaw_moment:.4f} N*m, area '
              f'{(estimate.left.area + estimate.right.area) * 1e4:.1f} cm^2')
    return 0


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
    parser.add_argument('--timeout', type=float, default=5.0, help='seconds to wait for nodes')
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
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    prefer_udp_transport()
    rclpy.init()
    ctl = Ctl(args.timeout)
    try:
        return args.run(ctl, args)
    except CtlError as error:
        print(f'flipperctl: error: {error}', file=sys.stderr)
        return 1
    finally:
        ctl.node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())

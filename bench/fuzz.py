"""Fuzzing every input surface with hypothesis; the ROS surfaces against the real node set.

Run: source scripts/env.sh && python bench/fuzz.py [--cases 10000] [--surfaces NAME ...]
    [--seed 0]

Plain surfaces (no DDS): the three YAML files mutated field by field, the driver's reply
parser fed by a hostile device, bag files mutated byte by byte, the gait core fed any gait,
the recorder's bag writer on a filesystem that fills at a drawn byte.
ROS surfaces: bringup on the mock in a ROS domain of its own; this process publishes and
calls what an operator can (flipper/command, cmd_vel, water_current, estop_lock, SetGait,
Swim goals and cancels, InjectFault, every node's parameters), and starts Swim clients
(flipperctl swim) that die by SIGKILL, SIGHUP or SIGTERM mid-swim. After every
case: bringup and every node are alive (each heartbeat arrived within 1.5 s), a rejection
has a reason, what was accepted is within bounds, the mock's pulses stayed within the
calibrated range. After each ROS surface: stop, and the mock parks within the bounded
time. Prints a table; docs/reliability.md records a run. test/test_fuzz.py runs the same
surfaces, fewer cases.
"""

import argparse
from collections.abc import Callable
from dataclasses import dataclass, field
import math
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

from hypothesis import given, HealthCheck, seed, settings
from hypothesis import strategies as st
import numpy as np
import yaml

from flipper_control.bag.errors import BagError
from flipper_control.bag.reader import BagReader
from flipper_control.bag.writer import BagWriter
from flipper_control.gait.errors import GaitError
from flipper_control.gait.machine import GaitMachine, MAX_STOP_DELAY_S
from flipper_control.gait.params import apply_limits, Gait, GaitLimits, load_presets
from flipper_control.hardware.calibration import load_calibration
from flipper_control.hardware.driver_core import DriverCore, FEEDBACK_REPLY_LENGTH
from flipper_control.hardware.errors import CalibrationError
from flipper_control.model.errors import ModelError
from flipper_control.model.estimate import estimate_pair
from flipper_control.model.geometry import load_geometry
from flipper_control.model.stroke import MAX_PHASE_S, MIN_SWING_PHASE_S
from flipper_control.nodes.gait_phase import SWIM_CLIENT_GONE_S
from flipper_control.phases import Phase, SWIMMING
from flipper_control.yaml_file import config_dir

ROOT = Path(__file__).resolve().parents[1]
CONFIG = config_dir()
CALIBRATION = load_calibration(CONFIG / 'calibration.yaml')
ANGLE_TOLERANCE_RAD = 0.02
HEARTBEAT_S = 1.5
PARK_BOUND_S = MAX_STOP_DELAY_S + 3.0   # stop delay, then the servo lag and the park hold
# Set at run time without a /clock, use_sim_time stops a node's ROS timers: bringup then
# reports the stall and stops the set (safe, by design), which would end the run.
UNFUZZED_PARAMETERS = {'use_sim_time'}
DDS_LEASE_S = 3.0   # config/fastdds_profile.xml leaseDuration: a killed participant goes then
CLIENT_GONE_BOUND_S = DDS_LEASE_S + SWIM_CLIENT_GONE_S + 2.0
DYING_CLIENT_CASES = 30   # at most; half the other surfaces' count (see dying_cases)
DYING_AFTER_MAX_S = 1.5   # the kill comes 0 to this long after the swim started
SEED = 0

floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.floats(-10, 10), st.sampled_from([0.0, -0.0, 1e-12, 1e300, -1e-300]))
# Gait fields (spreads, amplitude, rates, glide): half the gaits plausible, so the cases
# reach the state machine and the node set, not only the validation.
gait_floats = st.one_of(st.floats(0.0, 3.2), st.floats(0.01, 20.0), floats)
gait_values = st.one_of(st.tuples(*[st.floats(0.05, 3.0)] * 7), st.tuples(*[gait_floats] * 7))
yaml_values = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), floats,
                        st.text(max_size=12), st.lists(floats, max_size=4),
                        st.dictionaries(st.text(max_size=5), st.integers(), max_size=2))


@dataclass
class Outcome:
    """What one surface did: cases, how they ended, failures with the case that made them."""

    surface: str
    cases: int = 0
    accepted: int = 0
    rejected: int = 0
    failures: list[str] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)
    extra: str = ''

    def fail(self, why: str) -> None:
        if len(self.failures) < 20:
            self.failures.append(why)

    def row(self) -> str:
        times = np.array(self.seconds or [0.0]) * 1e3
        return (f'{self.surface:<18} {self.cases:>6} {self.accepted:>8} {self.rejected:>8} '
                f'{len(self.failures):>8} {np.median(times):>9.2f} '
                f'{np.percentile(times, 99):>8.2f}  {self.extra}')


BATCH = 20   # cases per hypothesis example: its per-example bookkeeping (~30 ms) dominates


def run_cases(outcome: Outcome, cases: int, strategy, check: Callable) -> Outcome:
    """Drive check(case, outcome) with hypothesis-generated cases, timing each."""
    batch = min(BATCH, max(cases, 1))

    @seed(SEED)
    @settings(max_examples=max(1, -(-cases // batch)), deadline=None, database=None,
              suppress_health_check=list(HealthCheck), phases=['generate'])
    @given(st.lists(strategy, min_size=batch, max_size=batch))
    def some(batch_cases) -> None:
        for case in batch_cases[:cases - outcome.cases]:
            started = time.perf_counter()
            outcome.cases += 1
            try:
                check(case, outcome)
            except Exception as error:   # noqa: BLE001  anything unexpected is a finding
                outcome.fail(f'{type(error).__name__}: {error} for {case!r}'[:400])
            outcome.seconds.append(time.perf_counter() - started)
    some()
    return outcome


# Plain surfaces.
def _leaves(document, parts=()):
    if isinstance(document, dict):
        for key, value in document.items():
            yield from _leaves(value, (*parts, key))
    elif isinstance(document, list):
        for index, value in enumerate(document):
            yield from _leaves(value, (*parts, index))
    yield parts


def _mutated(document, path, action, value):
    import copy
    mutated = copy.deepcopy(document)
    if not path:
        return value if action == 'set' else mutated
    parent = mutated
    for part in path[:-1]:
        parent = parent[part]
    if action == 'delete':
        del parent[path[-1]]
    elif action == 'add' and isinstance(parent, dict):
        parent[f'unknown_{len(parent)}'] = value
    else:
        parent[path[-1]] = value
    return mutated


def yaml_surface(name: str, loader: Callable, error_type: type, after: Callable,
                 cases: int) -> Outcome:
    document = yaml.safe_load((CONFIG / name).read_text())
    paths = list(_leaves(document))
    folder = Path(tempfile.mkdtemp(prefix='fuzz_yaml_'))
    strategy = st.tuples(st.sampled_from(paths), st.sampled_from(['set', 'delete', 'add']),
                         yaml_values, st.booleans())

    def check(case, outcome: Outcome) -> None:
        path, action, value, raw_bytes = case
        target = folder / name
        if raw_bytes and isinstance(value, str):
            target.write_bytes(value.encode('utf-8', 'surrogatepass') + b'\x00\xff: [')
        else:
            target.write_text(yaml.safe_dump(_mutated(document, path, action, value)))
        try:
            loaded = loader(target)
        except error_type as error:
            outcome.rejected += 1
            if not str(error).startswith(str(target)) or '\n' in str(error).strip():
                outcome.fail(f'rejection without file or on several lines: {error}')
            return
        outcome.accepted += 1
        after(loaded, outcome)

    outcome = run_cases(Outcome(f'yaml {name}'), cases, strategy, check)
    shutil.rmtree(folder, ignore_errors=True)
    return outcome


def _calibration_in_range(calibration, outcome: Outcome) -> None:
    for joint in calibration.joints.values():
        for angle in (joint.angle_min_rad, joint.angle_max_rad):
            if not 2000 <= joint.to_target(angle) <= 10000:   # 500-2500 us in 0.25 us
                outcome.fail(f'{joint.name}: a calibrated angle maps outside 500-2500 us')


def _geometry_runs(geometry, outcome: Outcome) -> None:
    for servo in np.linspace(geometry.servo_min, geometry.servo_max, 4):
        pair = estimate_pair(geometry, (servo, servo), (3.0, -3.0), (0.1, 0.1))
        if not math.isfinite(pair.net_force):
            outcome.fail(f'loaded geometry gives net force {pair.net_force} at servo {servo}')


def _presets_bounded(presets, outcome: Outcome) -> None:
    for gait in presets.values():
        push, glide, recover = gait.durations
        if not (MIN_SWING_PHASE_S <= push <= MAX_PHASE_S and 0 <= glide <= MAX_PHASE_S):
            outcome.fail(f'preset {gait.preset} has unbounded phases {gait.durations}')


def reply_surface(cases: int) -> Outcome:
    core = DriverCore(CALIBRATION)
    core.connected_at(0.0)
    length = FEEDBACK_REPLY_LENGTH

    def check(reply: bytes, outcome: Outcome) -> None:
        angles = core.feedback_reply(reply, 1.0)
        if angles is None:
            outcome.rejected += 1
            return
        outcome.accepted += 1
        for name, angle in angles.items():
            joint = CALIBRATION.joints[name]
            if math.isfinite(angle) and not (joint.angle_min_rad - 1e-9 <= angle
                                             <= joint.angle_max_rad + 1e-9):
                outcome.fail(f'{name} = {angle} rad passed validation, outside the range')

    replies = st.one_of(st.binary(min_size=length, max_size=length), st.binary(max_size=24))
    outcome = run_cases(Outcome('reply parser'), cases, replies, check)
    counted = core.counters.replies + core.counters.invalid_replies
    if counted != outcome.cases:
        outcome.fail(f'{outcome.cases} replies fed, {counted} counted')
    return outcome


def bag_surface(cases: int) -> Outcome:
    from rclpy.serialization import serialize_message

    from flipper_interfaces_msgs.msg import FlipperEstimate
    folder = Path(tempfile.mkdtemp(prefix='fuzz_bag_'))
    writer = BagWriter(folder / 'bag', 'zstd', chunk_size=2048)
    writer.add_topic('/flipper/estimate', 'flipper_interfaces_msgs/msg/FlipperEstimate')
    originals = {}
    for i in range(300):
        data = serialize_message(FlipperEstimate(total_thrust=0.001 * i))
        writer.write('/flipper/estimate', data, 1_000_000_000 + i * 2_000_000)
        originals[1_000_000_000 + i * 2_000_000] = data
    source = next(writer.close().glob('*.mcap')).read_bytes()
    target = folder / 'mutated.mcap'
    edits = st.lists(st.tuples(st.integers(0, len(source) - 1), st.integers(0, 255)),
                     min_size=1, max_size=8)
    strategy = st.tuples(edits, st.one_of(st.none(), st.integers(0, len(source))))

    def check(case, outcome: Outcome) -> None:
        changes, cut = case
        data = bytearray(source)
        for offset, value in changes:
            data[offset] = value
        target.write_bytes(bytes(data[:cut] if cut is not None else data))
        started = time.monotonic()
        try:
            messages = list(BagReader(target).messages())
        except BagError:
            outcome.rejected += 1
            return
        outcome.accepted += 1
        if time.monotonic() - started > 2.0:
            outcome.fail(f'reading took {time.monotonic() - started:.1f} s')
        guessed = [m.log_time_ns for m in messages if originals.get(m.log_time_ns) != m.data]
        if guessed:
            outcome.fail(f'{len(guessed)} messages read that were never written: {case!r}'[:300])

    outcome = run_cases(Outcome('bag bytes'), cases, strategy, check)
    shutil.rmtree(folder, ignore_errors=True)
    return outcome


def disk_surface(cases: int) -> Outcome:
    """Fill a 2 MiB tmpfs under a bag writer at a random point: what it kept reads back."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    mount = Path(tempfile.mkdtemp(prefix='fuzz_disk_'))
    subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=2m', 'tmpfs', str(mount)], check=True)
    strategy = st.tuples(st.integers(0, 1_900_000), st.sampled_from([0, 100_000, 500_000]),
                         st.sampled_from([1024, 16 * 1024, 64 * 1024]),
                         st.lists(st.integers(1, 30_000), min_size=60, max_size=300))

    def check(case, outcome: Outcome) -> None:
        filler_bytes, min_free, chunk_size, sizes = case
        for entry in mount.iterdir():
            shutil.rmtree(entry) if entry.is_dir() else entry.unlink()
        (mount / 'filler').write_bytes(b'\0' * filler_bytes)
        writer = BagWriter(mount / 'bag', 'none', chunk_size=chunk_size, min_free_bytes=min_free)
        writer.add_topic('/noise', 'std_msgs/msg/String')
        kept = [text for index, text in enumerate('x' * size for size in sizes) if writer.write(
            '/noise', serialize_message(String(data=text)), 10**9 + index)]
        try:
            writer.close()
        except BagError:   # metadata.yaml did not fit: said, and reindex rebuilds it
            pass
        read = [len(m.data) for m in BagReader(mount / 'bag').messages()]
        expected = [len(serialize_message(String(data=text))) for text in kept]
        if writer.stopped:
            outcome.rejected += 1
        else:
            outcome.accepted += 1
        if read != expected[:len(read)]:
            outcome.fail(f'read back {len(read)} messages that differ from those written')
        elif not writer.stopped and len(read) != len(expected):
            outcome.fail(f'{len(expected) - len(read)} messages lost with no stop said')

    try:
        return run_cases(Outcome('full disk'), cases, strategy, check)
    finally:
        subprocess.run(['umount', '-l', str(mount)], check=True)
        mount.rmdir()


def gait_surface(cases: int) -> Outcome:
    limits = GaitLimits(max_swing_velocity=5.5, max_swing_amplitude=1.6)
    strategy = st.tuples(st.integers(0, 3), gait_values, st.floats(0, 5), st.floats(0.001, 0.2))

    def check(case, outcome: Outcome) -> None:
        mode, values, stop_at, dt = case
        try:
            gait, _ = apply_limits(Gait(*values, mode=mode), limits)   # stroke fields in order
        except GaitError as error:
            outcome.rejected += 1
            if not str(error):
                outcome.fail('a rejection without a reason')
            return
        outcome.accepted += 1
        machine, now = GaitMachine(), 0.0
        machine.set_gait(gait, now)
        while now < stop_at + PARK_BOUND_S:
            if now <= stop_at < now + dt:
                machine.request_stop(now)
            output = machine.step(now)
            sides = (output.left, output.right)
            if not all(math.isfinite(v) and 0 <= s.spread <= math.pi for s in sides
                       for v in (s.spread, s.swing, s.swing_velocity)):
                outcome.fail(f'output {output} out of bounds for {gait}')
                return
            now += dt
        if machine.phase != Phase.IDLE and gait.mode != 2:
            outcome.fail(f'not parked {PARK_BOUND_S:g} s after a stop: {gait}')

    return run_cases(Outcome('gait core'), cases, strategy, check)


def plain_surfaces(cases: int) -> dict[str, Callable[[], Outcome]]:
    return {
        'yaml_calibration': lambda: yaml_surface('calibration.yaml', load_calibration,
                                                 CalibrationError, _calibration_in_range, cases),
        'yaml_gaits': lambda: yaml_surface('gaits.yaml', load_presets, GaitError,
                                           _presets_bounded, cases),
        'yaml_geometry': lambda: yaml_surface('flipper_geometry.yaml', load_geometry,
                                              ModelError, _geometry_runs, cases),
        'reply_parser': lambda: reply_surface(cases),
        'bag_bytes': lambda: bag_surface(cases),
        'gait_core': lambda: gait_surface(cases),
        'full_disk': lambda: disk_surface(cases),
    }


# ROS surfaces.
class Rig:
    """bringup on the mock, and this process's view of it (spun on a thread of its own)."""

    def __init__(self, folder: Path) -> None:
        sys.path.insert(0, str(ROOT / 'test'))
        import conftest  # noqa: F401  reserves a free ROS domain id and sets the environment
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.bringup = subprocess.Popen(
            [shutil.which('bringup'), '--link', str(folder / 'maestro'), '--runs-dir',
             str(folder), '--no-record', '--no-foxglove'], stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True)
        rclpy.init()
        self.node = rclpy.create_node('fuzz')
        self.heard: dict[str, float] = {}
        self.mock: dict[str, float] = {}
        self.out_of_range: list[str] = []
        self.diagnostics: dict[str, str] = {}
        self.gait_phase = Phase.IDLE
        self._subscribe()
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _subscribe(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState

        from flipper_interfaces_msgs.msg import FlipperEstimate, GaitState
        for topic, kind in (('flipper/gait_state', GaitState), ('mock/joint_states', JointState),
                            ('flipper/estimate', FlipperEstimate)):
            self.node.create_subscription(kind, topic, self._heard(topic), 10)
        self.node.create_subscription(DiagnosticArray, 'diagnostics', self._on_diagnostics, 10)
        self.node.create_subscription(JointState, 'mock/joint_states', self._on_mock, 10)
        self.node.create_subscription(GaitState, 'flipper/gait_state', self._on_gait, 10)

    def _on_gait(self, message) -> None:
        self.gait_phase = Phase(message.phase)

    def _heard(self, topic: str):
        return lambda _message: self.heard.__setitem__(topic, time.monotonic())

    def _on_diagnostics(self, message) -> None:
        self.heard['diagnostics'] = time.monotonic()
        self.diagnostics = {kv.key: kv.value for kv in message.status[0].values}

    def _on_mock(self, message) -> None:
        self.mock = dict(zip(message.name, message.position))
        for name, angle in self.mock.items():
            joint = CALIBRATION.joints[name]
            if math.isfinite(angle) and not (joint.angle_min_rad - ANGLE_TOLERANCE_RAD <= angle
                                             <= joint.angle_max_rad + ANGLE_TOLERANCE_RAD):
                self.out_of_range.append(f'{name} = {angle:.3f} rad at the mock')

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException
        try:
            while self._running:
                self.executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:   # Ctrl-C of the bench: rclpy shut down
            return

    def wait(self, condition: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    def call(self, client, request, timeout: float = 5.0):
        future = client.call_async(request)
        return future.result() if self.wait(future.done, timeout) else None

    def problems(self) -> list[str]:
        now = time.monotonic()
        found = [f'no {topic} for {now - heard:.1f} s' for topic, heard in self.heard.items()
                 if now - heard > HEARTBEAT_S]
        if self.bringup.poll() is not None:
            found.append(f'bringup exited {self.bringup.returncode}: '
                         f'{self.bringup.stderr.read()[-300:]}')
        found += self.out_of_range[:3]
        self.out_of_range.clear()
        return found

    def ready(self) -> None:
        if not self.wait(lambda: self.diagnostics.get('active') == 'True' and len(
                self.heard) == 4, 60.0):
            raise RuntimeError(f'the node set did not come up: {self.problems()}')

    def park_seconds(self) -> float | None:
        """Stop and reset the e-stop; return how long the mock took to park (None: never)."""
        from std_srvs.srv import Trigger
        started = time.monotonic()
        for service in ('flipper/stop', 'reset_estop'):
            self.call(self.node.create_client(Trigger, service), Trigger.Request())
        parked = self.wait(lambda: all(abs(v) < ANGLE_TOLERANCE_RAD or math.isnan(v)
                                       for v in self.mock.values()), PARK_BOUND_S)
        return time.monotonic() - started if parked else None

    def close(self) -> None:
        import rclpy
        self._running = False
        self._thread.join(2.0)
        self.bringup.send_signal(2)
        self.bringup.wait(10)
        self.node.destroy_node()
        rclpy.try_shutdown()


def _checked(rig: Rig, act: Callable) -> Callable:
    """Wrap a case: act(case, outcome), then the invariants every case must leave true."""
    def check(case, outcome: Outcome) -> None:
        act(case, outcome)
        for problem in rig.problems():
            outcome.fail(f'{problem} after {case!r}'[:400])
    return check


def _paced(seconds: float) -> None:
    time.sleep(seconds)   # a publisher's pace, not a wait for an event


def ros_surfaces(rig: Rig, cases: int) -> dict[str, Callable[[], Outcome]]:
    from geometry_msgs.msg import Twist, Vector3Stamped
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import ListParameters, SetParameters
    from rclpy.action import ActionClient
    from std_msgs.msg import Bool

    from flipper_interfaces_msgs.action import Swim
    from flipper_interfaces_msgs.msg import FlipperCommand, FlipperSide, GaitParams
    from flipper_interfaces_msgs.srv import InjectFault, SetGait
    node = rig.node
    command_pub = node.create_publisher(FlipperCommand, 'flipper/command', 10)
    twist_pub = node.create_publisher(Twist, 'cmd_vel', 10)
    water_pub = node.create_publisher(Vector3Stamped, 'water_current', 10)
    set_gait = node.create_client(SetGait, 'flipper/set_gait')
    inject = node.create_client(InjectFault, 'mock_hardware/inject_fault')
    swim = ActionClient(node, Swim, 'flipper/swim')
    rig.wait(swim.server_is_ready, 30.0)   # a goal sent before the match can be lost in DDS
    uint32 = st.integers(0, 2**32 - 1)
    sides = st.builds(FlipperSide, spread_angle=floats, swing_angle=floats,
                      swing_velocity=floats)
    gait_params = st.builds(
        lambda mode, preset, values: GaitParams(mode=mode, preset=preset, **dict(zip(
            ('left_spread', 'right_spread', 'closed_spread', 'swing_amplitude',
             'push_velocity', 'recover_velocity', 'glide_duration'), values))),
        st.one_of(st.integers(0, 2), st.integers(0, 255)),
        st.one_of(st.just(''), st.sampled_from(['forward_85', 'turn_left_155']),
                  st.text(max_size=10)),
        gait_values)

    def command(case, outcome: Outcome) -> None:
        message, age = case
        if age is not None:
            message.header.stamp = node.get_clock().now().to_msg()
            seconds = message.header.stamp.sec - age
            message.header.stamp.sec = int(min(max(seconds, 0), 2**31 - 1))
        command_pub.publish(message)
        outcome.accepted += 1
        _paced(0.005)

    def twist(case, outcome: Outcome) -> None:
        message = Twist()
        message.linear.x, message.angular.z = case
        twist_pub.publish(message)
        outcome.accepted += 1
        _paced(0.005)

    def water(case, outcome: Outcome) -> None:
        message = Vector3Stamped()
        message.vector.x, message.vector.y, message.vector.z = case
        water_pub.publish(message)
        outcome.accepted += 1
        _paced(0.005)

    def gait(params, outcome: Outcome) -> None:
        response = rig.call(set_gait, SetGait.Request(params=params))
        if response is None:
            outcome.fail(f'SetGait gave no answer in 5 s for {params}')
        elif not response.success:
            outcome.rejected += 1
            if not response.message:
                outcome.fail(f'SetGait rejected without a reason: {params}')
        else:
            outcome.accepted += 1
            _bounded_gait(response.applied, outcome)

    def goal(case, outcome: Outcome) -> None:
        params, strokes, cancel_after = case
        future = swim.send_goal_async(Swim.Goal(params=params, strokes=strokes))
        if not rig.wait(future.done, 5.0):
            outcome.fail(f'Swim goal not answered in 5 s: {params}')
            return
        handle = future.result()
        if not handle.accepted:
            outcome.rejected += 1
            return
        outcome.accepted += 1
        _paced(cancel_after)
        result = handle.get_result_async()
        handle.cancel_goal_async()
        if not rig.wait(result.done, PARK_BOUND_S):
            outcome.fail(f'an accepted goal did not end {PARK_BOUND_S:g} s after cancel')

    def fault(case, outcome: Outcome) -> None:
        name, duration, channel = case
        response = rig.call(inject, InjectFault.Request(fault=name, duration=duration,
                                                        channel=channel))
        if response is None:
            outcome.fail(f'InjectFault gave no answer for {case!r}')
        elif not response.success:
            outcome.rejected += 1
        else:
            outcome.accepted += 1
            if not (math.isfinite(duration) and 0 <= duration <= 3600):
                outcome.fail(f'InjectFault accepted duration {duration}')
            rig.call(inject, InjectFault.Request(fault='clear'))

    def lock(case, outcome: Outcome) -> None:
        value, pause_ms = case
        lock_pub.publish(Bool(data=value))
        outcome.accepted += 1
        _paced(pause_ms / 1000)

    declared = {}
    nodes = ('servo_driver', 'gait_phase', 'estimator', 'mock_hardware')
    for name in nodes:
        listed = rig.call(node.create_client(ListParameters, f'{name}/list_parameters'),
                          ListParameters.Request())
        declared[name] = sorted(set(listed.result.names) - UNFUZZED_PARAMETERS) if listed else []
    setters = {name: node.create_client(SetParameters, f'{name}/set_parameters')
               for name in nodes}
    values = st.one_of(
        st.builds(lambda v: ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                           double_value=v), floats),
        st.builds(lambda v: ParameterValue(type=ParameterType.PARAMETER_INTEGER,
                                           integer_value=v), st.integers(-2**63, 2**63 - 1)),
        st.builds(lambda v: ParameterValue(type=ParameterType.PARAMETER_STRING,
                                           string_value=v), st.text(max_size=20)),
        st.builds(lambda v: ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v),
                  st.booleans()))

    def parameter(case, outcome: Outcome) -> None:
        target, index, value, unknown = case
        names = declared[target] or ['x']
        name = f'fuzz_{index}' if unknown else names[index % len(names)]
        response = rig.call(setters[target], SetParameters.Request(
            parameters=[Parameter(name=name, value=value)]))
        if response is None:
            outcome.fail(f'{target} set_parameters gave no answer for {name}')
        elif response.results[0].successful:
            outcome.accepted += 1
        else:
            outcome.rejected += 1
            if not response.results[0].reason:
                outcome.fail(f'{target}.{name} rejected without a reason')

    lock_pub = None

    def lock_surface() -> Outcome:
        nonlocal lock_pub
        lock_pub = node.create_publisher(Bool, 'estop_lock', 10)
        outcome = run_cases(Outcome('estop_lock'), cases, st.tuples(st.booleans(),
                                                                    st.integers(1, 20)),
                            _checked(rig, lock))
        node.destroy_publisher(lock_pub)
        return outcome

    def dying_client(case, outcome: Outcome) -> None:
        preset, strokes, sig, after_s = case
        client = subprocess.Popen([shutil.which('flipperctl'), 'swim', str(strokes),
                                   '--preset', preset], stdout=subprocess.DEVNULL,
                                  stderr=subprocess.PIPE, text=True)
        try:
            rig.wait(lambda: rig.gait_phase in SWIMMING or client.poll() is not None, 30.0)
            if rig.gait_phase not in SWIMMING:
                outcome.fail(f'flipperctl swim {strokes} --preset {preset} never swam')
                return
            outcome.accepted += 1
            _paced(after_s)
            client.send_signal(sig)   # SIGKILL: no cancel, the client is just gone
            client.wait(10.0)
        finally:
            if client.poll() is None:
                client.kill()
            client.communicate()
        bound = CLIENT_GONE_BOUND_S + PARK_BOUND_S
        if not rig.wait(lambda: rig.gait_phase == Phase.IDLE, bound):
            outcome.fail(f'still swimming {bound:g} s after {sig.name} to its client')

    def dying_client_surface() -> Outcome:
        nonlocal swim
        swim.destroy()   # this process's own action client would keep any goal's client seen
        try:
            return run_cases(Outcome('Swim client dies'), dying_cases(cases),
                             st.tuples(st.sampled_from(['forward_85', 'turn_left_155']),
                                       st.sampled_from([0, 0, 50]),
                                       st.sampled_from([signal.SIGKILL, signal.SIGKILL,
                                                        signal.SIGHUP, signal.SIGTERM]),
                                       st.floats(0.0, DYING_AFTER_MAX_S)),
                             _checked(rig, dying_client))
        finally:
            swim = ActionClient(node, Swim, 'flipper/swim')
            rig.wait(swim.server_is_ready, 30.0)

    ages = st.one_of(st.none(), st.integers(-10**6, 10**6))
    return {
        'command': lambda: run_cases(Outcome('flipper/command'), cases, st.tuples(st.builds(
            FlipperCommand, phase=st.integers(0, 255), stroke=uint32, left=sides, right=sides),
            ages), _checked(rig, command)),
        'cmd_vel': lambda: run_cases(Outcome('cmd_vel'), cases, st.tuples(floats, floats),
                                     _checked(rig, twist)),
        'water_current': lambda: run_cases(Outcome('water_current'), cases,
                                           st.tuples(floats, floats, floats),
                                           _checked(rig, water)),
        'swim_client_dies': dying_client_surface,   # before estop_lock, which latches
        'estop_lock': lock_surface,
        'set_gait': lambda: run_cases(Outcome('SetGait'), cases, gait_params,
                                      _checked(rig, gait)),
        'swim': lambda: run_cases(Outcome('Swim goals'), cases, st.tuples(
            gait_params, uint32, st.floats(0, 0.3)), _checked(rig, goal)),
        'inject_fault': lambda: run_cases(Outcome('InjectFault'), cases, st.tuples(
            st.one_of(st.sampled_from(['drop_link', 'garbage', 'slow', 'silent',
                                       'stuck_channel', 'clear']), st.text(max_size=10)),
            floats, st.integers(-2**31, 2**31 - 1)), _checked(rig, fault)),
        'parameters': lambda: run_cases(Outcome('parameters'), cases, st.tuples(
            st.sampled_from(nodes), st.integers(0, 1000), values, st.booleans()),
            _checked(rig, parameter)),
    }


def dying_cases(cases: int) -> int:
    """Cases of the dying-client surface: a flipperctl process and a DDS lease (5 s) each."""
    return max(1, min(cases // 2, DYING_CLIENT_CASES))


def _bounded_gait(applied, outcome: Outcome) -> None:
    values = (applied.left_spread, applied.right_spread, applied.closed_spread,
              applied.swing_amplitude, applied.push_velocity, applied.recover_velocity,
              applied.glide_duration)
    if not all(math.isfinite(v) for v in values):
        outcome.fail(f'SetGait applied non-finite values {values}')
    elif applied.mode == 1 and not (
            MIN_SWING_PHASE_S <= applied.swing_amplitude / applied.push_velocity <= MAX_PHASE_S):
        outcome.fail(f'SetGait applied an unbounded push phase {values}')


def run(surfaces: list[str], cases: int, ros_cases: int) -> list[Outcome]:
    outcomes = []
    plain = plain_surfaces(cases)
    for name in [s for s in surfaces if s in plain]:
        outcomes.append(plain[name]())
        outcomes[-1].surface = name
        print(outcomes[-1].row(), flush=True)
    ros_names = [s for s in surfaces if s not in plain]
    if ros_names:
        folder = Path(tempfile.mkdtemp(prefix='fuzz_ros_'))
        rig = Rig(folder)
        try:
            rig.ready()
            surfaces_by_name = ros_surfaces(rig, ros_cases)
            for name in ros_names:
                outcome = surfaces_by_name[name]()
                outcome.surface = name
                parked = rig.park_seconds()
                outcome.extra = (f'parked in {parked:.2f} s' if parked is not None
                                 else 'NOT PARKED')
                if parked is None:
                    outcome.fail(f'the mock did not park within {PARK_BOUND_S:g} s of a stop')
                outcomes.append(outcome)
                print(outcome.row(), flush=True)
        finally:
            rig.close()
            shutil.rmtree(folder, ignore_errors=True)
    return outcomes


ALL_SURFACES = ['yaml_calibration', 'yaml_gaits', 'yaml_geometry', 'reply_parser', 'bag_bytes',
                'gait_core', 'full_disk', 'command', 'cmd_vel', 'water_current',
                'swim_client_dies', 'estop_lock', 'set_gait', 'swim', 'inject_fault',
                'parameters']


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--cases', type=int, default=10000, help='cases per surface')
    parser.add_argument('--ros-cases', type=int, help='cases per ROS surface (default: --cases)')
    parser.add_argument('--surfaces', nargs='+', default=ALL_SURFACES, choices=ALL_SURFACES)
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args()
    global SEED
    SEED = args.seed
    print(f'cases per surface {args.cases}')
    print(f'{"surface":<18} {"cases":>6} {"accepted":>8} {"rejected":>8} {"failures":>8} '
          f'{"p50 (ms)":>9} {"p99 (ms)":>8}')
    outcomes = run(args.surfaces, args.cases, args.ros_cases or args.cases)
    failures = [f'{o.surface}: {f}' for o in outcomes for f in o.failures]
    print('\n'.join(failures) if failures else 'no failures')
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main())

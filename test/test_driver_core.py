"""The driver core's safety rules and conversions, without processes or sleeping."""

from dataclasses import replace
import math

from driver_helpers import CALIBRATION, CONFIG, safe_targets
from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import initialize, invariant, precondition, rule, RuleBasedStateMachine
import pytest

from flipper_control.hardware.driver_core import (
    CommandOutcome,
    DriverCore,
    DriverState,
    Health,
    PULSES_OFF,
)
from flipper_control.hardware.driver_io import MAX_WAIT_S
from flipper_control.hardware.mock_device import MockMaestro
from flipper_control.hardware.protocol import Command, FrameParser

pytestmark = pytest.mark.unit

TOLERANCE_S = 1e-6   # the rules act at their own deadline (next_rule_at)


def active_core(now: float = 0.0) -> DriverCore:
    core = DriverCore(CALIBRATION, CONFIG)
    core.connected_at(now)
    core.activate()
    core.output(now)
    return core


def targets_of(data: bytes) -> tuple[int, ...] | None:
    """Decode the last target frame of what the driver wrote (with the device parser)."""
    frames = [f for f in FrameParser().feed(data) if f.command == Command.SET_MULTIPLE_TARGETS]
    return frames[-1].values if frames else None



def test_a_command_becomes_one_frame_with_the_servo_angle_of_the_spread():
    core = active_core()
    outcome, clamped = core.command((math.pi / 2, 0.2, math.pi, -0.2), 0.1)
    assert outcome == CommandOutcome.ACCEPTED and clamped == []
    sent = targets_of(core.output(0.1))
    left, right = CALIBRATION.joints['left_spread_servo'], CALIBRATION.joints['right_spread_servo']
    assert sent[0] == left.to_target(math.pi / 4)      # spread pi/2 = servo pi/4
    assert sent[2] == right.to_target(math.pi / 2)
    assert core.output(0.11) == b'', 'an unchanged target must not be written again'


def test_out_of_range_is_clamped_and_counted_nan_rejected_and_last_target_kept():
    core = active_core()
    _, clamped = core.command((1.0, 5.0, 1.0, 0.0), 0.0)
    assert clamped == ['left_swing'] and core.counters.clamps == 1
    first = targets_of(core.output(0.0))
    assert core.command((math.nan, 0, 0, 0), 0.01)[0] == CommandOutcome.REJECTED
    assert core.command((math.inf, 0, 0, 0), 0.02)[0] == CommandOutcome.REJECTED
    assert core.counters.rejected_commands == 2 and core.output(0.02) == b''
    assert core.desired_targets == first


def test_watchdog_puts_out_the_safe_pose_after_the_timeout_and_counts_once():
    core = active_core()
    core.command((2.0, 0.4, 2.0, 0.4), 0.0)
    core.output(0.0)
    assert core.step(0.24) == [] and core.state == DriverState.ACTIVE
    events = core.step(0.26)
    assert events and core.state == DriverState.SAFE_POSE
    assert targets_of(core.output(0.26)) == safe_targets()
    core.step(1.0)
    assert core.counters.watchdog_trips == 1


def test_watchdog_waits_for_the_first_command():
    core = active_core()
    assert core.step(100.0) == [] and core.desired_targets is None


def test_estop_stops_pulses_and_latches_until_reset():
    core = active_core()
    core.command((2.0, 0.0, 2.0, 0.0), 0.0)
    core.output(0.0)
    assert core.estop('test')
    assert targets_of(core.output(0.01)) == PULSES_OFF
    assert core.command((1.0, 0.0, 1.0, 0.0), 0.02)[0] == CommandOutcome.IGNORED
    assert core.output(0.02) == b'' and core.health(0.02)[0] == Health.ERROR
    assert core.reset_estop(0.03)[0]
    assert core.output(0.03) == b'', 'a reset alone must not start pulses'
    core.command((1.0, 0.0, 1.0, 0.0), 0.04)
    left = CALIBRATION.joints['left_spread_servo']
    assert targets_of(core.output(0.04))[0] == left.to_target(0.5)
    assert core.counters.estops == 1


def test_estop_lock_true_or_silent_engages_and_blocks_reset():
    core = active_core()
    core.lock(False, 0.0)
    assert core.step(0.4) == []
    assert core.step(0.51) and core.estopped, 'silence beyond the timeout must engage'
    assert not core.reset_estop(0.6)[0]
    core.lock(False, 0.7)
    assert core.reset_estop(0.7)[0]
    assert core.lock(True, 0.8) and core.estopped
    core.lock(True, 0.81)
    assert not core.reset_estop(0.82)[0], 'a true lock must block the reset'


def test_stale_and_future_stamps_are_rejected_and_kept_out_of_the_latency():
    core = active_core()
    assert core.command((1, 0, 1, 0), 0.0, stamp_age_s=1.8e9)[0] == CommandOutcome.STALE
    assert core.command((1, 0, 1, 0), 0.0, stamp_age_s=-5.0)[0] == CommandOutcome.STALE
    assert core.counters.stale_commands == 2 and not core.latencies_ms
    core.command((1, 0, 1, 0), 0.0, stamp_age_s=0.001)
    core.output(0.002)
    assert core.latencies_ms[-1] == pytest.approx(3.0)


def test_reconnect_resends_setup_then_the_target_the_rules_allow():
    core = active_core()
    core.command((2.0, 0.0, 2.0, 0.0), 0.0)
    core.output(0.0)
    core.link_lost()
    assert core.output(0.1) == b'' and core.state == DriverState.DISCONNECTED
    core.step(0.3)                      # the watchdog runs while disconnected
    core.connected_at(0.4)
    data = core.output(0.4)
    parsed = FrameParser().feed(data)
    assert parsed[0].command == Command.SET_SPEED
    assert targets_of(data) == safe_targets(), 'no stale target after a reconnect'
    assert core.counters.disconnects == 1


def test_the_next_rule_time_follows_the_watchdog_the_lock_and_the_park():
    core = active_core()
    assert core.next_rule_at() == math.inf, 'nothing to time before the first command'
    core.command((2.0, 0.0, 2.0, 0.0), 1.0)
    assert core.next_rule_at() == pytest.approx(1.0 + CONFIG.command_timeout_s)
    core.lock(False, 1.1)   # the lock's silence is due first (0.5 s) only if no command comes
    core.command((2.0, 0.0, 2.0, 0.0), 1.5)
    assert core.next_rule_at() == pytest.approx(1.1 + CONFIG.estop_lock_timeout_s)
    core.lock(True, 1.6)   # e-stopped: pulses are off and no rule is left to time
    assert core.next_rule_at() == math.inf
    parking = active_core()
    parking.command((2.0, 0.0, 2.0, 0.0), 1.0)
    parking.park(1.1)
    assert parking.next_rule_at() == pytest.approx(1.1 + CONFIG.park_s)
    parking.step(1.1 + CONFIG.park_s)
    assert parking.next_rule_at() == math.inf


def test_park_holds_the_safe_pose_then_stops_pulses():
    core = active_core()
    core.command((2.0, 0.0, 2.0, 0.0), 0.0)
    core.output(0.0)
    core.park(1.0)
    assert targets_of(core.output(1.0)) == safe_targets() and not core.parked
    core.step(1.49)
    assert core.output(1.49) == b''
    core.step(1.5)
    assert targets_of(core.output(1.5)) == PULSES_OFF and core.parked


def test_feedback_replies_are_validated_and_decoded():
    core = active_core()
    query, length = core.feedback_query()
    device = MockMaestro()
    core.command((1.0, 0.3, 1.0, 0.3), 0.0)
    device.feed(core.output(0.0), 0.0)
    reply = b''.join(r for _, r in device.feed(query, 0.01))
    assert len(reply) == length
    angles = core.feedback_reply(reply, 0.01)
    assert angles['left_spread_servo'] == pytest.approx(0.5, abs=1e-3)
    assert angles['right_swing'] == pytest.approx(0.3, abs=1e-3)
    assert core.health(0.01)[0] == Health.OK
    garbage = (9000).to_bytes(2, 'little') * 4 + b'\x00\x00'
    assert core.feedback_reply(garbage, 0.02) is None
    assert core.feedback_reply(b'\x00' * 8 + b'\xff\xff', 0.03) is None, 'unknown error bits'
    assert core.counters.invalid_replies == 2 and core.health(0.03)[0] == Health.WARN
    off = core.feedback_reply(b'\x00' * length, 0.04)
    assert all(math.isnan(a) for a in off.values()), 'position 0 = no pulses'


def test_a_silent_device_is_an_error():
    core = active_core()
    assert core.health(0.4)[0] == Health.OK
    level, message = core.health(0.6)
    assert level == Health.ERROR and 'not answering' in message


class DriverMachine(RuleBasedStateMachine):
    """Random commands, silences, e-stops, locks, link drops and resets against the rules.

    The model here is a plain list of what reached the device: each output() is parsed by
    the device's own frame parser, so the invariants are about the bytes on the wire.
    """

    @initialize(require_lock=st.booleans())
    def start(self, require_lock: bool) -> None:
        self.now = 0.0
        self.core = DriverCore(CALIBRATION, replace(CONFIG, require_estop_lock=require_lock))
        self.core.connected_at(self.now)
        assert (self.core.activate() != '') == require_lock
        self.require_lock = require_lock
        self.device_target: tuple[int, ...] | None = None
        self.estop_since_reset = False
        self.lock_live = False
        self.last_accepted: float | None = None

    def _run(self, seconds: float) -> None:
        """Advance time as DriverIO waits (to the next rule's time), writing what is due."""
        end = self.now + seconds
        while self.now < end - 1e-12:
            due = max(self.core.next_rule_at() + 1e-9, self.now + 1e-9)
            self.now = min(due, self.now + MAX_WAIT_S, end)
            self.core.step(self.now)
            self._deliver()
            self._check_timeout_rule()

    def _deliver(self) -> None:
        sent = targets_of(self.core.output(self.now))
        if sent is not None:
            assert self.core.connected
            self.device_target = sent

    def _check_timeout_rule(self) -> None:
        core = self.core
        if (core.connected and core.active and not core.estopped
                and self.last_accepted is not None
                and self.now - self.last_accepted > CONFIG.command_timeout_s + TOLERANCE_S):
            assert self.device_target == safe_targets(), 'no safe pose after the timeout'

    @rule(values=st.tuples(*[st.floats(-4.0, 4.0) | st.just(math.nan)] * 4))
    def command(self, values) -> None:
        outcome, _ = self.core.command(values, self.now)
        if outcome == CommandOutcome.ACCEPTED:
            self.last_accepted = self.now
        self._deliver()

    @rule(seconds=st.floats(0.0, 1.0))
    def silence(self, seconds: float) -> None:
        self._run(seconds)

    @rule()
    def estop(self) -> None:
        self.core.estop('test')
        self.estop_since_reset = True
        self._deliver()

    @rule(value=st.booleans())
    def lock(self, value: bool) -> None:
        self.core.lock(value, self.now)
        self.lock_live = True
        if value:
            self.estop_since_reset = True
        self._deliver()

    @precondition(lambda self: not self.core.active)
    @rule()
    def activate(self) -> None:
        refused = self.core.activate() != ''
        assert refused == (self.require_lock and not self.lock_live)

    @rule()
    def reset(self) -> None:
        allowed = not (self.lock_live and (self.core._lock_true or self.now - self.core._lock_seen
                                           > CONFIG.estop_lock_timeout_s))
        ok, _ = self.core.reset_estop(self.now)
        assert ok == allowed
        if ok:
            self.estop_since_reset = False
            self.last_accepted = None

    @precondition(lambda self: self.core.connected)
    @rule()
    def drop_link(self) -> None:
        self.core.link_lost()
        self.device_target = None   # what the device holds is unknown to us now

    @precondition(lambda self: not self.core.connected)
    @rule()
    def reconnect(self) -> None:
        self.core.connected_at(self.now)
        self._deliver()

    @invariant()
    def no_pulse_before_a_required_lock_is_heard(self) -> None:
        if self.require_lock and not self.lock_live:
            assert not self.core.active and self.device_target in (None, PULSES_OFF)

    @invariant()
    def no_pulse_after_an_estop_until_reset(self) -> None:
        if self.core.connected and (self.estop_since_reset or self.core.estopped):
            assert self.device_target in (None, PULSES_OFF)

    @invariant()
    def never_a_stale_target_after_reconnect(self) -> None:
        core = self.core
        if core.connected and core.tripped and not core.estopped and self.device_target:
            assert self.device_target == safe_targets()


DriverMachine.TestCase.settings = settings(max_examples=100, stateful_step_count=40,
                                           deadline=None)
test_driver_rules_hold_under_random_sequences = DriverMachine.TestCase

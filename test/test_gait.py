"""The gait core: state machine on a fake clock, presets, limits and steering."""

import math
from pathlib import Path

from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import initialize, invariant, rule, RuleBasedStateMachine
import numpy as np
import pytest

from flipper_control.gait.errors import GaitError
from flipper_control.gait.machine import (
    GaitMachine,
    MAX_STOP_DELAY_S,
)
from flipper_control.gait.params import (
    apply_limits,
    Gait,
    GaitLimits,
    load_presets,
    MODE_HOLD,
    MODE_STOP,
    MODE_SWIM,
    parse_angle,
    resolve,
)
from flipper_control.gait.steering import adapt_to_current, FLOW_SPREAD, TwistMap
from flipper_control.model.geometry import load_geometry
from flipper_control.phases import Phase, SWIMMING

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[1]
LIMITS = GaitLimits(max_swing_velocity=5.5, max_swing_amplitude=1.6)
SWIM = Gait(mode=MODE_SWIM, left_spread=1.5, right_spread=2.5, closed_spread=0.1,
            swing_amplitude=0.8, push_velocity=4.0, recover_velocity=2.0, glide_duration=0.3)


def run(machine: GaitMachine, until: float, dt: float = 0.001, start: float = 0.0):
    """Step the machine on a fake clock; return (time, output) samples."""
    samples, now = [], start
    while now <= until:
        samples.append((now, machine.step(now)))
        now += dt
    return samples


def test_three_strokes_follow_push_glide_recover_with_the_planned_durations():
    machine = GaitMachine()
    machine.set_gait(SWIM, 0.0, strokes=3)
    samples = run(machine, 3.0)
    changes = [(t, o.phase, o.stroke) for t, o in samples if o.phase_changed]
    assert [p for _, p, _ in changes] == [Phase.PUSH, Phase.GLIDE, Phase.RECOVER] * 3 + [
        Phase.IDLE]
    push, glide, recover = 0.8 / 4.0, 0.3, 0.8 / 2.0
    expected = [0.0, push, push + glide]
    period = push + glide + recover
    starts = [t for t, _, _ in changes]
    for stroke in range(3):
        for k in range(3):
            assert starts[3 * stroke + k] == pytest.approx(stroke * period + expected[k],
                                                           abs=0.002)
    assert [s for _, _, s in changes[:9:3]] == [1, 2, 3]
    assert machine.strokes_done == 3


def test_spread_opens_in_push_and_closes_in_glide_and_recover():
    machine = GaitMachine()
    machine.set_gait(SWIM, 0.0)
    for _, output in run(machine, 2.0):
        if output.phase == Phase.PUSH:
            assert (output.left.spread, output.right.spread) == (1.5, 2.5)
            assert output.left.swing_velocity == 4.0
        elif output.phase in (Phase.GLIDE, Phase.RECOVER):
            assert output.left.spread == output.right.spread == 0.1
        assert -0.4 - 1e-9 <= output.left.swing <= 0.4 + 1e-9


def test_stop_in_push_finishes_the_push_then_parks():
    machine = GaitMachine()
    machine.set_gait(SWIM, 0.0)
    machine.step(0.05)
    machine.request_stop(0.05)
    assert machine.step(0.1).phase == Phase.PUSH
    parked = machine.step(0.25)
    assert parked.phase == Phase.IDLE
    assert (parked.left.spread, parked.left.swing) == (0.0, 0.0)


def test_an_estop_idles_at_once_and_nothing_restarts_until_a_reset_and_a_new_gait():
    machine = GaitMachine()
    machine.set_gait(SWIM, 0.0, strokes=5)
    machine.step(0.05)
    machine.set_gait(SWIM.with_values(push_velocity=3.0), 0.06)   # pending at the next stroke
    machine.estop()   # in the middle of the push
    assert machine.step(0.07).phase == Phase.IDLE
    with pytest.raises(GaitError, match='e-stop engaged: reset_estop'):
        machine.set_gait(SWIM, 1.0)
    machine.reset_estop()
    assert {machine.step(t).phase for t in np.arange(0.1, 5.0, 0.01)} == {Phase.IDLE}
    assert machine.strokes_target == 0
    machine.set_gait(SWIM, 5.0)
    assert machine.step(5.01).phase == Phase.PUSH and machine.gait == SWIM


def _tick(machine: GaitMachine, start: float, end: float, period: float = 0.01):
    """Step the machine as the node's timer does, from start to end (s); the last output."""
    output = None
    for now in np.arange(start, end + 1e-9, period):
        output = machine.step(float(now))
    return output


def test_steering_a_bounded_swim_keeps_its_stroke_count():
    machine = GaitMachine()
    machine.set_gait(SWIM, 0.0, strokes=2)
    _tick(machine, 0.0, 0.3)
    machine.set_gait(SWIM.with_values(push_velocity=3.0), 0.3)   # set_gait or cmd_vel: steers
    assert _tick(machine, 0.3, 30.0).phase == Phase.IDLE
    assert machine.strokes_done == 2 and machine.gait.push_velocity == 3.0


def test_stop_in_recover_parks_at_once():
    machine = GaitMachine()
    machine.set_gait(SWIM, 0.0)
    assert _tick(machine, 0.0, 0.6).phase == Phase.RECOVER
    machine.set_gait(SWIM.with_values(mode=MODE_STOP), 0.6)
    assert machine.step(0.61).phase == Phase.IDLE


def test_new_gait_while_swimming_takes_effect_at_the_next_stroke():
    machine = GaitMachine()
    machine.set_gait(SWIM, 0.0)
    machine.step(0.1)
    machine.set_gait(SWIM.with_values(left_spread=0.5), 0.1)
    assert machine.step(0.15).left.spread == 1.5
    assert _tick(machine, 0.16, 0.91).left.spread == 0.5   # stroke 2 push (period 0.9 s)


def test_hold_holds_and_stop_parks():
    machine = GaitMachine()
    machine.set_gait(SWIM.with_values(mode=MODE_HOLD, swing_amplitude=0.3), 0.0)
    output = machine.step(5.0)
    assert output.phase == Phase.HOLD and output.right.spread == 2.5 and output.left.swing == 0.3
    machine.request_stop(5.0)
    assert machine.step(5.1).phase == Phase.IDLE


def test_presets_load_with_units():
    presets = load_presets(ROOT / 'config' / 'gaits.yaml')
    forward = presets['forward_155']
    assert forward.left_spread == pytest.approx(math.radians(155))
    assert forward.push_velocity == 20.0 and forward.mode == MODE_SWIM
    turn = presets['turn_left_85']
    assert turn.right_spread > turn.left_spread
    assert {'forward_35', 'forward_85', 'turn_left_65', 'flow_45', 'flow_145',
            'kept_open_145'} <= set(presets)


@pytest.mark.parametrize(('value', 'expected'), [
    (1.25, 1.25), ('90 deg', math.pi / 2), ('0.5 rad', 0.5)])
def test_parse_angle(value, expected):
    assert parse_angle(value, 'x') == pytest.approx(expected)


@pytest.mark.parametrize('value', ['90 degrees', 'wide', True, '1.0 grad'])
def test_parse_angle_rejects(value):
    with pytest.raises(GaitError, match='x: expected'):
        parse_angle(value, 'x')


def test_bad_preset_file_names_file_preset_and_field(tmp_path):
    path = tmp_path / 'gaits.yaml'
    path.write_text('presets:\n  wide: {left_spread: 200 deg, right_spread: 1.0, '
                    'closed_spread: 0, swing_amplitude: 0.8, push_velocity: 5, '
                    'recover_velocity: 2, glide_duration: 0.3}\n')
    with pytest.raises(GaitError, match=r'presets.wide: left_spread=3.491 rad is outside'):
        load_presets(path)


def test_a_yaml_alias_bomb_is_refused_at_once_and_anchors_still_work(tmp_path):
    import time

    levels = ['a0: &a0 [x, x, x, x, x, x, x, x, x]'] + [
        f'a{i}: &a{i} [' + ', '.join([f'*a{i - 1}'] * 9) + ']' for i in range(1, 10)]
    bomb = tmp_path / 'bomb.yaml'
    bomb.write_text('\n'.join(levels) + '\npresets: {}\n')
    started = time.monotonic()
    with pytest.raises(GaitError, match=f'^{bomb}: not valid YAML: its aliases expand to over '
                                        '100,000 values'):
        load_presets(bomb)
    assert time.monotonic() - started < 2.0
    anchored = tmp_path / 'anchored.yaml'
    anchored.write_text('presets:\n  a: &base {left_spread: 1.0, right_spread: 1.0, '
                        'closed_spread: 0, swing_amplitude: 0.8, push_velocity: 5, '
                        'recover_velocity: 2, glide_duration: 0.3}\n  b: {<<: *base, '
                        'left_spread: 0.5}\n')
    assert load_presets(anchored)['b'].left_spread == 0.5


@pytest.mark.parametrize(('value', 'message'), [
    ('null', 'presets.fast.push_velocity: None is not of type'),
    ('fast', "presets.fast.push_velocity: 'fast' is not of type"),
    ('.nan', 'presets.fast.push_velocity: must be a finite number'),
    ('0', 'presets.fast.push_velocity: 0 is less than or equal to the minimum of 0'),
])
def test_a_preset_field_of_the_wrong_type_is_one_clear_line(tmp_path, value, message):
    path = tmp_path / 'gaits.yaml'
    path.write_text(f'presets:\n  fast: {{left_spread: 1.0, right_spread: 1.0, closed_spread: 0, '
                    f'swing_amplitude: 0.8, push_velocity: {value}, recover_velocity: 2, '
                    'glide_duration: 0.3}\n')
    with pytest.raises(GaitError, match=f'^{path}: {message}'):
        load_presets(path)


@pytest.mark.parametrize(('change', 'message'), [
    ({'left_spread': 3.5}, 'left_spread=3.5 rad is outside'),
    ({'closed_spread': -0.1}, 'closed_spread'),
    ({'push_velocity': float('nan')}, 'push_velocity must be finite'),
    ({'recover_velocity': 0.0}, 'recover_velocity must be > 0'),
    ({'glide_duration': -1.0}, 'glide_duration'),
    ({'mode': 7}, 'mode 7'),
    ({'swing_amplitude': 1e-12, 'glide_duration': 0.0}, 'push phase would last 2.5e-13 s'),
    ({'push_velocity': 1e-9}, 'push phase would last 8e.08 s'),
    ({'glide_duration': 1e9}, 'glide_duration must be within'),
])
def test_bad_gaits_are_rejected_with_a_reason(change, message):
    with pytest.raises(GaitError, match=message):
        apply_limits(SWIM.with_values(**change), LIMITS)


def test_a_crawling_servo_limit_is_rejected_not_obeyed_for_hours():
    with pytest.raises(GaitError, match='after the servo limits: the push phase would last'):
        apply_limits(SWIM, GaitLimits(max_swing_velocity=1e-12, max_swing_amplitude=1.6))


def test_hold_ignores_unused_rates_even_zero():
    machine = GaitMachine()
    hold = SWIM.with_values(mode=MODE_HOLD, push_velocity=0.0, swing_amplitude=0.2)
    machine.set_gait(apply_limits(hold, LIMITS)[0], 0.0)
    output = machine.step(1.0)
    assert output.phase == Phase.HOLD and output.phase_duration == 0.0


def test_stop_during_a_long_push_parks_within_the_bounded_delay():
    machine = GaitMachine()
    machine.set_gait(SWIM.with_values(push_velocity=0.04), 0.0)   # a 20 s push
    machine.step(1.0)
    machine.request_stop(1.0)
    assert machine.step(1.0 + MAX_STOP_DELAY_S - 0.01).phase == Phase.PUSH
    assert machine.step(1.0 + MAX_STOP_DELAY_S).phase == Phase.IDLE


def test_a_clock_jump_of_days_resynchronises_instead_of_replaying_strokes():
    machine = GaitMachine()
    machine.set_gait(SWIM, 0.0)
    output = machine.step(86400.0 * 30)
    assert output.phase in SWIMMING and output.phase_elapsed == 0.0   # one phase, late
    later = _tick(machine, 86400.0 * 30, 86400.0 * 30 + 1.0)
    assert later.stroke == output.stroke + 1      # on time again from the jump


def test_velocities_beyond_the_servo_are_clipped_and_the_limit_named():
    applied, notes = apply_limits(SWIM.with_values(push_velocity=20.0), LIMITS)
    assert applied.push_velocity == 5.5
    assert 'max_velocity_rad_s = 5.5' in notes[0]


def test_unknown_preset_lists_the_known_ones():
    with pytest.raises(GaitError, match='unknown preset .nope.; known: a'):
        resolve(Gait(preset='nope'), {'a': SWIM})


def test_water_faster_than_the_swing_raises_push_and_widens_spread():
    geometry = load_geometry()
    gait = SWIM.with_values(push_velocity=4.0)
    um = 4.0 * geometry.swing_radius
    same, note = adapt_to_current(gait, 0.9 * um, geometry, LIMITS)
    assert same == gait and note == ''
    faster, note = adapt_to_current(gait, 1.1 * um, geometry, LIMITS)
    assert faster.push_velocity == pytest.approx(1.2 * 1.1 * 4.0)
    assert faster.left_spread == gait.left_spread and 'UM' in note
    widened, note = adapt_to_current(gait, 2 * um, geometry, LIMITS)
    assert widened.push_velocity == LIMITS.max_swing_velocity
    assert widened.left_spread == pytest.approx(FLOW_SPREAD) and 'widened' in note


def test_twist_maps_through_the_model():
    geometry = load_geometry()
    base = SWIM.with_values(left_spread=2.0, right_spread=2.0)
    twist = TwistMap.build(geometry, base, LIMITS)
    assert twist.gait_for(base, 0.0, 0.0).mode == MODE_STOP
    slow, fast = twist.gait_for(base, 0.05, 0.0), twist.gait_for(base, 0.2, 0.0)
    assert slow.push_velocity < fast.push_velocity <= LIMITS.max_swing_velocity
    left_turn = twist.gait_for(base, 0.1, 0.2)
    assert left_turn.right_spread > left_turn.left_spread
    right_turn = twist.gait_for(base, 0.1, -0.2)
    assert right_turn.left_spread > right_turn.right_spread


def test_a_late_step_runs_the_next_phase_late_instead_of_skipping_it():
    # test_swim saw P G R G R P: a tick later than a whole PUSH skipped it (commands too).
    machine = GaitMachine()
    machine.set_gait(SWIM, 0.0)
    push, glide, recover = SWIM.durations
    assert _tick(machine, 0.0, push + glide + 0.01).phase == Phase.RECOVER
    stroke_end = push + glide + recover
    late = machine.step(stroke_end + push + 0.05)       # the whole next push already past
    assert (late.phase, late.stroke, late.phase_elapsed) == (Phase.PUSH, 2, 0.0)
    assert late.left.swing == pytest.approx(-SWIM.swing_amplitude / 2)
    assert machine.step(stroke_end + push + 0.06 + push).phase == Phase.GLIDE


def test_on_time_steps_keep_the_schedule_and_a_zero_glide_passes_at_once():
    machine = GaitMachine()
    gait = SWIM.with_values(glide_duration=0.0)
    machine.set_gait(gait, 0.0)
    push, _, recover = gait.durations
    seen = [machine.step(t).phase for t in np.arange(0.0, 3 * (push + recover), 0.02)]
    assert Phase.GLIDE not in seen
    output = machine.step(3 * (push + recover) + 0.001)
    assert output.stroke == 4 and output.phase_elapsed == pytest.approx(0.001, abs=1e-9)


class GaitEstopMachine(RuleBasedStateMachine):
    """Random gaits, stops, time, e-stops and resets against ISO 13850's rule.

    No motion after an e-stop until a reset AND a new moving gait, as gait_phase applies
    estop_state.
    """

    @initialize()
    def start(self) -> None:
        self.machine, self.now, self.may_move = GaitMachine(), 0.0, False

    @rule(mode=st.sampled_from([MODE_SWIM, MODE_HOLD, MODE_STOP]),
          strokes=st.none() | st.integers(0, 3))
    def set_gait(self, mode: int, strokes: int | None) -> None:
        try:
            self.machine.set_gait(SWIM.with_values(mode=mode), self.now, strokes)
        except GaitError:
            assert self.machine.estopped and mode != MODE_STOP
            return
        self.may_move = self.may_move or mode != MODE_STOP

    @rule(seconds=st.floats(0.0, 2.0))
    def run_for(self, seconds: float) -> None:
        for now in np.arange(self.now, self.now + seconds, 0.01):
            self.machine.step(float(now))
            self._check()
        self.now += seconds

    @rule()
    def estop(self) -> None:
        self.machine.estop()
        self.may_move = False

    @rule()
    def reset(self) -> None:
        self.machine.reset_estop()

    @rule()
    def stop(self) -> None:
        self.machine.request_stop(self.now)

    @invariant()
    def _check(self) -> None:
        if not self.may_move:
            assert self.machine.phase == Phase.IDLE, 'motion with no gait since the e-stop'


GaitEstopMachine.TestCase.settings = settings(max_examples=60, stateful_step_count=30,
                                              deadline=None)
test_no_gait_motion_after_an_estop_until_a_reset_and_a_new_gait = GaitEstopMachine.TestCase

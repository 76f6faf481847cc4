"""The flipper model: properties the estimator, the gait and the CLI rely on."""

import math
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from flipper_control.model.area import sub_areas, tip_gaps, total_area
from flipper_control.model.errors import GeometryError, ModelError
from flipper_control.model.evaluate import evaluate, ModelTable
from flipper_control.model.geometry import load_geometry
from flipper_control.model.hydro import hydrodynamics
from flipper_control.model.kinematics import servo_from_spread, spread_angle, toe_angles
from flipper_control.model.membrane import membrane_state
from flipper_control.model.stroke import predict_swim, stroke_series, StrokeParams

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[1]
GEOMETRY = load_geometry()
DEFAULT_TABLE = ModelTable(GEOMETRY)   # the estimator's table, built once

_TABLE = ModelTable(GEOMETRY)
servo_angles = st.floats(0.0, math.pi / 2)
omegas = st.floats(0.5, 60.0)


@given(servo_angles)
def test_left_and_right_mirror(theta):
    left, right = toe_angles(GEOMETRY, theta, 'left'), toe_angles(GEOMETRY, theta, 'right')
    assert np.allclose(left, -right)
    assert evaluate(GEOMETRY, theta, side='left').area == evaluate(GEOMETRY, theta,
                                                                   side='right').area


@given(servo_angles, servo_angles)
def test_spread_area_sub_areas_and_gaps_grow_with_servo_angle(a, b):
    low, high = sorted((a, b))
    assert spread_angle(GEOMETRY, low) <= spread_angle(GEOMETRY, high)
    assert total_area(GEOMETRY, low) <= total_area(GEOMETRY, high) + 1e-15
    assert np.all(sub_areas(GEOMETRY, low) <= sub_areas(GEOMETRY, high) + 1e-15)
    assert np.all(tip_gaps(GEOMETRY, low) <= tip_gaps(GEOMETRY, high) + 1e-15)


@given(st.floats(0.0, math.pi))
def test_inverse_kinematics_round_trips(spread):
    assert float(spread_angle(GEOMETRY, servo_from_spread(GEOMETRY, spread))) == \
        pytest.approx(spread, abs=1e-12)


def test_full_servo_gives_half_turn_spread():
    assert float(spread_angle(GEOMETRY, math.pi / 2)) == pytest.approx(math.pi)


@given(st.floats(0.001, 0.02), omegas, st.floats(0.0, 3.0))
def test_drag_is_zero_while_the_flipper_outruns_the_water(area, omega, va):
    um = omega * GEOMETRY.swing_radius
    drag = float(hydrodynamics(GEOMETRY, area, omega, va).drag)
    if va <= um:
        assert drag == 0.0
    else:
        faster = float(hydrodynamics(GEOMETRY, area, omega, va + 0.1).drag)
        assert 0.0 < drag < faster


@given(st.floats(0.001, 0.02), st.floats(0.5, 30.0))
def test_thrust_scales_with_omega_squared(area, omega):
    single = float(hydrodynamics(GEOMETRY, area, omega).thrust)
    double = float(hydrodynamics(GEOMETRY, area, 2 * omega).thrust)
    assert double == pytest.approx(4 * single, rel=1e-9)


@given(servo_angles, servo_angles, omegas)
def test_thrust_grows_with_spread(a, b, omega):
    low, high = sorted((a, b))
    assert evaluate(GEOMETRY, low, omega).thrust <= evaluate(GEOMETRY, high, omega).thrust + 1e-12


def test_textbook_form_is_half_the_paper_form(tmp_path):
    text = (ROOT / 'config' / 'flipper_geometry.yaml').read_text()
    path = tmp_path / 'textbook.yaml'
    path.write_text(text.replace('force_form: paper', 'force_form: textbook'))
    textbook = load_geometry(path)
    assert float(evaluate(textbook, 1.0, 20.0).thrust) == pytest.approx(
        0.5 * float(evaluate(GEOMETRY, 1.0, 20.0).thrust))


@settings(max_examples=25)
@given(st.lists(servo_angles, min_size=1, max_size=20), omegas, st.floats(0.0, 2.0))
def test_vectorised_results_equal_scalar_ones(thetas, omega, va):
    batch = evaluate(GEOMETRY, np.array(thetas), omega, va)
    for i, theta in enumerate(thetas):
        single = evaluate(GEOMETRY, theta, omega, va)
        for name, value in single.as_dict().items():
            assert np.allclose(np.asarray(getattr(batch, name))[i] if np.ndim(
                getattr(batch, name)) else getattr(batch, name), value, rtol=1e-12), name


@given(servo_angles, st.floats(-30.0, 30.0), st.floats(0.0, 2.0))
def test_table_matches_the_exact_model(theta, omega, va):
    table = DEFAULT_TABLE
    exact = evaluate(GEOMETRY, theta, omega, va)
    area, thrust, drag = table.scalar_forces(theta, omega, va)
    assert area == pytest.approx(float(exact.area), abs=2e-7)
    assert thrust == pytest.approx(float(exact.thrust), abs=1e-4)
    assert drag == pytest.approx(float(exact.drag), abs=1e-4)
    assert np.allclose(table.forces(theta, omega, va), (area, thrust, drag))


def test_membrane_meets_the_design_forces_at_full_spread():
    state = membrane_state(GEOMETRY, math.pi / 2)
    assert np.allclose(state.tension, GEOMETRY.membrane.design_end_force_n)
    assert 0 < float(state.torque_required) < GEOMETRY.rated_torque_nm
    assert float(membrane_state(GEOMETRY, 0.0).torque_required) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(('kwargs', 'message'), [
    ({'servo_angle': float('nan')}, 'servo_angle must be finite'),
    ({'servo_angle': 1.7}, 'servo_angle=1.7 is outside the allowed range'),
    ({'servo_angle': -0.1}, 'servo_angle=-0.1 is outside'),
    ({'servo_angle': 0.5, 'omega': float('inf')}, 'omega must be finite'),
    ({'servo_angle': 0.5, 'water_speed': 50.0}, 'water_speed=50 is outside'),
    ({'servo_angle': 0.5, 'side': 'middle'}, 'side must be one of'),
])
def test_bad_input_raises_the_documented_error(kwargs, message):
    with pytest.raises(ModelError, match=message):
        evaluate(GEOMETRY, **kwargs)
    with pytest.raises(ValueError):
        evaluate(GEOMETRY, **kwargs)


def test_bad_spread_in_inverse_kinematics():
    with pytest.raises(ModelError, match=r'spread_angle=3.5 is outside the allowed range \[0, 3'):
        servo_from_spread(GEOMETRY, 3.5)


@pytest.mark.parametrize(('edit', 'message'), [
    (('e: 0.085', 'e: -0.085'), 'toe_lengths_m.e: -0.085 is less than the minimum of 0.005'),
    (('force_form: paper', 'force_form: magic'), "water.force_form: 'magic' is not one of"),
    (('flow_form: relative', 'flow_form: sideways'), "water.flow_form: 'sideways' is not one of"),
    (('holding_force_n: 0.02', 'spring_force_n: 0.3'),   # a geometry file from before 0.4.0
     "flipper_types.passive_spring: 'holding_force_n' is a required property"),
    (('holding_force_n: 0.01', 'holding_force_n: -1'),
     'flipper_types.passive_folding.holding_force_n: -1 is less than the minimum of 0'),
    (('gear_ratio: 1.5625', 'gear_ratio: .nan'), 'gear_ratio: must be a finite number'),
    (('gear_ratio: 1.5625', 'gear_ratio: 1.0e-9'), 'gear_ratio: 1e-09 is less than the minimum'),
    (('gear_ratio: 1.5625', 'gear_ratio: 1e-9'), 'YAML 1.1 reads 1e-9 as text'),
    (('a: 0.065', 'a: 1.0e+6'), 'toe_lengths_m.a: 1000000.0 is greater than the maximum of 0.5'),
    (('servo_range_rad: [0.0', 'servo_range_rad: [2.0'), 'servo_range_rad.0: 2.0 is greater'),
    (('mu_pa: [450000.0', 'mu_pa: [a'), r"membrane.mu_pa.0: 'a' is not of type 'number'"),
    (('mu_pa: [450000.0', 'mu_pa: [-450000.0'), r'membrane.mu_pa.0: -450000.0 is less than or'),
    (('alpha: [2.0, 2.0, 2.0]', 'alpha: [0, 0, 0]'), r'membrane.alpha.\d: 0 is less than or'),
    (('alpha: [2.0, 2.0, 2.0]', 'alpha: [-2, -2, -2]'), r'membrane.alpha.\d: -2 is less than or'),
    (('alpha: [2.0, 2.0, 2.0]', 'alpha: [1, 1, 1]'),
     'the model cannot use these values: the membrane'),
    (('alpha: [2.0, 2.0, 2.0]', 'alpha: [2.0, 2.0]'), 'must have one length'),
    (('toe_lengths_m:', 'toe_lengths_m: [\n'), 'not valid YAML'),
])
def test_bad_geometry_file_names_file_and_field(tmp_path, edit, message):
    path = tmp_path / 'geometry.yaml'
    path.write_text((ROOT / 'config' / 'flipper_geometry.yaml').read_text().replace(*edit))
    with pytest.raises(GeometryError, match=message) as error:
        load_geometry(path)
    assert str(path) in str(error.value)


def test_missing_geometry_file_is_named(tmp_path):
    with pytest.raises(GeometryError, match='cannot read geometry file'):
        load_geometry(tmp_path / 'absent.yaml')


def test_active_flipper_closes_for_recovery_and_fixed_does_not():
    params = StrokeParams(math.radians(35), math.radians(35), 0.0, 0.8, 20.0, 2.0, 0.3)
    active, fixed = (stroke_series(GEOMETRY, params, t) for t in ('active', 'fixed'))
    recover = active.phase == 3
    assert np.all(active.area[:, recover] == 0.0)
    assert np.all(fixed.area[:, recover] > 0.0)
    assert np.all(fixed.net_force[:, recover] < 0.0)  # dragged backward on the return
    assert active.impulse > fixed.impulse


def test_right_wider_turns_left_and_wider_turns_more():
    def yaw(right_deg: float) -> float:
        params = StrokeParams(math.radians(20), math.radians(right_deg), 0.0, 0.8, 20.0, 2.0, 0.3)
        return predict_swim(GEOMETRY, params, 2).yaw_rate
    assert 0.0 < yaw(65) < yaw(85) < yaw(155)


def test_distance_grows_with_spread_and_swing_rate():
    def distance(spread_deg: float, omega: float) -> float:
        spread = math.radians(spread_deg)
        return predict_swim(GEOMETRY, StrokeParams(spread, spread, 0.0, 0.8, omega, 2.0, 0.3),
                            3).distance
    assert distance(35, 13) < distance(85, 16) < distance(155, 20)
    assert distance(85, 13) < distance(85, 20)


@pytest.mark.parametrize('water_speed', [0.0, 0.2])
def test_the_coupled_body_integration_matches_scipy_solve_ivp(water_speed):
    from scipy.integrate import solve_ivp

    from flipper_control.model.body import body_drag_coefficient, moving_mass
    from flipper_control.model.hydro import hydrodynamics
    from flipper_control.model.stroke import coupled_track

    params = StrokeParams(math.radians(120), math.radians(120), 0.0, 0.8, 5.5, 2.0, 0.3)
    series = stroke_series(GEOMETRY, params, water_speed=water_speed)
    period = sum(params.durations)
    mass = moving_mass(GEOMETRY)
    drag = body_drag_coefficient(GEOMETRY)

    def rates(t, state):
        # The flippers' force from the flow they meet: the current plus the body's speed.
        i = min(np.searchsorted(series.time, t % period, side='right') - 1, len(series.time) - 1)
        through = state[1] + water_speed
        hydro = hydrodynamics(GEOMETRY, series.area[:, i], series.omega[i], through)
        push = float(np.sum(hydro.thrust - hydro.drag))
        return [state[1], (push - drag * through * abs(through)) / mass]

    edges = np.arange(4) * period
    reference = solve_ivp(rates, (0, edges[-1]), [0.0, 0.0], t_eval=edges, max_step=5e-4,
                          rtol=1e-8, atol=1e-11).y[0]
    fast = coupled_track(GEOMETRY, series, 3, water_speed).position[::len(series.time)]
    assert fast[-1] > 0
    assert np.allclose(fast, reference, rtol=0.01, atol=1e-5)


def test_the_geometry_schema_limits_the_servo_range_to_the_servo_travel():
    import json

    from flipper_control.model.kinematics import SERVO_TRAVEL_RAD
    from flipper_control.yaml_file import SCHEMA_DIR

    schema = json.loads((SCHEMA_DIR / 'flipper_geometry.schema.json').read_text())
    items = schema['properties']['servo_range_rad']['items']
    assert (items['minimum'], items['maximum']) == pytest.approx(SERVO_TRAVEL_RAD)


# The table path's stated error bounds (docs/model.md), per field, SI units; forces scale
# with the area, so theirs are relative (the area's relative error, about 1e-7).
TABLE_BOUNDS = {'sub_areas': 1e-10, 'area': 1e-10, 'tip_gaps': 1e-8, 'membrane_tension': 1e-5,
                'servo_torque_required': 1e-6, 'servo_torque_margin': 1e-6,
                'toe_angles': 1e-12, 'spread_angle': 1e-12, 'servo_angle': 0.0,
                'swing_speed': 1e-12, 'reynolds': 1e-6}
TABLE_RELATIVE_BOUNDS = {'thrust': 1e-6, 'drag': 1e-6}


@settings(max_examples=300, deadline=None)
@given(servo=st.tuples(*[st.floats(0.0, math.pi / 2)] * 2),
       rates=st.tuples(*[st.floats(-30.0, 30.0)] * 2), va=st.floats(0.0, 1.0))
def test_the_table_estimate_is_the_exact_estimate_within_its_stated_error(servo, rates, va):
    from flipper_control.model.estimate import estimate_pair, table_estimate_pair

    exact = estimate_pair(GEOMETRY, servo, rates, (va, va))
    fast = table_estimate_pair(_TABLE, servo, rates, (va, va))
    for side in ('left', 'right'):
        for name, bound in TABLE_BOUNDS.items():
            error = np.max(np.abs(np.subtract(getattr(exact, side)[name],
                                              getattr(fast, side)[name])))
            assert error <= bound, (side, name, error)
        for name, bound in TABLE_RELATIVE_BOUNDS.items():
            exact_value, fast_value = getattr(exact, side)[name], getattr(fast, side)[name]
            assert fast_value == pytest.approx(exact_value, rel=bound, abs=1e-12), (side, name)
    assert fast.yaw_moment == pytest.approx(exact.yaw_moment, abs=1e-8)

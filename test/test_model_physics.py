"""The force and stroke physics against the paper (issue 12).

One recovery term, the CFD's zero-force crossover, the current on the body, passive
flippers that close, and the claims tables of docs/model.md recomputed.
"""

from dataclasses import replace
import functools
import math
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from flipper_control.gait.params import load_presets
from flipper_control.model import experiments as ex
from flipper_control.model.body import (
    body_drag_coefficient,
    moving_mass,
    SwimmingBody,
    velocity_step,
    yaw_damping,
    yaw_inertia,
)
from flipper_control.model.claims import (
    claims_markdown,
    claims_summary,
    flow_form_claims,
    flowing_water_claims,
    hull_sensitivity_markdown,
    MAGNITUDE_TOLERANCE,
    paper_claims,
    ranked,
    sensitivity_markdown,
)
from flipper_control.model.geometry import load_geometry
from flipper_control.model.hydro import flow_speeds, hydrodynamics, point_flow_speeds
from flipper_control.model.stroke import closing_spread, stroke_series, StrokeParams
from flipper_control.phases import Phase

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[1]
RELATIVE = load_geometry()
LITERAL = replace(RELATIVE, water=replace(RELATIVE.water, flow_form='literal'))
FLIPPERS_ONLY = replace(RELATIVE, water=replace(RELATIVE.water, current_acts_on='flippers'))
areas = st.floats(0.001, 0.02)
rates = st.floats(0.5, 40.0)


def _scale(geometry, area: float) -> float:
    water = geometry.water
    return water.force_factor * water.drag_coefficient * water.density_kg_m3 * area


def _net(geometry, area: float, omega: float, va: float) -> float:
    hydro = hydrodynamics(geometry, area, omega, va)
    return float(hydro.thrust - hydro.drag)


@given(areas, rates, st.floats(0.0, 3.0))
def test_a_recovering_flipper_has_one_backward_term_in_both_forms(area, omega, va):
    um = omega * RELATIVE.swing_radius
    for geometry in (RELATIVE, LITERAL):
        hydro = hydrodynamics(geometry, area, -omega, va)
        assert float(hydro.thrust) == 0.0
        # the flipper moves forward through the incoming water at UM + Va: one drag
        assert float(hydro.drag) == pytest.approx(_scale(geometry, area) * (um + va) ** 2,
                                                  rel=1e-12)


@given(areas, rates)
def test_the_net_push_force_is_zero_at_the_swing_speed_in_the_relative_form(area, omega):
    um = omega * RELATIVE.swing_radius
    assert _net(RELATIVE, area, omega, um) == pytest.approx(0.0, abs=1e-12)
    assert _net(RELATIVE, area, omega, 0.9 * um) > 0.0 > _net(RELATIVE, area, omega, 1.1 * um)
    # the literal equations keep thrust independent of Va: zero only at twice the swing speed
    assert _net(LITERAL, area, omega, um) == pytest.approx(_scale(LITERAL, area) * um ** 2)
    assert _net(LITERAL, area, omega, 2 * um) == pytest.approx(0.0, abs=1e-9)


@given(areas, rates, st.floats(0.0, 3.0))
def test_the_relative_form_is_the_signed_square_of_the_speed_through_the_water(area, omega, va):
    speed = omega * RELATIVE.swing_radius - va
    assert _net(RELATIVE, area, omega, va) == pytest.approx(
        _scale(RELATIVE, area) * speed * abs(speed), rel=1e-12, abs=1e-15)


@given(st.sampled_from(('relative', 'literal')), st.floats(-5.0, 5.0), st.floats(-3.0, 3.0))
def test_the_control_paths_point_form_equals_the_array_form(flow_form, um, va):
    thrust, drag = flow_speeds(flow_form, np.float64(um), np.float64(va))
    assert point_flow_speeds(flow_form, um, va) == pytest.approx((float(thrust), float(drag)),
                                                                 abs=1e-12)


def test_a_kept_open_recovery_at_half_the_push_speed_loses_half_the_push():
    # Recovery drag counted twice made these cancel exactly (the rehearsal saw 0 cm).
    spread = math.radians(85)
    params = StrokeParams(spread, spread, spread, 0.8, 4.0, 2.0, 0.0)
    series = stroke_series(RELATIVE, params, 'active')
    force = series.net_force.sum(axis=0)
    push, recover = (float(np.trapezoid(np.where(series.phase == phase, force, 0.0),
                                        series.time)) for phase in (Phase.PUSH, Phase.RECOVER))
    assert push > 0.0 > recover
    assert -recover == pytest.approx(push / 2, rel=0.01)
    assert series.impulse == pytest.approx(push / 2, rel=0.02)


@settings(max_examples=30)
@given(st.floats(0.05, 2.0))
def test_the_current_sweeps_a_body_at_rest_downstream(va):
    geometry, body = RELATIVE, SwimmingBody(RELATIVE)
    for _ in range(5000):          # 5 s at 1 ms
        body.step(0.001, 0.0, 0.0, va)
    mass = moving_mass(geometry)
    drag = body_drag_coefficient(geometry)
    # m dw/dt = -c w^2 for the speed through the water w = v + Va, from w = Va at rest
    through = va / (1 + drag * va * 5.0 / mass)
    assert body.pose.speed + va == pytest.approx(through, rel=0.01)
    assert body.pose.x < 0.0
    drifting = velocity_step(-va, 0.0, 0.01, mass, drag, va)
    assert drifting == pytest.approx(-va, abs=1e-12)   # moving with the water: no drag


def test_a_closed_flipper_in_a_current_fast_enough_makes_no_forward_progress():
    slow, fast = ex.flow_currents(RELATIVE)
    push = ex.flowing_water(RELATIVE)
    assert push['still'] > 0.0 > push['fast']
    assert push['fast'] < push['slow'] < push['still']


def _with_holding(force: float):
    types = {kind: dict(values, holding_force_n=force)
             for kind, values in RELATIVE.flipper_types.items()}
    return replace(RELATIVE, flipper_types=types)


@pytest.mark.parametrize('kind', ['passive_spring', 'passive_folding'])
def test_passive_flippers_close_in_recovery_only_when_drag_beats_their_holding_force(kind):
    spread = math.radians(85)
    params = StrokeParams(spread, spread, 0.0, 0.8, 15.0, 2.0, 0.3)
    recover = None
    for force, closes in ((0.01, True), (50.0, False)):
        series = stroke_series(_with_holding(force), params, kind)
        recover = series.phase == Phase.RECOVER
        end = series.spread[0, recover][-1]
        if closes:
            assert end < 0.5 * spread
        else:
            assert end == pytest.approx(spread)
    fixed = stroke_series(RELATIVE, params, 'fixed')
    passive = stroke_series(RELATIVE, params, kind)
    assert passive.area[:, recover].mean() < fixed.area[:, recover].mean()
    # the water opens it again in the push, not at once as the active flipper
    push = passive.phase == Phase.PUSH
    assert passive.spread[0, push][0] < spread and passive.spread[0, push][-1] > 0.8 * spread


def test_the_spring_reopens_in_the_glide_and_the_folding_flipper_holds():
    spread = math.radians(85)
    params = StrokeParams(spread, spread, 0.0, 0.8, 15.0, 2.0, 0.3)
    glide = None
    for kind, reopens in (('passive_spring', True), ('passive_folding', False)):
        series = stroke_series(RELATIVE, params, kind)
        glide = series.spread[0, series.phase == Phase.GLIDE]
        assert (glide[-1] > glide[0]) == reopens
    assert np.ptp(glide) == 0.0


@given(st.floats(0.001, 10.0))
def test_the_closing_spread_balances_drag_and_holding_force(drag_open):
    open_spread, holding = math.radians(120), 0.05
    spread = closing_spread(RELATIVE, open_spread, 0.0, drag_open, holding)
    if drag_open <= holding:
        assert spread == open_spread
    else:
        from flipper_control.model.area import total_area
        from flipper_control.model.kinematics import servo_from_spread
        ratio = (total_area(RELATIVE, servo_from_spread(RELATIVE, spread))
                 / total_area(RELATIVE, servo_from_spread(RELATIVE, open_spread)))
        assert float(ratio) * drag_open == pytest.approx(holding, rel=0.02)


def test_each_force_term_has_the_convention_docs_model_md_states():
    # H5: the flipper k CD rho S U^2 (k = 1, the paper's eqs. 21-23), the body 1/2 rho CD A w^2.
    water, body = RELATIVE.water, RELATIVE.body
    area, um = 0.01, 1.5
    thrust = float(hydrodynamics(RELATIVE, area, um / RELATIVE.swing_radius).thrust)
    assert thrust == pytest.approx(water.drag_coefficient * water.density_kg_m3 * area * um**2)
    assert body_drag_coefficient(RELATIVE) == pytest.approx(
        0.5 * water.density_kg_m3 * body.drag_coefficient * body.frontal_area_m2)


def test_the_hull_yaw_damping_sums_the_cross_flow_drag_of_its_slices():
    body, rate = RELATIVE.body, 2.0
    draft = body.frontal_area_m2 / body.hull_beam_m
    x = np.linspace(-body.hull_length_m / 2, body.hull_length_m / 2, 20001)
    slices = 0.5 * RELATIVE.water.density_kg_m3 * body.cross_flow_drag_coefficient * draft * (
        rate * x) * np.abs(rate * x) * x   # each slice's drag times its arm
    assert yaw_damping(RELATIVE) * rate**2 == pytest.approx(np.trapezoid(slices, x), rel=1e-6)
    assert yaw_inertia(RELATIVE) == pytest.approx(
        moving_mass(RELATIVE) * (body.hull_length_m**2 + body.hull_beam_m**2) / 12)


def test_an_open_flipper_drags_the_moving_body_in_the_glide():
    # The body's own speed is in the flipper's flow: gliding at 0.5 m/s, open drags, closed not.
    from flipper_control.model.evaluate import ModelTable

    table = ModelTable(RELATIVE, samples=257)
    open_drag = table.clipped_net_force(RELATIVE.servo_max, 0.0, 0.5)
    assert open_drag < 0 and table.clipped_net_force(0.0, 0.0, 0.5) == 0.0
    open_swim, closed_swim = (ex.recovery_cases(RELATIVE)[key] for key in ('open_still',
                                                                          'closed_still'))
    assert open_swim < closed_swim


def test_ties_are_shown_not_hidden():
    assert ranked([3.0, 2.0, 2.0, 1.0], ('a', 'b', 'c', 'd')) == 'a 3 > b 2 = c 2 > d 1'


@functools.cache
def _paper_claims() -> tuple:
    """Return the claims table of the default geometry (a second of swims: computed once)."""
    return tuple(paper_claims(RELATIVE))


def test_docs_model_tables_match_the_code():
    doc = (ROOT / 'docs' / 'model.md').read_text()
    assert claims_markdown(list(_paper_claims())) in doc
    assert claims_markdown(flow_form_claims(LITERAL)) in doc
    assert claims_markdown(flowing_water_claims(FLIPPERS_ONLY)) in doc
    assert claims_summary(list(_paper_claims())) in doc
    assert sensitivity_markdown(RELATIVE) in doc
    assert hull_sensitivity_markdown(RELATIVE) in doc


def test_every_verdict_agrees_with_its_numbers_and_the_tolerance():
    checked = 0
    for claim in _paper_claims():
        if claim.numbers is None:
            continue
        model, paper = claim.numbers
        within = abs(model / paper - 1) <= MAGNITUDE_TOLERANCE
        assert ('yes: within' in claim.verdict) == within, claim
        if not within:
            expected = 'partly: sign' if model * paper > 0 else 'no'
            assert expected in claim.verdict, claim
        checked += 1
    assert checked >= 20


def test_the_claims_summary_counts_the_verdicts():
    claims = list(_paper_claims())
    summary = claims_summary(claims)
    assert summary.startswith(f'{len(claims)} rows: ')
    yes = sum(c.verdict.startswith('yes') for c in claims)
    assert f'{yes} yes' in summary.split(' (')[0]


def test_every_claim_has_a_verdict():
    for claim in _paper_claims():
        assert claim.verdict.split(':')[0] in ('yes', 'no', 'partly', 'used', 'yes for the '
                                               'pair reading'), claim


def test_the_paper_experiments_have_presets():
    presets = load_presets(ROOT / 'config' / 'gaits.yaml')
    _, fast = ex.flow_currents(RELATIVE)
    faster = ex.FAST_FLOW * fast / RELATIVE.swing_radius
    assert presets['flow_45_fast'].push_velocity == pytest.approx(faster)
    kept_open = presets['kept_open_145']
    assert kept_open.closed_spread == kept_open.left_spread == pytest.approx(math.radians(145))
    for omega in (16, 20):
        assert presets[f'forward_35_{omega}'].push_velocity == omega
    assert 'slow_recovery' not in presets   # it was flow_145 under another name

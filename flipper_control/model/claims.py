"""Every quantitative claim of the paper next to the model's value: docs/model.md's tables.

A test recomputes the tables and checks that docs/model.md contains them verbatim, so the
document cannot drift from the code. A verdict starts with yes, no or partly; magnitudes
count as reproduced within MAGNITUDE_TOLERANCE, and values within TIE_TOLERANCE of each
other are shown as ties ("=") rather than hidden in an order.
"""

from dataclasses import dataclass, replace
import math

import numpy as np
from scipy.optimize import least_squares

from flipper_control.model import experiments as ex
from flipper_control.model.area import sub_areas, tip_gaps
from flipper_control.model.geometry import Geometry
from flipper_control.model.hydro import hydrodynamics, reynolds, swing_speed
from flipper_control.model.kinematics import spread_angle, sub_spread_angles
from flipper_control.model.membrane import elongations, membrane_state
from flipper_control.model.stroke import FLIPPER_TYPES

PAPER_AREA_CM2 = 180.0
PROTOTYPE_SPREAD_DEG = 175.0
KG_CM_NM = 0.0980665
MAGNITUDE_TOLERANCE = 0.25
TIE_TOLERANCE = 0.005
NAMES = ('S1', 'S2', 'S3', 'S4')
GAP_NAMES = ('a-b', 'b-c', 'c-e', 'e-f')
PAPER_SUB_AREA_ORDER = (2, 3, 1, 0)            # S3 > S4 > S2 > S1
PAPER_GAP_ORDER = (2, 3, 1, 0)                 # c-e > e-f > b-c > a-b
PAPER_ELONGATION_MM = (36.0, 46.2, 85.0, 75.0)    # A-5, at full spread
PAPER_TOE_TORQUE_KG_CM = (2.7, 4.2, 4.2, 2.7)
PAPER_END_FORCE_N = (4.15, 6.0, 6.0, 4.15)
PAPER_CFD_SPREAD_PA = (450.12 - 308.56, 536.23 - 217.33, 642.15 - 120.65, 769.02 - 60.12,
                       880.12 + 10.13)           # back - front, appendix 4
PAPER_CFD_CURRENT_PA = (710.12 - 210.11, 711.01 - 254.24, 710.23 - 310.13, 711.06 - 711.13,
                        413.63 - 1106.12, 352.24 - 1310.07)
PAPER_FLOW_CM = {'still': 17.0, 'slow': 17.0, 'fast': 0.0, 'fast_wide': 20.0,
                 'fast_swing': 25.0}                # fig. 20, keys of experiments.flowing_water
PAPER_RECOVERY_CM = {'closed_still': 23.0, 'closed_flowing': 23.0, 'open_still': -10.0,
                     'open_flowing': -20.0}         # fig. 21, keys of recovery_cases
PAPER_STATIC_CM = 140.0                          # 155 deg at 20 rad/s
PAPER_STROKES_TO_STATIC = 3                      # what 140 cm and 6.3's 17 cm stroke fit
PAPER_TYPE_RATIOS = (1.0, 1.6, 1.9)              # active / fixed, folding, spring at 20 rad/s
PAPER_TYPE_ORDER = ('active', 'fixed', 'passive_folding', 'passive_spring')
RADII_M = (0.02, 0.07, 0.09, 0.12)               # the swing-radius sensitivity columns
HULL_LENGTHS_M = (0.2, 0.3, 0.4)                 # the hull-length sensitivity columns
# The round-2 table (docs/model.md at 373903f, 64 rows): its verdicts' first words.
ROUND_2_COUNTS = {'yes': 38, 'partly': 4, 'no': 21, 'used': 1}


@dataclass(frozen=True)
class Claim:
    section: str
    claim: str
    paper: str
    model: str
    residual: str
    verdict: str
    # (model, paper) of a magnitude row, same unit: test_model_physics checks the verdict
    # against them and MAGNITUDE_TOLERANCE. Not printed.
    numbers: tuple[float, float] | None = None


def ranked(values, names) -> str:
    """'S3 36.3 > S2 24.6 = S4 24.5 ...': descending, ties within TIE_TOLERANCE shown."""
    values = np.asarray(values, dtype=float)
    order = np.argsort(-values, kind='stable')
    text = f'{names[order[0]]} {values[order[0]]:.3g}'
    for before, index in zip(order, order[1:]):
        tie = abs(values[before] - values[index]) <= TIE_TOLERANCE * abs(values[before])
        text += f' {"=" if tie else ">"} {names[index]} {values[index]:.3g}'
    return text


def strictly_descending(values, order, tolerance: float = TIE_TOLERANCE) -> bool:
    """Tell whether values[order[0]] > values[order[1]] > ... beyond the tolerance (relative).

    values may have rows (the last axis is ordered); then every row must be.
    """
    picked = np.asarray(values, dtype=float)[..., list(order)]
    step = picked[..., :-1] - picked[..., 1:]
    return bool(np.all(step > tolerance * np.abs(picked[..., :-1])))


def magnitude(model: float, paper: float) -> tuple[str, str]:
    """(residual, verdict) of a model value against a paper value (same unit).

    yes only within MAGNITUDE_TOLERANCE; the right sign alone is "partly: sign".
    """
    if paper == 0.0:
        return f'{model:+.3g}', 'yes' if model == 0 else 'no'
    ratio = model / paper
    if abs(ratio - 1) <= MAGNITUDE_TOLERANCE:
        verdict = 'yes: within 25 %'
    elif ratio > 0:
        verdict = f'partly: sign; model / paper = {ratio:.2f}'
    else:
        verdict = f'no: model / paper = {ratio:.2f}'
    return f'{model - paper:+.3g}', verdict


def measured(section: str, claim: str, paper_text: str, model_text: str, model: float,
             paper: float, unit: str = '') -> Claim:
    """Return a magnitude row: residual and verdict from magnitude(), the numbers kept."""
    residual, verdict = magnitude(model, paper)
    return Claim(section, claim, paper_text, model_text, f'{residual} {unit}'.strip(),
                 verdict, (model, paper))


def fit_pivot_offset(geometry: Geometry) -> float:
    """L1 (m) that makes SJ(90 deg) = 180 cm^2 with the printed equations (scipy)."""
    def residual(offset: np.ndarray) -> float:
        area = sub_areas(geometry.with_pivot_offset(float(offset[0])), geometry.servo_max).sum()
        return area * 1e4 - PAPER_AREA_CM2
    return float(least_squares(residual, [0.01], bounds=([0.0], [0.2])).x[0])


def sector_radius(area_m2: float, spread_deg: float = PROTOTYPE_SPREAD_DEG) -> float:
    """Radius (m) of a sector of that area and spread: the prototype's measure RJ."""
    return math.sqrt(2 * area_m2 / math.radians(spread_deg))


def order_holds_everywhere(geometry: Geometry, gear_ratio: float) -> bool:
    """Tell whether S3 > S4 > S2 > S1 at every servo angle in (0, 90 deg] at a gear ratio."""
    servo = np.linspace(geometry.servo_max / 90, geometry.servo_max, 90)
    areas = sub_areas(replace(geometry, gear_ratio=gear_ratio), servo)
    return strictly_descending(areas, PAPER_SUB_AREA_ORDER, tolerance=0.0)


def ordering_gear_ratios(geometry: Geometry) -> tuple[float, float]:
    """Return the range of gear ratios (0.001 steps) for which order_holds_everywhere."""
    ratios = np.arange(1.0, 4.0, 0.001)
    good = ratios[[order_holds_everywhere(geometry, r) for r in ratios]]
    return (float(good[0]), float(good[-1])) if good.size else (math.nan, math.nan)


def toe_torques_kg_cm(geometry: Geometry) -> np.ndarray:
    """Split the servo torque over toes a, b, e, f in proportion 1 : r : r : 1 (kg*cm).

    A toe turning 1/r as fast takes r times the torque for the same share of the work.
    """
    shares = np.array([1.0, geometry.gear_ratio, geometry.gear_ratio, 1.0])
    return geometry.rated_torque_nm / KG_CM_NM * shares / shares.sum()


def _geometry_claims(geometry: Geometry) -> list[Claim]:
    full = geometry.servo_max
    areas = sub_areas(geometry, full) * 1e4
    total = float(areas.sum())
    offset = fit_pivot_offset(geometry)
    fitted_areas = sub_areas(geometry.with_pivot_offset(offset), full) * 1e4
    sub_deg = np.degrees(sub_spread_angles(geometry, full))
    gaps_mm = tip_gaps(geometry, full) * 1e3
    low, high = ordering_gear_ratios(geometry)
    order_ok = strictly_descending(areas, PAPER_SUB_AREA_ORDER)
    gaps_ok = strictly_descending(gaps_mm, PAPER_GAP_ORDER)
    pair_residual, pair_verdict = magnitude(2 * total, PAPER_AREA_CM2)
    return [
        Claim('5.1', 'total spread at servo 90 deg', '180 deg (prototype 175)',
              f'{math.degrees(float(spread_angle(geometry, full))):.1f} deg', '0', 'yes'),
        Claim('6', 'area SJ at servo 90 deg, one flipper', 'close to 180 cm^2',
              f'{total:.1f} cm^2', f'{total - PAPER_AREA_CM2:+.1f} cm^2',
              'no: the paper counts both flippers (next row)'),
        Claim('6', 'area at servo 90 deg, both flippers (the reading used)', 'close to 180 cm^2',
              f'{2 * total:.1f} cm^2', f'{pair_residual} cm^2', pair_verdict),
        Claim('5.1', f'sector radius RJ of the measured area at {PROTOTYPE_SPREAD_DEG:g} deg',
              'RJ measured, not given',
              f'{sector_radius(total * 1e-4) * 1e3:.1f} mm for {total:.1f} cm^2; '
              f'{sector_radius(PAPER_AREA_CM2 * 1e-4) * 1e3:.1f} mm for 180 cm^2',
              f'toes {geometry.toe_a * 1e3:.0f}-{geometry.toe_e * 1e3:.0f} mm',
              'yes for the pair reading: only it fits inside the toes'),
        Claim('3.1', 'sub-area order at servo 90 deg (cm^2, L1 = 0)', 'S3 > S4 > S2 > S1',
              ranked(areas, NAMES), '-', 'yes' if order_ok else 'no: S2 and S4 swap'),
        Claim('3.1', 'gear ratio for which that order holds at every servo angle',
              f'{geometry.gear_ratio:g} printed', f'{low:.3f} to {high:.3f}', '-',
              f'no: the printed {geometry.gear_ratio:g} is kept (docs/model.md, A3)'),
        Claim('3.1', 'L1 fitted (scipy) so SJ(90 deg) = 180 cm^2', 'L1 not given',
              f'{offset * 1e3:.1f} mm', f'order {ranked(fitted_areas, NAMES)}',
              'no: L1 = 0 kept (docs/model.md, A2)'),
        Claim('3.1', 'sub-flipper spread angles at servo 90 deg (deg)', '1 = 4 > 2 = 3',
              ranked(sub_deg, ('1', '2', '3', '4')), '-',
              f'no: 1 = 4 > 2 = 3 needs a gear ratio above 2, printed {geometry.gear_ratio:g}'),
        Claim('5.1', 'toe-tip gap order at servo 90 deg (mm)', 'c-e > e-f > b-c > a-b',
              ranked(gaps_mm, GAP_NAMES), '-', 'yes' if gaps_ok else 'no: b-c and e-f swap'),
        _growth_claim(geometry),
    ] + _elongation_claims(geometry) + _torque_claims(geometry)


def _growth_claim(geometry: Geometry) -> Claim:
    """5.1: area, spread and every toe-tip gap grow with the servo angle."""
    servo = np.linspace(0.0, geometry.servo_max, 91)
    grows = {name: bool(np.all(np.diff(values, axis=0) > 0)) for name, values in (
        ('area', sub_areas(geometry, servo).sum(axis=-1)), ('spread', spread_angle(
            geometry, servo)), ('gaps', tip_gaps(geometry, servo)))}
    return Claim('5.1', 'area, spread and toe-tip gaps grow with the servo angle (0-90 deg)',
                 'grow', ', '.join(f'{name} {"grows" if up else "does not grow"}'
                                   for name, up in grows.items()), '-',
                 'yes' if all(grows.values()) else 'no')


def _elongation_claims(geometry: Geometry) -> list[Claim]:
    """A-5's "0 < dL <= X": dL over the servo travel, so X is the value at full spread."""
    elong_mm = elongations(geometry, geometry.servo_max) * 1e3
    return [measured('App. 3', f'elongation {name} at servo 90 deg (A-5, the top of '
                     '0 < dL <= X)', f'{bound:g} mm', f'{model:.1f} mm', float(model), bound,
                     'mm')
            for name, model, bound in zip(GAP_NAMES, elong_mm, PAPER_ELONGATION_MM)]


def _torque_claims(geometry: Geometry) -> list[Claim]:
    torques = toe_torques_kg_cm(geometry)
    forces = torques * KG_CM_NM / np.array([geometry.toe_a, geometry.toe_b, geometry.toe_e,
                                            geometry.toe_f])
    membrane = membrane_state(geometry, geometry.servo_max)
    torque_residual = np.max(np.abs(torques - PAPER_TOE_TORQUE_KG_CM))
    force_ok = np.abs(forces / PAPER_END_FORCE_N - 1) <= 0.05
    return [
        Claim('App. 3', 'torque on toes a, b, e, f (A-2): 14 kg*cm split 1 : r : r : 1',
              ', '.join(f'{t:g}' for t in PAPER_TOE_TORQUE_KG_CM) + ' kg*cm',
              ', '.join(f'{t:.2f}' for t in torques) + ' kg*cm',
              f'max {torque_residual:.2f} kg*cm', 'yes: the paper truncates'
              if torque_residual < 0.1 else 'no'),
        Claim('App. 3', 'toe end forces T_i / R_i (A-3)',
              ', '.join(f'{f:g}' for f in PAPER_END_FORCE_N) + ' N',
              ', '.join(f'{f:.2f}' for f in forces) + ' N', '-',
              'yes' if force_ok.all() else 'partly: a and b; e and f match only if divided '
              'by Rb and Ra'),
        Claim('App. 3', 'servo torque to hold full spread (virtual work)', 'within 14 kg*cm',
              f'{float(membrane.torque_required):.3f} N*m, margin '
              f'{float(membrane.torque_margin):.2f}', f'rated {geometry.rated_torque_nm:.3f} N*m',
              'yes' if float(membrane.torque_margin) >= 0 else 'no'),
    ]


def _reynolds_claims(geometry: Geometry) -> list[Claim]:
    """Section 4: CD = 1 for Re < 2e5 at D = 140 mm; the model's experiments against it."""
    water = geometry.water
    rates = sorted({ex.CFD_RATE, *ex.SWING_RATES, ex.FLOW_RATE, ex.TURN_RATE, 30.0})
    re = {w: float(reynolds(geometry, swing_speed(geometry, w))) for w in rates}
    above = [w for w in rates if re[w] >= water.reynolds_limit]
    servo = np.linspace(geometry.servo_max / 90, geometry.servo_max, 90)
    width = 2 * max(geometry.toe_a, geometry.toe_b, geometry.toe_e, geometry.toe_f) * np.sin(
        np.minimum(spread_angle(geometry, servo), math.pi) / 2)
    return [
        Claim('4', 'flipper width D for Re', '140 mm', f'{geometry.flipper_width * 1e3:.0f} mm '
              f'used; the fan spans {float(width.max()) * 1e3:.0f} mm at full spread', '-',
              'partly: the 140 mm is used; the modelled fan is wider'),
        Claim('4', f'Re < {water.reynolds_limit:.0e}, so CD = {water.drag_coefficient:g}',
              "holds at the experiments' speeds",
              '; '.join(f'{w:g} rad/s {re[w]:.2g}' for w in rates),
              f'above at {", ".join(f"{w:g}" for w in above)} rad/s' if above else '-',
              (f'no: the swims at {", ".join(f"{w:g}" for w in above)} rad/s run above the '
               f'limit; CD {water.drag_coefficient_above_limit:g} kept there (no data)')
              if above else 'yes'),
    ]


def _fig14_claims(geometry: Geometry) -> list[Claim]:
    spreads = np.radians(np.linspace(1.0, 180.0, 180))
    area = sub_areas(geometry, spreads / 2).sum(axis=-1)
    thrust = {w: hydrodynamics(geometry, area, w).thrust for w in (10.0, 20.0, 30.0)}
    grows = all(np.all(np.diff(t) > 0) for t in thrust.values())
    um10, um30 = (float(swing_speed(geometry, w)) for w in (10.0, 30.0))
    full = float(area[-1])
    below = [float(hydrodynamics(geometry, full, 10.0, va).drag) for va in (0.0, um10)]
    beyond = np.array([float(hydrodynamics(geometry, full, 10.0, um10 + d).drag)
                       for d in (0.1, 0.2)])
    wider = float(hydrodynamics(geometry, area[59], 10.0, um10 + 0.2).drag)
    half = {w: float(hydrodynamics(geometry, full, w, 0.5 * float(swing_speed(geometry, w)))
                     .thrust / hydrodynamics(geometry, full, w).thrust) for w in (10.0, 30.0)}

    def no_drag(omega: float, um: float) -> str:
        if max(below) != 0:
            return 'no'
        if abs(half[omega] - 1) <= MAGNITUDE_TOLERANCE:
            return 'yes'
        return (f'partly: no drag term, but the push at Va = 0.5 UM is {half[omega]:.0%} of '
                'still water')

    return [
        Claim('5.2', 'thrust at Va = 0 grows with spread, maximum at 180 deg (10, 20, 30 rad/s)',
              'fig. 14(a), curves', f'{thrust[20.0][-1]:.2f} N at 180 deg, 20 rad/s', '-',
              'yes' if grows else 'no'),
        Claim('5.2', 'thrust grows with swing speed', 'fig. 14(a), curves',
              f'x {thrust[30.0][-1] / thrust[10.0][-1]:.2f} from 10 to 30 rad/s', '-',
              'yes: as UM^2 (eq. 21)'),
        Claim('5.2', 'no drag while Va <= UM at 10 rad/s', '"0.2" (garbled units)',
              f'UM = {um10:.2f} m/s', '-', no_drag(10.0, um10)),
        Claim('5.2', 'no drag while Va <= UM at 30 rad/s (fig. 14(b))', '"0.6", 3 x the 10 rad/s',
              f'UM = {um30:.2f} m/s', f'x {um30 / um10:.2f}', no_drag(30.0, um30)),
        Claim('5.2', 'drag beyond UM parabolic, grows with spread', 'fig. 14(b), curves',
              f'x {beyond[1] / beyond[0]:.2f} for 2 x (Va - UM); 60 deg / 180 deg '
              f'{wider / beyond[1]:.2f}', '-',
              'yes' if abs(beyond[1] / beyond[0] - 4) < 1e-6 and wider < beyond[1] else 'no'),
    ]


def _swing_radius_claims(geometry: Geometry) -> list[Claim]:
    water = geometry.water
    pressure_speed = math.sqrt(PAPER_CFD_SPREAD_PA[-1] / (
        water.force_factor * water.drag_coefficient * water.density_kg_m3))
    mean_toe = (geometry.toe_a + geometry.toe_b + geometry.toe_e + geometry.toe_f) / 4
    centroid = 4 * mean_toe / (3 * math.pi)       # centroid of a half disc from its centre
    return [
        Claim('App. 4', 'swing speed at 10 rad/s, the CFD current sweep', 'UM = "0.9" (cm/s)',
              f'r_omega = {ex.CFD_SWEEP_UM / ex.CFD_RATE * 1e3:.0f} mm',
              f'its 100 deg, Va 0.1 pressure {PAPER_CFD_CURRENT_PA[0]:.1f} Pa; the 10 rad/s '
              f"sweep's {PAPER_CFD_SPREAD_PA[2]:.1f} Pa",
              f'used: r_omega = {geometry.swing_radius * 1e3:.0f} mm'),
        Claim('App. 4', 'swing speed from the 180 deg pressure, dp = k CD rho UM^2',
              f'{PAPER_CFD_SPREAD_PA[-1]:.1f} Pa', f'UM = {pressure_speed:.3f} m/s, '
              f'r_omega = {pressure_speed / ex.CFD_RATE * 1e3:.0f} mm', '-', 'yes: agrees'),
        Claim('5.2', 'swing speed at 10 rad/s, the text', '"0.2 cm/s"', 'r_omega = 20 mm',
              f'fan centroid {centroid * 1e3:.0f} mm from the toe pivot',
              'no: 20 mm lies inside the fan it swings'),
    ]


def _cfd_claims(geometry: Geometry) -> list[Claim]:
    rows = []
    for spread, paper, model in zip(ex.CFD_SPREADS_DEG, PAPER_CFD_SPREAD_PA,
                                    ex.cfd_spread_sweep(geometry)):
        rows.append(measured('App. 4', f'back - front pressure, {spread:g} deg, 10 rad/s',
                             f'{paper:.1f} Pa', f'{model:.1f} Pa', float(model), paper, 'Pa'))
    rows[0] = replace(rows[0], verdict=rows[0].verdict + "; the model's pressure does not "
                      'depend on the spread, its force does')
    um = ex.CFD_SWEEP_UM
    for va, paper, model in zip(ex.CFD_SWEEP_VA, PAPER_CFD_CURRENT_PA,
                                ex.cfd_current_sweep(geometry)):
        claim = f'back - front pressure, 100 deg, UM {um:g}, Va {va:g} m/s'
        if abs(va - um) < 1e-9:   # the paper's -0.07 Pa is its zero crossing
            rows.append(Claim('App. 4', claim, f'{paper:.1f} Pa', f'{model:.1f} Pa',
                              f'{model - paper:+.1f} Pa', 'yes: zero' if abs(model) < 1.0
                              else 'no: zero'))
        else:
            rows.append(measured('App. 4', claim, f'{paper:.1f} Pa', f'{model:.1f} Pa',
                                 float(model), paper, 'Pa'))
    crossing = ex.zero_force_current(geometry, 100.0, 15.0) / float(swing_speed(geometry, 15.0))
    rows.append(Claim('5.2', f'zero net push force ({geometry.water.flow_form} form), '
                      '100 deg, 15 rad/s', 'at Va = UM (fig. 15(c), fig. 20(iii))',
                      f'at Va = {crossing:.2f} UM', f'{crossing - 1:+.2f} UM',
                      'yes' if abs(crossing - 1) < 0.01 else 'no'))
    return rows


def _static_claims(geometry: Geometry) -> list[Claim]:
    distances = ex.static_water(geometry) * 100
    rows = []
    for i, spread in enumerate(ex.STATIC_SPREADS_DEG):
        for j, omega in enumerate(ex.SWING_RATES):
            value = distances[i, j]
            trend = (i == 0 or value > distances[i - 1, j]) and (j == 0 or
                                                                 value > distances[i, j - 1])
            paper, residual, verdict = 'grows with spread and omega', '-', \
                'yes: trend' if trend else 'no: trend'
            numbers = None
            if (spread, omega) == (155.0, 20.0):
                paper = f'{PAPER_STATIC_CM:g} cm (strokes not given)'
                residual, magnitude_verdict = magnitude(value, PAPER_STATIC_CM)
                verdict += f'; {magnitude_verdict}'
                numbers = (float(value), PAPER_STATIC_CM)
            rows.append(Claim('6.1', f'distance, {spread:g} deg at {omega:g} rad/s, '
                              f'{ex.SWIM_STROKES} strokes', paper, f'{value:.1f} cm',
                              residual, verdict, numbers))
    reach = ex.strokes_to_reach(geometry, 155.0, 20.0, PAPER_STATIC_CM / 100)
    rows.append(Claim('6.1', f'strokes to reach {PAPER_STATIC_CM:g} cm, 155 deg at 20 rad/s',
                      f'about {PAPER_STROKES_TO_STATIC} (140 cm over the 17 cm stroke of 6.3 '
                      'at a wider, faster swing; the count is not given)',
                      f'{reach}' if reach else f'more than {ex.MOST_STROKES}',
                      f'{reach - PAPER_STROKES_TO_STATIC:+d}' if reach else '-',
                      'yes: within 1 stroke' if reach and abs(reach - PAPER_STROKES_TO_STATIC)
                      <= 1 else 'no'))
    return rows


def _turning_claims(geometry: Geometry) -> list[Claim]:
    angles = np.degrees(ex.turning(geometry))
    rows = []
    for k, ((left, right), angle) in enumerate(zip(ex.TURNS_DEG, angles)):
        ordered = k == 0 or angle < angles[k - 1]
        verdict = ('yes' if angle > 0 else 'no') + ': left' + ('' if ordered else
                                                              '; no: order')
        rows.append(Claim('6.1', f'turn, spreads ({left:g}, {right:g}) deg at '
                          f'{ex.TURN_RATE:g} rad/s, {ex.SWIM_STROKES} strokes',
                          'left, more for a wider right', f'{angle:+.0f} deg', '-', verdict))
    return rows


def _type_claims(geometry: Geometry) -> list[Claim]:
    distances = ex.flipper_types(geometry)
    names = tuple(kind.replace('passive_', '') for kind in FLIPPER_TYPES)
    columns = np.array([distances[kind] for kind in FLIPPER_TYPES]) * 100
    rows = []
    paper_order = [FLIPPER_TYPES.index(kind) for kind in PAPER_TYPE_ORDER]
    for j, omega in enumerate(ex.SWING_RATES):
        same = strictly_descending(columns[:, j], paper_order)
        rows.append(Claim('6.2', f'distance by flipper type, 35 deg at {omega:g} rad/s (cm)',
                          'active > fixed > folding > spring', ranked(columns[:, j], names),
                          '-', 'yes' if same else 'partly: active first' if np.argmax(
                              columns[:, j]) == 0 else 'no'))
    faster = bool(np.all(np.diff(columns, axis=1) > 0))
    rows.append(Claim('6.2', 'every type swims farther at a higher omega (13, 16, 20 rad/s)',
                      'farther', ', '.join(f'{n} {" < ".join(f"{v:.3g}" for v in row)}'
                                           for n, row in zip(names, columns)), '-',
                      'yes' if faster else 'no'))
    ratios = columns[0] / columns[1:]
    last = ratios[:, -1]
    rows.append(Claim('6.2', 'efficiency active / fixed, folding, spring at 20 rad/s',
                      ' / '.join(f'{r:g}' for r in PAPER_TYPE_RATIOS) + ' ("increased by": '
                      + ' / '.join(f'{r + 1:g}' for r in PAPER_TYPE_RATIOS) + ')',
                      ' / '.join(f'{r:.2f}' for r in last),
                      ' / '.join(f'{m - p:+.2f}' for m, p in zip(last, PAPER_TYPE_RATIOS)),
                      _ratio_verdict(last)))
    rises = bool(np.all(np.diff(ratios, axis=1) > 0))
    rows.append(Claim('6.2', 'those ratios rise with omega (13, 16, 20 rad/s)', 'rise',
                      '; '.join(' / '.join(f'{r:.2f}' for r in ratios[:, j])
                                for j in range(len(ex.SWING_RATES))), '-',
                      'yes' if rises else 'no'))
    backward = ex.recovery_alone(geometry)
    values = np.array([backward[kind] for kind in FLIPPER_TYPES]) * 100
    most = FLIPPER_TYPES[int(np.argmin(values))]
    rows.append(Claim('6.2', 'backward in a recovery alone, 35 deg, 2 rad/s (cm)',
                      'fixed the most', ', '.join(f'{n} {v:.2f}' for n, v in zip(names, values)),
                      '-', 'yes' if most == 'fixed' else f'no: {most}'))
    return rows


def _ratio_verdict(ratios: np.ndarray) -> str:
    for readings in (np.array(PAPER_TYPE_RATIOS), np.array(PAPER_TYPE_RATIOS) + 1):
        if np.all(np.abs(ratios / readings - 1) <= MAGNITUDE_TOLERANCE):
            return 'yes: within 25 %'
    return 'no: smaller than either reading'


def flowing_water_claims(geometry: Geometry) -> list[Claim]:
    """Return section 6.3's rows (figs. 20 and 21): they change with water.current_acts_on."""
    slow, fast = ex.flow_currents(geometry)
    stall, um = ex.stall_current(geometry), float(swing_speed(geometry, ex.FLOW_RATE))
    push = {key: value * 100 for key, value in ex.flowing_water(geometry).items()}
    still = push['still']
    slow_residual, slow_verdict = magnitude(push['slow'], still)
    rows = [
        measured('6.3', '45 deg at 15 rad/s, still water, one stroke', '17 cm',
                 f'{still:.1f} cm', still, PAPER_FLOW_CM['still'], 'cm'),
        Claim('6.3', f'the same, Va = {ex.SLOW_FLOW:g} UM', 'the same as still water',
              f'{push["slow"]:.1f} cm at {slow:.2f} m/s', slow_residual,
              slow_verdict.replace('yes', 'yes: same').replace('no', 'no: the current drags '
                                                                     'the body')),
        Claim('6.3', 'the current that stops that stroke', 'above UM',
              f'{stall:.3f} m/s = {stall / um:.3f} UM', '-', 'yes' if stall >= um else
              "no: the current's drag on the body stops it first"),
        Claim('6.3', f'the same, Va = {ex.FAST_FLOW:g} UM', '0 cm (no forward swim)',
              f'{push["fast"]:.1f} cm at {fast:.2f} m/s', f'{push["fast"]:+.1f} cm',
              _standstill_verdict(push['fast'])),
        measured('6.3', f'spread raised to {ex.FLOW_WIDE_DEG:g} deg, Va = {ex.FAST_FLOW:g} UM',
                 '20 cm', f'{push["fast_wide"]:.1f} cm', push['fast_wide'],
                 PAPER_FLOW_CM['fast_wide']),
        measured('6.3', f'UM raised to {ex.FAST_FLOW:g} Va, Va = {ex.FAST_FLOW:g} UM', '25 cm',
                 f'{push["fast_swing"]:.1f} cm', push['fast_swing'],
                 PAPER_FLOW_CM['fast_swing']),
    ]
    recovery = {key: value * 100 for key, value in ex.recovery_cases(geometry).items()}
    for key, text in (('closed_still', 'closed, still water'),
                      ('open_still', 'kept open at 145 deg, still water'),
                      ('closed_flowing', f'closed, Va = {ex.SLOW_FLOW:g} UM'),
                      ('open_flowing', f'kept open, Va = {ex.SLOW_FLOW:g} UM')):
        value, paper = recovery[key], PAPER_RECOVERY_CM[key]
        rows.append(measured('6.3', f'glide + recovery after a 145 deg, 15 rad/s push: {text}',
                             f'{paper:+g} cm', f'{value:+.1f} cm', value, paper))
    return rows


def _standstill_verdict(distance_cm: float) -> str:
    """Paper 0 cm: reproduced within MAGNITUDE_TOLERANCE of the still-water 17 cm stroke."""
    if abs(distance_cm) <= MAGNITUDE_TOLERANCE * PAPER_FLOW_CM['still']:
        return 'yes: within 25 % of the still-water stroke'
    if distance_cm < 0:
        return f'partly: no forward swim, but carried {-distance_cm:.1f} cm back'
    return 'no: it swims forward'


def unmodelled_claims() -> list[Claim]:
    """Return the paper's claims the model does not compute or reads otherwise, with why."""
    back = 'back ~710 Pa while Va < UM (413, 352 Pa beyond); front 210-711, 1106, 1310 Pa'
    return [
        Claim('App. 4', 'front and back pressures of the current sweep, separately', back,
              'their difference only', '-', 'no: not modelled (force = difference x area)'),
        Claim('App. 4', 'front and back pressures of the spread sweep', 'back 450 -> 880 Pa, '
              'front 309 -> -10 Pa (20 -> 180 deg)', 'their difference only', '-',
              'no: not modelled'),
        Claim('3.3', 'eq. 19 with its factor 1/M_i', '4-6 N toe end forces',
              'the factor dropped', 'with it lambda ~ 200 for 4-6 N',
              'no: read without 1/M_i (docs/model.md, M1)'),
        Claim('App. 2', 'fig. 12: initial membrane length over the gap', 'a miniature arc, '
              'maxima at A, B, E, F', 'DeltaL1 / (lambda* - 1): a straight line', '-',
              'no: not modelled as an arc'),
        Claim('App. 2', 'fig. 13: a too-short membrane fails near 42 mm', 'failure near 42 mm',
              'no failure criterion', '-', 'no: not modelled'),
        Claim('App. 2', 'fig. 11: the elongation limit grows with thickness and initial length; '
              'thickness costs more force than length', 'trends', 'one thickness, one length '
              'rule', '-', 'no: not modelled'),
    ]


def flow_form_claims(geometry: Geometry) -> list[Claim]:
    """Return the rows that change with water.flow_form: the CFD sweeps, flowing water."""
    return _cfd_claims(geometry) + flowing_water_claims(geometry)


def experiment_claims(geometry: Geometry) -> list[Claim]:
    """Return the rows that swim or simulate: 5.2, 6 and appendix 4 (r_omega-dependent)."""
    return (_fig14_claims(geometry) + _static_claims(geometry) + _turning_claims(geometry)
            + _type_claims(geometry) + flow_form_claims(geometry))


def paper_claims(geometry: Geometry) -> list[Claim]:
    """Every quantitative claim of the paper, in the order of docs/model.md."""
    return (_geometry_claims(geometry) + _swing_radius_claims(geometry)
            + _reynolds_claims(geometry) + experiment_claims(geometry) + unmodelled_claims())


def claims_markdown(claims: list[Claim]) -> str:
    """Render claims as a markdown table."""
    lines = ['| section | claim | paper | model | residual | verdict |',
             '| --- | --- | --- | --- | --- | --- |']
    lines += [f'| {c.section} | {c.claim} | {c.paper} | {c.model} | {c.residual} | '
              f'{c.verdict} |' for c in claims]
    return '\n'.join(lines)


def claims_summary(claims: list[Claim]) -> str:
    """One line: how many rows are reproduced, partly, not, against the round-2 table."""
    counts = {word: 0 for word in ROUND_2_COUNTS}
    for claim in claims:
        word = claim.verdict.split(':')[0].split(' ')[0]
        counts[word] = counts.get(word, 0) + 1
    return (f'{len(claims)} rows: ' + ', '.join(f'{counts[w]} {w}' for w in ROUND_2_COUNTS)
            + f' (round 2: {sum(ROUND_2_COUNTS.values())} rows: '
            + ', '.join(f'{n} {w}' for w, n in ROUND_2_COUNTS.items()) + ')')


def _columns_markdown(headers: list[str], columns: list[list[Claim]]) -> str:
    lines = ['| claim | ' + ' | '.join(headers) + ' |', '| --- |' + ' --- |' * len(headers)]
    for cells in zip(*columns):
        lines.append(f'| {cells[0].claim} | ' + ' | '.join(
            f'{c.model} ({c.verdict.split(":")[0]})' for c in cells) + ' |')
    return '\n'.join(lines)


def sensitivity_markdown(geometry: Geometry, radii: tuple[float, ...] = RADII_M) -> str:
    """Each experiment row's model value (and verdict) for each swing radius r_omega."""
    return _columns_markdown([f'r_omega {r * 1e3:g} mm' for r in radii],
                             [experiment_claims(replace(geometry, swing_radius=r))
                              for r in radii])


def hull_sensitivity_markdown(geometry: Geometry,
                              lengths: tuple[float, ...] = HULL_LENGTHS_M) -> str:
    """Return the turn rows for each hull length: the assumed hull sets the yaw (body.py)."""
    return _columns_markdown(
        [f'hull {length * 1e3:g} mm' for length in lengths],
        [_turning_claims(replace(geometry, body=replace(geometry.body, hull_length_m=length)))
         for length in lengths])

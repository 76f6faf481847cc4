"""flipper_model: the flipper model at the command line (degrees only here, labelled)."""

import argparse
import csv
import json
import math
from pathlib import Path
import sys

import numpy as np
import yaml

from flipper_control.hardware.errors import CalibrationError
from flipper_control.model import experiments as ex
from flipper_control.model.area import sub_areas, tip_gaps
from flipper_control.model.claims import (
    claims_markdown,
    claims_summary,
    experiment_claims,
    hull_sensitivity_markdown,
    PAPER_CFD_CURRENT_PA,
    PAPER_CFD_SPREAD_PA,
    paper_claims,
    PAPER_FLOW_CM,
    PAPER_RECOVERY_CM,
    PAPER_STATIC_CM,
    sensitivity_markdown,
)
from flipper_control.model.errors import ModelError
from flipper_control.model.evaluate import evaluate
from flipper_control.model.fit import (
    at_bounds,
    CONSTANTS,
    constants_markdown,
    DEFAULT_CONSTANTS,
    fit,
    overlay_document,
    PAPER_CONSTANTS,
    POSE_NOISE_M,
    runs_markdown,
)
from flipper_control.model.geometry import Geometry, load_geometry
from flipper_control.model.hydro import hydrodynamics, MAX_WATER_SPEED_M_S, swing_speed
from flipper_control.model.kinematics import servo_from_spread, sub_spread_angles
from flipper_control.model.membrane import design_stretch, elongations, initial_length_curve
from flipper_control.model.runs import paper_runs, read_table, read_track
from flipper_control.model.stroke import FLIPPER_TYPES, predict_swim, stroke_series, StrokeParams
from flipper_control.robot.description import robot_urdf
from flipper_control.robot.errors import DescriptionError
from flipper_control.tools import EXIT_INTERRUPTED

MAX_COMPARE_STROKES = 1000   # about a second per flipper type; more only waits
EVAL_UNITS = {
    'servo_angle': 'rad', 'spread_angle': 'rad', 'toe_angles': 'rad', 'sub_areas': 'm^2',
    'area': 'm^2', 'tip_gaps': 'm', 'membrane_tension': 'N', 'servo_torque_required': 'N*m',
    'servo_torque_margin': '-', 'swing_speed': 'm/s', 'thrust': 'N', 'drag': 'N',
    'reynolds': '-',
}


def _eval(geometry: Geometry, args: argparse.Namespace) -> None:
    top = math.degrees(geometry.servo_max)
    if not 0.0 <= args.servo_deg <= top:  # NaN fails this too
        raise ModelError(f'--servo-deg {args.servo_deg:g} is outside [0, {top:g}] deg')
    point = evaluate(geometry, math.radians(args.servo_deg), args.omega, args.va).as_dict()
    if args.json:
        print(json.dumps(point, indent=2))
        return
    print(f'flipper model at servo {args.servo_deg:g} deg, omega {args.omega:g} rad/s, '
          f'Va {args.va:g} m/s (force form: {geometry.water.force_form})')
    for name, value in point.items():
        shown = ', '.join(f'{v:.6g}' for v in value) if isinstance(value, list) else f'{value:.6g}'
        print(f'  {name:<24} {shown:>44}  {EVAL_UNITS[name]}')
    print(f'  {"spread_angle (deg)":<24} {math.degrees(point["spread_angle"]):>44.4g}  deg')


def _write_csv(path: Path, header: list[str], columns: list[np.ndarray]) -> None:
    with path.open('w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(np.column_stack(columns).tolist())


# Line styles and markers that keep coinciding curves (S1 = S4, S2 = S3) apart.
STYLES = [{'ls': '-', 'marker': None}, {'ls': '--', 'marker': 'o', 'markevery': 9},
          {'ls': '-.', 'marker': 's', 'markevery': (4, 9)}, {'ls': ':', 'marker': '^',
                                                             'markevery': 9, 'lw': 2.2},
          {'ls': '--', 'marker': 'x', 'markevery': (2, 9)}, {'ls': '-.', 'marker': 'v',
                                                             'markevery': (6, 9)}]


def _figure():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt, *plt.subplots(figsize=(6.4, 4.2))


def _save(plt, figure, axes, path: Path, xlabel: str, ylabel: str, title: str) -> str:
    axes.set(xlabel=xlabel, ylabel=ylabel, title=title)
    axes.grid(True, alpha=0.3)
    axes.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path.name


def _plot(path: Path, x: np.ndarray, series: dict, xlabel: str, ylabel: str, title: str) -> str:
    plt, figure, axes = _figure()
    for (label, y), style in zip(series.items(), STYLES * 3):
        axes.plot(x, y, label=label, **style)
    return _save(plt, figure, axes, path, xlabel, ylabel, title)


def _bars(path: Path, labels: list[str], series: dict, ylabel: str, title: str) -> str:
    """Draw grouped bars: one group per label, one bar per series."""
    plt, figure, axes = _figure()
    width = 0.8 / len(series)
    for k, (name, values) in enumerate(series.items()):
        axes.bar(np.arange(len(labels)) + (k - (len(series) - 1) / 2) * width, values, width,
                 label=name)
    axes.set_xticks(np.arange(len(labels)), labels, fontsize=7, rotation=15)
    axes.axhline(0.0, color='black', lw=0.6)
    return _save(plt, figure, axes, path, '', ylabel, title)


def _curves(geometry: Geometry, args: argparse.Namespace) -> None:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    servo_deg = np.linspace(0.0, math.degrees(geometry.servo_max), 91)
    servo = np.radians(servo_deg)
    areas_cm2 = sub_areas(geometry, servo) * 1e4
    gaps_mm = tip_gaps(geometry, servo) * 1e3
    spreads_deg = np.degrees(sub_spread_angles(geometry, servo))
    total_cm2 = areas_cm2.sum(axis=1)
    names = ['S1 (a-b)', 'S2 (b-c)', 'S3 (c-e)', 'S4 (e-f)']
    _write_csv(out / 'fig10_area_spread_gaps.csv',
               ['servo_deg', 'total_spread_deg', 'area_cm2'] + [f'sub_area_{i}_cm2' for i in
               range(1, 5)] + [f'sub_spread_{i}_deg' for i in range(1, 5)]
               + [f'tip_gap_{i}_mm' for i in range(1, 5)],
               [servo_deg, 2 * servo_deg, total_cm2, areas_cm2, spreads_deg, gaps_mm])
    _plot(out / 'fig10a_area.png', servo_deg, {'total SJ': total_cm2} | dict(
        zip(names, areas_cm2.T)), 'servo angle (deg)', 'area (cm^2)', 'Spread area (fig. 10a)')
    _plot(out / 'fig10b_spread.png', servo_deg, {'total': 2 * servo_deg} | dict(
        zip(names, spreads_deg.T)), 'servo angle (deg)', 'spread angle (deg)',
        'Spread angles (fig. 10b)')
    _plot(out / 'fig10c_gaps.png', servo_deg, dict(zip(names, gaps_mm.T)), 'servo angle (deg)',
          'toe-tip gap (mm)', 'Toe-tip gaps (fig. 10c)')
    spread_deg = np.linspace(0.0, 180.0, 91)
    area = sub_areas(geometry, servo_from_spread(geometry, np.radians(spread_deg))).sum(axis=1)
    thrust = {f'omega {w} rad/s': hydrodynamics(geometry, area, w).thrust for w in (10, 20, 30)}
    _write_csv(out / 'fig14a_thrust.csv', ['spread_deg'] + [f'thrust_{w}_N' for w in (10, 20, 30)],
               [spread_deg, *thrust.values()])
    _plot(out / 'fig14a_thrust.png', spread_deg, thrust, 'total spread (deg)', 'thrust FM (N)',
          f'Thrust vs spread, Va = 0 (fig. 14a, {geometry.water.force_form} form)')
    va = np.linspace(0.0, 1.5 * float(swing_speed(geometry, 30.0)), 121)
    cases = [(w, s) for w in (10, 30) for s in (60, 120, 180)]
    drag = {f'omega {w} rad/s, spread {s} deg': hydrodynamics(
        geometry, sub_areas(geometry, math.radians(s) / 2).sum(), w, va).drag for w, s in cases}
    _write_csv(out / 'fig14b_drag.csv',
               ['va_m_s'] + [f'drag_{w}_rad_s_spread_{s}_N' for w, s in cases],
               [va, *drag.values()])
    _plot(out / 'fig14b_drag.png', va, drag, 'water velocity Va (m/s)', 'drag Fd (N)',
          f'Drag vs water velocity (fig. 14b, {geometry.water.flow_form} form)')
    print(f'wrote 4 CSV and 5 PNG files to {out}')


def _compare(geometry: Geometry, args: argparse.Namespace) -> None:
    spread = math.radians(args.spread_deg)
    params = StrokeParams(spread, spread, math.radians(args.closed_deg), args.amplitude,
                          args.omega, args.recover, args.glide)
    va = args.va
    if not 0.0 <= va <= MAX_WATER_SPEED_M_S:   # NaN fails this too
        raise ModelError(f'--va {va:g} must be within [0, {MAX_WATER_SPEED_M_S:g}] m/s')
    if not 1 <= args.strokes <= MAX_COMPARE_STROKES:
        raise ModelError(f'--strokes {args.strokes} must be within [1, {MAX_COMPARE_STROKES}]')
    params.validated()   # before the header: a bad value is the only line
    print(f'flipper types over {args.strokes} strokes: spread {args.spread_deg:g} deg, '
          f'omega {args.omega:g} rad/s, recover {args.recover:g} rad/s, Va {va:g} m/s '
          f'({geometry.water.flow_form} form)')
    print(f'  {"type":<16} {"impulse (N*s)":>14} {"distance (m)":>13} {"per stroke (m)":>15} '
          f'{"mean area (cm^2)":>17}')
    for flipper_type in FLIPPER_TYPES:
        prediction = predict_swim(geometry, params, args.strokes, flipper_type, va)
        area = stroke_series(geometry, params, flipper_type, va).area.mean() * 1e4
        print(f'  {flipper_type:<16} {prediction.impulse_per_stroke:>14.5f} '
              f'{prediction.distance:>13.4f} {prediction.distance_last_stroke:>15.4f} '
              f'{area:>17.2f}')


def _membrane(geometry: Geometry, args: argparse.Namespace) -> None:
    stretch = design_stretch(geometry)
    max_elongation = elongations(geometry, geometry.servo_max)
    print('appendix-3 design: initial membrane length for the design end force')
    print(f'  {"sub-flipper":<12} {"force (N)":>9} {"stretch":>8} {"max elong. (mm)":>16} '
          f'{"initial len. (mm)":>18} {"slope (-)":>9}')
    for i, name in enumerate(['1 (a-b)', '2 (b-c)', '3 (c-e)', '4 (e-f)']):
        print(f'  {name:<12} {geometry.membrane.design_end_force_n[i]:>9.2f} {stretch[i]:>8.3f} '
              f'{max_elongation[i] * 1e3:>16.2f} '
              f'{max_elongation[i] / (stretch[i] - 1) * 1e3:>18.2f} {1 / (stretch[i] - 1):>9.4f}')
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        elongation = np.linspace(0.0, max_elongation.max(), 101)
        lengths = initial_length_curve(geometry, elongation) * 1e3
        _write_csv(out / 'membrane_design.csv', ['elongation_mm'] + [
            f'initial_length_{i}_mm' for i in range(1, 5)], [elongation * 1e3, lengths])
        _plot(out / 'membrane_design.png', elongation * 1e3, {
            f'sub-flipper {i + 1}': lengths[:, i] for i in range(4)}, 'elongation (mm)',
            'initial length (mm)', 'Initial membrane length (appendix 3)')
        print(f'wrote membrane_design.csv and membrane_design.png to {out}')


def _claims(geometry: Geometry, args: argparse.Namespace) -> None:
    claims = paper_claims(geometry)
    print(claims_markdown(claims))
    print(f'\n{claims_summary(claims)}')


def _experiment_plots(geometry: Geometry, out: Path) -> list[str]:
    """One PNG per experiment group of section 6 and appendix 4; returns the file names."""
    omegas = [f'{w:g} rad/s' for w in ex.SWING_RATES]
    static = ex.static_water(geometry) * 100
    written = [_bars(out / 'static_water.png', omegas, {f'{s:g} deg': row for s, row in zip(
        ex.STATIC_SPREADS_DEG, static)}, f'distance after {ex.SWIM_STROKES} strokes (cm)',
        f'Static water (section 6.1); paper: {PAPER_STATIC_CM:g} cm at 155 deg, 20 rad/s')]
    written.append(_bars(out / 'turning.png', [f'{a:g} / {b:g} deg' for a, b in ex.TURNS_DEG],
          {'model': np.degrees(ex.turning(geometry))}, 'heading change (deg, + left)',
          f'Turning at {ex.TURN_RATE:g} rad/s (section 6.1)'))
    types = ex.flipper_types(geometry)
    written.append(_bars(out / 'flipper_types.png', omegas, {
        k: v * 100 for k, v in types.items()}, f'distance after {ex.SWIM_STROKES} strokes (cm)',
        'Flipper types at 35 deg (6.2)'))
    model = ex.flowing_water(geometry) | ex.recovery_cases(geometry)
    paper = PAPER_FLOW_CM | PAPER_RECOVERY_CM
    written.append(_bars(out / 'flowing_water.png', list(model), {
        'paper': [paper[case] for case in model], 'model': [v * 100 for v in model.values()]},
        'distance (cm)', f'Flowing water (6.3), {geometry.water.flow_form} form'))
    return written + _experiment_cfd_plots(geometry, out)


def _experiment_cfd_plots(geometry: Geometry, out: Path) -> list[str]:
    return [_plot(out / 'cfd_spread.png', np.array(ex.CFD_SPREADS_DEG), {
        'paper CFD (back - front)': PAPER_CFD_SPREAD_PA, 'model': ex.cfd_spread_sweep(geometry)},
        'total spread (deg)', 'pressure difference (Pa)', 'CFD, 10 rad/s (appendix 4)'),
            _plot(out / 'cfd_current.png', np.array(ex.CFD_SWEEP_VA), {
        'paper CFD (back - front)': PAPER_CFD_CURRENT_PA,
        'model': ex.cfd_current_sweep(geometry)}, 'water velocity Va (m/s)',
        'pressure difference (Pa)',
        f'CFD, 100 deg, UM {ex.CFD_SWEEP_UM:g} m/s ({geometry.water.flow_form} form)')]


def _experiments(geometry: Geometry, args: argparse.Namespace) -> None:
    print(claims_markdown(experiment_claims(geometry)))
    if args.sensitivity:
        print()
        print(sensitivity_markdown(geometry))
        print()
        print(hull_sensitivity_markdown(geometry))
    if args.out:
        out = Path(args.out)
        try:
            out.mkdir(parents=True, exist_ok=True)
            names = _experiment_plots(geometry, out)
        except OSError as error:
            raise ModelError(f'cannot write to {args.out}: {error.strerror}') from error
        print(f'wrote {", ".join(names)} to {out}')


def _urdf(geometry: Geometry, args: argparse.Namespace) -> None:
    try:
        text = robot_urdf(geometry)
    except (DescriptionError, CalibrationError) as error:
        raise ModelError(str(error)) from error
    if args.out:
        try:
            Path(args.out).write_text(text)
        except OSError as error:
            raise ModelError(f'cannot write {args.out}: {error.strerror}') from error
        print(f'wrote {args.out}')
    else:
        print(text, end='')


TABLE_SUFFIXES = ('.yaml', '.yml')


def _fit_runs(geometry: Geometry, args: argparse.Namespace) -> list:
    """Every run named: YAML tables, bags (a file or a rosbag2 folder), the paper's table."""
    runs = []
    for source in args.runs:
        runs += (read_table(source) if Path(source).suffix in TABLE_SUFFIXES
                 else [read_track(source, geometry, args.pose_topic)])
    if args.paper:
        runs += paper_runs(geometry)
    if not runs:
        raise ModelError('fit needs runs: bags, YAML tables of measured runs, or --paper')
    names = [run.name for run in runs]
    if twice := sorted({name for name in names if names.count(name) > 1}):
        raise ModelError(f'two runs are named {twice[0]!r}: give each run its own name')
    return runs


def _fit_constants(args: argparse.Namespace) -> tuple[str, ...]:
    if args.constants:
        return tuple(name.strip() for name in args.constants.split(','))
    return PAPER_CONSTANTS if args.paper and not args.runs else DEFAULT_CONSTANTS


def _fit(geometry: Geometry, args: argparse.Namespace) -> None:
    if not (math.isfinite(args.noise_m) and 0.0 < args.noise_m <= 1.0):
        raise ModelError(f'--noise-m must be in (0, 1] m, got {args.noise_m:g}')
    runs, names = _fit_runs(geometry, args), _fit_constants(args)
    result = fit(geometry, runs, names, args.noise_m)
    print(f'fit of {len(names)} constants to {len(runs)} runs '
          f'({result.evaluations} model evaluations)\n')
    print(constants_markdown(result))
    for name in at_bounds(result):
        print(f'\n{name} ended at its bound: these runs push it past what is physical')
    print()
    print(runs_markdown(result, runs))
    if args.out:
        _write_overlay(Path(args.out), overlay_document(result, [run.name for run in runs]),
                       args.geometry)


def _write_overlay(path: Path, document: dict, geometry_file: str | None) -> None:
    header = ('# Fitted constants (flipper_model fit); load with geometry_overlay:=PATH.\n'
              '# "fit" records where they came from; the geometry loader skips it.\n')
    try:
        path.write_text(header + yaml.safe_dump(document, sort_keys=False))
    except OSError as error:
        raise ModelError(f'cannot write {path}: {error.strerror}') from error
    load_geometry(geometry_file, path)   # the loaders' own check, before anyone uses it
    print(f'\nwrote {path}')


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser (also used by the docs test)."""
    parser = argparse.ArgumentParser(prog='flipper_model', description=__doc__)
    parser.add_argument('--geometry', help='geometry YAML (default config/flipper_geometry.yaml)')
    sub = parser.add_subparsers(dest='command', required=True)
    ev = sub.add_parser('eval', help='every quantity at one operating point')
    ev.add_argument('--servo-deg', type=float, required=True, help='servo angle (deg)')
    ev.add_argument('--omega', type=float, default=20.0, help='swing rate (rad/s)')
    ev.add_argument('--va', type=float, default=0.0, help='water velocity (m/s)')
    ev.add_argument('--json', action='store_true', help='JSON in SI units')
    ev.set_defaults(run=_eval)
    cu = sub.add_parser('curves', help='figure-10 and figure-14 equivalents as CSV and PNG')
    cu.add_argument('--out', required=True, help='output folder')
    cu.set_defaults(run=_curves)
    co = sub.add_parser('compare', help='the four flipper types over a stroke')
    co.add_argument('--omega', type=float, default=20.0, help='push swing rate (rad/s)')
    co.add_argument('--spread-deg', type=float, default=35.0, help='push spread (deg)')
    co.add_argument('--closed-deg', type=float, default=0.0, help='closed spread (deg)')
    co.add_argument('--recover', type=float, default=2.0, help='recover swing rate (rad/s)')
    co.add_argument('--amplitude', type=float, default=0.8, help='swing amplitude (rad)')
    co.add_argument('--glide', type=float, default=0.3, help='glide duration (s)')
    co.add_argument('--strokes', type=int, default=5, help='strokes from rest')
    co.add_argument('--va', type=float, default=0.0,
                    help='current against the robot (m/s, toward -x; 0 = still water)')
    co.set_defaults(run=_compare)
    me = sub.add_parser('membrane', help='the appendix-3 design table (and plot with --out)')
    me.add_argument('--out', help='folder for the CSV and PNG')
    me.set_defaults(run=_membrane)
    cl = sub.add_parser('claims', help='the docs/model.md table of paper claims')
    cl.set_defaults(run=_claims)
    xp = sub.add_parser('experiments', help='every experiment of the paper on the model, '
                        "the paper's values beside (and a PNG per group with --out)")
    xp.add_argument('--out', help='folder for the PNGs')
    xp.add_argument('--sensitivity', action='store_true',
                    help='also each row at several swing radii r_omega')
    xp.set_defaults(run=_experiments)
    ur = sub.add_parser('urdf', help='the robot description for this geometry (the source of '
                        'urdf/flipper_robot.urdf)')
    ur.add_argument('--out', help='write it here instead of printing it')
    ur.set_defaults(run=_urdf)
    fi = sub.add_parser('fit', help='fit uncertain constants to measured runs, with intervals, '
                        'and write a geometry overlay')
    fi.add_argument('runs', nargs='*', help='bags (an .mcap or a rosbag2 folder) with a pose '
                    'source, and YAML tables of measured runs (.yaml)')
    fi.add_argument('--paper', action='store_true',
                    help="add the paper's section-6 distances as runs")
    fi.add_argument('--constants', help='comma-separated constants to fit (default '
                    f'{",".join(DEFAULT_CONSTANTS)}; with --paper alone '
                    f'{",".join(PAPER_CONSTANTS)}); known: {", ".join(CONSTANTS)}')
    fi.add_argument('--pose-topic', help="a bag's pose topic, if it has several")
    fi.add_argument('--noise-m', type=float, default=POSE_NOISE_M,
                    help='measurement noise floor of a pose or distance (m)')
    fi.add_argument('--out', help='write the overlay YAML of the fitted constants here')
    fi.set_defaults(run=_fit)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; a bad input is one line on stderr and exit code 2."""
    args = build_parser().parse_args(argv)
    try:
        geometry = load_geometry(args.geometry)
        args.run(geometry, args)
    except ModelError as error:
        print(f'flipper_model: error: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('flipper_model: interrupted', file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""flipper_model as a user runs it: exit codes and outputs.

Through main(argv) in this process; the installed executable itself in the last two tests.
"""

import csv
import json
import shutil
import subprocess

import pytest
from ros_helpers import run_main

pytestmark = [pytest.mark.system, pytest.mark.beside]


def run(*args: str) -> subprocess.CompletedProcess:
    from flipper_control.tools.model_cli import main

    return run_main(main, *args)


def test_the_executable_exits_2_with_one_line_on_a_bad_value():
    executable = shutil.which('flipper_model')
    assert executable, 'flipper_model is not on PATH (source scripts/env.sh)'
    result = subprocess.run([executable, 'eval', '--servo-deg', 'nan'], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 2 and result.stderr.count('\n') == 1, result.stderr
    assert '--servo-deg' in result.stderr and result.stdout == ''


def test_eval_json_gives_si_fields():
    result = run('eval', '--servo-deg', '90', '--omega', '20', '--json')
    assert result.returncode == 0, result.stderr
    point = json.loads(result.stdout)
    assert point['spread_angle'] == pytest.approx(3.14159, abs=1e-4)
    assert 0.005 < point['area'] < 0.02  # m^2
    assert len(point['sub_areas']) == 4 and point['thrust'] > 0


def test_eval_table_is_labelled():
    result = run('eval', '--servo-deg', '45')
    assert result.returncode == 0
    assert 'area' in result.stdout and 'm^2' in result.stdout and 'N*m' in result.stdout


@pytest.mark.parametrize('value', ['95', 'nan', '-1'])
def test_bad_servo_angle_is_one_line_and_exit_2(value):
    result = run('eval', '--servo-deg', value)
    assert result.returncode == 2
    assert result.stderr.count('\n') == 1 and '--servo-deg' in result.stderr


def test_curves_write_csv_and_png(tmp_path):
    result = run('curves', '--out', str(tmp_path))
    assert result.returncode == 0, result.stderr
    for name in ('fig10a_area.png', 'fig10b_spread.png', 'fig10c_gaps.png', 'fig14a_thrust.png',
                 'fig14b_drag.png'):
        assert (tmp_path / name).read_bytes()[:4] == b'\x89PNG'
    rows = list(csv.DictReader((tmp_path / 'fig10_area_spread_gaps.csv').open()))
    assert float(rows[-1]['total_spread_deg']) == pytest.approx(180.0)
    assert float(rows[0]['area_cm2']) == pytest.approx(0.0, abs=1e-9)


def test_compare_and_membrane_print_tables(tmp_path):
    compare = run('compare', '--omega', '20', '--spread-deg', '35')
    assert compare.returncode == 0
    for name in ('active', 'fixed', 'passive_folding', 'passive_spring'):
        assert name in compare.stdout
    membrane = run('membrane', '--out', str(tmp_path))
    assert membrane.returncode == 0 and '1 (a-b)' in membrane.stdout
    assert (tmp_path / 'membrane_design.png').is_file()


def test_bad_geometry_file_is_one_line(tmp_path):
    bad = tmp_path / 'g.yaml'
    bad.write_text('just a string')
    result = run('--geometry', str(bad), 'eval', '--servo-deg', '10')
    assert result.returncode == 2 and str(bad) in result.stderr


def test_experiments_print_the_documented_rows_and_draw_each_group(tmp_path):
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / 'docs' / 'model.md').read_text()
    result = run('experiments', '--out', str(tmp_path), '--sensitivity')
    assert result.returncode == 0, result.stderr
    rows = [line for line in result.stdout.splitlines() if line.startswith('| ')]
    assert len(rows) > 60 and all(row in doc for row in rows)
    assert any('r_omega 90 mm' in row for row in rows)
    for name in ('static_water', 'turning', 'flipper_types', 'flowing_water', 'cfd_spread',
                 'cfd_current'):
        assert (tmp_path / f'{name}.png').read_bytes()[:4] == b'\x89PNG'


def test_experiments_into_a_file_is_one_line(tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('')
    result = run('experiments', '--out', str(blocker / 'plots'))
    assert result.returncode == 2 and result.stderr.count('\n') == 1


def test_compare_takes_the_current():
    def distances(*extra: str) -> dict[str, float]:
        result = run('compare', '--omega', '15', '--spread-deg', '45', *extra)
        assert result.returncode == 0, result.stderr
        return {line.split()[0]: float(line.split()[2]) for line in result.stdout.splitlines()
                if line.split() and line.split()[0] in ('active', 'fixed')}
    still, flowing = distances(), distances('--va', '0.3')
    assert flowing['active'] < still['active']
    assert 'Va 0.3 m/s' in run('compare', '--va', '0.3').stdout


@pytest.mark.parametrize('value', ['nan', '-1', '25'])
def test_a_bad_current_is_one_line_and_exit_2(value):
    result = run('compare', '--va', value)
    assert result.returncode == 2 and result.stderr.count('\n') == 1 and '--va' in result.stderr


@pytest.mark.parametrize(('args', 'named'), [
    (('--strokes', '0'), '--strokes'), (('--strokes', '100000000'), '--strokes'),
    (('--spread-deg', 'nan'), 'left_spread'), (('--recover', '0'), 'recover_velocity')])
def test_a_bad_comparison_is_one_line_and_no_table(args, named):
    result = run('compare', *args)
    assert result.returncode == 2 and result.stdout == '' and named in result.stderr


def test_figure_14b_has_the_30_rad_s_curves_and_10b_tells_its_pairs_apart(tmp_path):
    from flipper_control.tools.model_cli import STYLES

    assert run('curves', '--out', str(tmp_path)).returncode == 0
    header = (tmp_path / 'fig14b_drag.csv').read_text().splitlines()[0].split(',')
    assert sum('drag_30_rad_s' in name for name in header) == 3
    # fig. 10(b): total, S1..S4 where S1 = S4 and S2 = S3 coincide: each curve its own look
    looks = [(s['ls'], s['marker'], str(s.get('markevery'))) for s in STYLES[:5]]
    assert len(set(looks)) == 5


def test_ctrl_c_during_the_experiments_is_one_line_and_exit_130():
    import os
    import signal

    process = subprocess.Popen(
        [shutil.which('flipper_model'), 'experiments', '--sensitivity'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ, PYTHONUNBUFFERED='1'),
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    for line in process.stdout:     # the first table done: the sensitivity swims are running
        if line.startswith('| 6.3 | glide + recovery') and 'kept open, Va' in line:
            break
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=30)
    assert process.returncode == 130 and err == 'flipper_model: interrupted\n'

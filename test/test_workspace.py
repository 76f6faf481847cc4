"""A standard colcon workspace with the repository under src/ builds both packages.

With the one command docs/deployment.md gives.
"""

import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.system, pytest.mark.timeout(600)]

ROOT = Path(__file__).resolve().parents[1]
# The interface package is a subfolder of the flipper_control package, and colcon does not
# look inside a package: the workspace command names it (docs/deployment.md).
BASE_PATHS = ['--base-paths', 'src', 'src/flipper_control/flipper_interfaces_msgs']
NOT_SOURCE = {'.git', '.venv', 'build', 'install', 'log', 'runs', '__pycache__'}


def _copy_repository(destination: Path) -> None:
    def ignore(folder: str, names: list[str]) -> set[str]:
        return {n for n in names if n in NOT_SOURCE or n.endswith('.pyc')}
    shutil.copytree(ROOT, destination, ignore=ignore, symlinks=True)


def _colcon(workspace: Path, *args: str) -> subprocess.CompletedProcess:
    venv = Path(sys.prefix)
    env = {**os.environ, 'CMAKE_PREFIX_PATH': str(venv), 'AMENT_PREFIX_PATH': str(venv)}
    env.pop('COLCON_PREFIX_PATH', None)   # nothing from this checkout's own install tree
    return subprocess.run([shutil.which('colcon'), '--log-base', str(workspace / 'log'), *args],
                          cwd=workspace, env=env, capture_output=True, text=True, timeout=540)


def test_a_workspace_with_the_repository_under_src_lists_and_builds_both_packages(tmp_path):
    workspace = tmp_path / 'ws'
    _copy_repository(workspace / 'src' / 'flipper_control')
    alone = _colcon(workspace, 'list', '--names-only', '--base-paths', 'src')
    assert alone.stdout.split() == ['flipper_control']   # why BASE_PATHS names the subfolder
    listed = _colcon(workspace, 'list', '--names-only', *BASE_PATHS)
    assert sorted(listed.stdout.split()) == ['flipper_control', 'flipper_interfaces_msgs']
    # The Python3_EXECUTABLE hint is for these PyPI wheels only; a ROS install finds Python.
    built = _colcon(workspace, 'build', *BASE_PATHS, '--event-handlers', 'console_cohesion-',
                    '--cmake-args', '-DBUILD_TESTING=OFF',
                    f'-DPython3_EXECUTABLE={sys.executable}')
    assert built.returncode == 0, built.stdout[-3000:] + built.stderr[-3000:]
    install = workspace / 'install'
    assert (install / 'flipper_interfaces_msgs' / 'share' / 'flipper_interfaces_msgs' / 'msg'
            / 'FlipperCommand.msg').exists()
    share = install / 'flipper_control' / 'share' / 'flipper_control'
    for name in ('package.xml', 'LICENSE', 'CHANGELOG.rst', 'launch/flipper.launch.py',
                 'config/flipper_params.yaml'):
        assert (share / name).exists(), name
    assert os.access(install / 'flipper_control' / 'lib' / 'flipper_control' / 'servo_driver',
                     os.X_OK)

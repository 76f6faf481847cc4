"""A standard colcon workspace with the repository under src/ builds both packages.

With the one command docs/deployment.md gives. The build starts when the session's tests are
collected (start_in_background) and runs at nice 19 beside them; the test takes its result.
"""

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile

from process_guard import BACKGROUND_ENV
import pytest

pytestmark = [pytest.mark.system, pytest.mark.beside, pytest.mark.timeout(600)]

ROOT = Path(__file__).resolve().parents[1]
# The interface package is a subfolder of the flipper_control package, and colcon does not
# look inside a package: the workspace command names it (docs/deployment.md).
BASE_PATHS = ['--base-paths', 'src', 'src/flipper_control/flipper_interfaces_msgs']
BUILD_TIMEOUT_S = 540   # nice 19 on a machine the other tests load: 100 s alone
NOT_SOURCE = {'.git', '.venv', 'build', 'install', 'log', 'runs', '__pycache__'}


def _copy_repository(destination: Path) -> None:
    def ignore(folder: str, names: list[str]) -> set[str]:
        return {n for n in names if n in NOT_SOURCE or n.endswith('.pyc')}
    shutil.copytree(ROOT, destination, ignore=ignore, symlinks=True)


def _colcon_env() -> dict[str, str]:
    venv = Path(sys.prefix)
    env = {**os.environ, 'CMAKE_PREFIX_PATH': str(venv), 'AMENT_PREFIX_PATH': str(venv),
           BACKGROUND_ENV: '1'}
    env.pop('COLCON_PREFIX_PATH', None)   # nothing from this checkout's own install tree
    return env


def _colcon(workspace: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([shutil.which('colcon'), '--log-base', str(workspace / 'log'), *args],
                          cwd=workspace, env=_colcon_env(), capture_output=True, text=True,
                          timeout=540)


_build: dict = {}


def start_in_background() -> None:
    """Copy the repository into a workspace and start its build (nice 19) at session start.

    The build takes about 100 s of one core; it runs while the other tests do.
    """
    workspace = Path(tempfile.mkdtemp(prefix='flipper_ws_')) / 'ws'
    _copy_repository(workspace / 'src' / 'flipper_control')
    log = tempfile.TemporaryFile(mode='w+')
    # The Python3_EXECUTABLE hint is for these PyPI wheels only; a ROS install finds Python.
    process = subprocess.Popen(
        ['nice', '-n', '19', shutil.which('colcon'), '--log-base', str(workspace / 'log'),
         'build', *BASE_PATHS, '--event-handlers', 'console_cohesion-', '--cmake-args',
         '-DBUILD_TESTING=OFF', f'-DPython3_EXECUTABLE={sys.executable}'],
        cwd=workspace, env=_colcon_env(), stdout=log, stderr=subprocess.STDOUT,
        start_new_session=True)
    _build.update(workspace=workspace, process=process, log=log)


@pytest.fixture
def built_workspace():
    """Return the background build's workspace once its build ended; remove it after."""
    if not _build:   # run alone, e.g. by -k: start it now
        start_in_background()
    process = _build['process']
    try:
        process.wait(BUILD_TIMEOUT_S)
    finally:
        if process.poll() is None:   # colcon and its cmake, make and compilers
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    _build['log'].seek(0)
    yield _build['workspace'], process.returncode, _build['log'].read()
    _build['log'].close()
    shutil.rmtree(_build['workspace'].parent, ignore_errors=True)


def test_a_workspace_with_the_repository_under_src_lists_and_builds_both_packages(
        built_workspace):
    workspace, code, output = built_workspace
    alone = _colcon(workspace, 'list', '--names-only', '--base-paths', 'src')
    assert alone.stdout.split() == ['flipper_control']   # why BASE_PATHS names the subfolder
    listed = _colcon(workspace, 'list', '--names-only', *BASE_PATHS)
    assert sorted(listed.stdout.split()) == ['flipper_control', 'flipper_interfaces_msgs']
    assert code == 0, output[-6000:]
    install = workspace / 'install'
    assert (install / 'flipper_interfaces_msgs' / 'share' / 'flipper_interfaces_msgs' / 'msg'
            / 'FlipperCommand.msg').exists()
    share = install / 'flipper_control' / 'share' / 'flipper_control'
    for name in ('package.xml', 'LICENSE', 'CHANGELOG.rst', 'launch/flipper.launch.py',
                 'config/flipper_params.yaml'):
        assert (share / name).exists(), name
    assert os.access(install / 'flipper_control' / 'lib' / 'flipper_control' / 'servo_driver',
                     os.X_OK)

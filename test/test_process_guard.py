"""The suite's guard: a test that leaves a process running fails, named, and it is killed."""

import os
from pathlib import Path
import subprocess
import sys

from process_guard import SESSION_ENV
import pytest

pytestmark = [pytest.mark.system, pytest.mark.beside, pytest.mark.timeout(60)]

LEAKY_TESTS = """
import subprocess
import time

import pytest


def test_starts_a_sleeper_and_leaves_it():
    subprocess.Popen(['sleep', '300'])


def test_stops_what_it_starts():
    sleeper = subprocess.Popen(['sleep', '301'])
    sleeper.kill()
    sleeper.wait()   # a kill is delivered later: until then the sleeper still runs


@pytest.fixture(scope='module')
def service():
    process = subprocess.Popen(['sleep', '302'])
    yield process
    process.kill()
    process.wait()


def test_may_use_a_module_fixture_that_outlives_it(service):
    assert service.poll() is None


def test_and_so_may_the_next(service):
    assert service.poll() is None
"""


def _sleepers() -> list[str]:
    found = []
    for entry in Path('/proc').iterdir():
        try:
            cmdline = (entry / 'cmdline').read_bytes().replace(b'\\0', b' ').decode()
        except OSError:
            continue
        if cmdline.startswith('sleep 30') and (entry / 'stat').read_text().split()[2] != 'Z':
            found.append(cmdline.strip())
    return found


def test_a_leftover_process_fails_the_test_that_started_it_and_is_killed(tmp_path):
    (tmp_path / 'test_leaky.py').write_text(LEAKY_TESTS)
    env = {key: value for key, value in os.environ.items() if key != SESSION_ENV}
    result = subprocess.run(
        [sys.executable, '-m', 'pytest', '-p', 'process_guard', '-p', 'no:cacheprovider',
         '-q', str(tmp_path / 'test_leaky.py')], capture_output=True, text=True, timeout=50,
        cwd=tmp_path, env={**env, 'PYTHONPATH': str(Path(__file__).parent)})
    assert result.returncode == 1, result.stdout
    assert '4 passed, 1 error' in result.stdout, result.stdout
    assert 'ERROR test_leaky.py::test_starts_a_sleeper_and_leaves_it' in result.stdout
    assert 'processes left running (killed now): pid ' in result.stdout, result.stdout
    assert 'started in test_leaky.py::test_starts_a_sleeper_and_leaves_it: sleep 300' \
        in result.stdout
    assert _sleepers() == []

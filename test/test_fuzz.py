"""The fuzz harness (bench/fuzz.py), a short run: every surface, no failure.

The bench run (10,000 cases a surface) is recorded in docs/reliability.md.
"""

from pathlib import Path
import sys

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'bench'))
import fuzz  # noqa: E402

UNIT_SURFACES = ['yaml_calibration', 'yaml_gaits', 'yaml_geometry', 'reply_parser', 'gait_core']
INSTALL_SURFACES = ['bag_bytes', 'full_disk']   # real message types: the built interfaces
# The dying-client surface is the bench's (docs/reliability.md): 15 s of flipperctl
# processes per 2 cases is more than the suite's time can spare. Its stall after a SIGKILL
# (2 of 7 suite runs) went with shared memory (dds.py): 0 in 50 bench cases since, 20 of
# them beside test_swim. test_goal_client.py keeps the SIGKILL of a swimming client here.
BENCH_ONLY = ['swim_client_dies']
ROS = [name for name in fuzz.ALL_SURFACES
       if name not in UNIT_SURFACES + INSTALL_SURFACES + BENCH_ONLY]


@pytest.mark.parametrize('surface', [
    *(pytest.param(name, marks=pytest.mark.unit) for name in UNIT_SURFACES),
    *(pytest.param(name, marks=pytest.mark.install) for name in INSTALL_SURFACES)])
def test_a_plain_surface_survives_hostile_input(surface):
    [outcome] = fuzz.run([surface], cases=40, ros_cases=0)   # the bench runs 10,000
    assert outcome.cases >= 35 and not outcome.failures, outcome.failures
    assert outcome.rejected > 0   # the cases reached the validation, not only the happy path


@pytest.mark.system
@pytest.mark.timeout(600)
def test_every_ros_surface_survives_hostile_input_on_the_node_set():
    outcomes = fuzz.run(ROS, cases=0, ros_cases=4)   # the bench: docs/reliability.md
    assert [o.surface for o in outcomes] == ROS
    failures = [f'{o.surface}: {f}' for o in outcomes for f in o.failures]
    assert not failures, '\n'.join(failures)
    assert all(o.cases >= 4 for o in outcomes)

"""The colcon install tree has the layout `ros2 run` and the ament index expect."""

import os
from pathlib import Path

import pytest
from ros_helpers import declared_executables

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / 'install'


@pytest.mark.install
def test_executables_are_in_lib_package():
    lib = INSTALL / 'flipper_control' / 'lib' / 'flipper_control'
    assert lib.is_dir()
    for name in declared_executables():
        assert os.access(lib / name, os.X_OK), f'{name} missing from {lib}'


@pytest.mark.unit
def test_the_node_list_that_takes_early_signals_matches_setup_py():
    from flipper_control.nodes import NODES
    nodes = {name for name, target in declared_executables().items()
             if target.startswith('flipper_control.nodes.')}
    assert set(NODES) == nodes


@pytest.mark.unit
@pytest.mark.parametrize(('argv0', 'ours'), [
    ('/ws/install/flipper_control/lib/flipper_control/gait_phase', True),
    ('/ws/install/flipper_control/lib/flipper_control/flipperctl', False),   # a tool
    ('/usr/bin/pytest', False),
])
def test_only_node_processes_take_sigint_from_their_first_import(argv0, ours):
    import signal
    import subprocess
    import sys
    probe = (f'import sys; sys.argv = [{argv0!r}]; import flipper_control.nodes, signal; '
             'print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)')
    # Python keeps an inherited SIG_IGN (a background job's, or a test's that ran before):
    # start the probe with the default disposition, as a terminal would.
    result = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                            timeout=30, preexec_fn=lambda: signal.signal(signal.SIGINT,
                                                                         signal.SIG_DFL))
    assert result.stdout.strip() == str(not ours), result.stderr


@pytest.mark.install
def test_package_share_and_index_marker():
    share = INSTALL / 'flipper_control' / 'share'
    assert (share / 'flipper_control' / 'package.xml').is_file()
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'flipper_control').is_file()
    configs = {p.name for p in (ROOT / 'config').iterdir()}   # YAML, udev rules, DDS profile
    assert configs <= {p.name for p in (share / 'flipper_control' / 'config').iterdir()}


@pytest.mark.install
def test_interface_package_installs_its_definitions():
    share = INSTALL / 'flipper_interfaces_msgs' / 'share' / 'flipper_interfaces_msgs'
    for kind in ('msg', 'srv', 'action'):
        sources = {p.name for p in (ROOT / 'flipper_interfaces_msgs' / kind).glob(f'*.{kind}')}
        assert sources, kind
        assert sources <= {p.name for p in (share / kind).glob(f'*.{kind}')}
    index = INSTALL / 'flipper_interfaces_msgs' / 'share' / 'ament_index' / 'resource_index'
    assert (index / 'rosidl_interfaces' / 'flipper_interfaces_msgs').is_file()


@pytest.mark.install
def test_ament_index_finds_both_packages():
    from ament_index_python.packages import get_package_share_directory

    for package in ('flipper_control', 'flipper_interfaces_msgs'):
        assert Path(get_package_share_directory(package)).is_relative_to(INSTALL)


@pytest.mark.install
def test_launch_file_and_params_file_are_installed():
    share = INSTALL / 'flipper_control' / 'share' / 'flipper_control'
    assert (share / 'launch' / 'flipper.launch.py').exists()
    assert (share / 'config' / 'flipper_params.yaml').exists()

"""launch/flipper.launch.py, checked without launch_ros (not installable here)."""

import ast
from pathlib import Path
import py_compile

import pytest
from ros_helpers import declared_executables

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / 'launch' / 'flipper.launch.py'


def _keyword_strings(name: str) -> list[str]:
    tree = ast.parse(LAUNCH.read_text())
    return [kw.value.value for node in ast.walk(tree) if isinstance(node, ast.Call)
            for kw in node.keywords if kw.arg == name and isinstance(kw.value, ast.Constant)]


def test_launch_file_compiles(tmp_path):
    py_compile.compile(str(LAUNCH), cfile=str(tmp_path / 'launch.pyc'), doraise=True)


def test_launch_file_names_existing_executables_and_bringup_set():
    executables = _keyword_strings('executable')
    assert set(executables) <= set(declared_executables())
    assert set(executables) == {'mock_hardware', 'servo_driver', 'gait_phase', 'estimator',
                                'foxglove_server'}


def test_launch_file_uses_the_installed_params_file_with_every_node_section():
    import yaml

    tree = ast.parse(LAUNCH.read_text())
    constants = {n.targets[0].id: n.value.value for n in tree.body if isinstance(n, ast.Assign)
                 and isinstance(n.value, ast.Constant)}
    params = ROOT / 'config' / constants['PARAMS_FILE']
    sections = yaml.safe_load(params.read_text())
    assert all(key.startswith('/**/') for key in sections)   # any namespace
    assert set(_keyword_strings('executable')) <= {key[len('/**/'):] for key in sections}


def _calls(name: str) -> list[ast.Call]:
    tree = ast.parse(LAUNCH.read_text())
    return [node for node in ast.walk(tree) if isinstance(node, ast.Call) and (
        getattr(node.func, 'id', None) == name or getattr(node.func, 'attr', None) == name)]


def test_launch_file_declares_the_arguments_users_set():
    declared = {call.args[0].value for call in _calls('DeclareLaunchArgument')}
    assert declared == {'namespace', 'port', 'params_file', 'use_sim_time', 'foxglove'}


def test_every_node_runs_in_the_namespace_argument_and_the_driver_is_a_lifecycle_node():
    nodes = _calls('Node') + _calls('LifecycleNode')
    assert len(nodes) == 5
    for call in nodes:
        namespace = next(kw.value for kw in call.keywords if kw.arg == 'namespace')
        assert ast.unparse(namespace) == 'namespace'
    (driver,) = _calls('LifecycleNode')
    assert ast.literal_eval(next(kw.value for kw in driver.keywords if kw.arg == 'executable')) \
        == 'servo_driver'
    transitions = {ast.unparse(call.args[1]) for call in _calls('_transition')}
    assert transitions == {'Transition.TRANSITION_CONFIGURE', 'Transition.TRANSITION_ACTIVATE'}

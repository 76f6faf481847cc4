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


# robot_state_publisher's parameters at its jazzy release (ros/robot_state_publisher 3.3.3,
# src/robot_state_publisher.cpp: declare_parameter), and every node's use_sim_time.
RSP_PARAMETERS = {'robot_description', 'publish_frequency', 'frame_prefix', 'ignore_timestamp',
                  'use_sim_time'}


def test_launch_file_names_existing_executables_and_bringup_set():
    executables = set(_keyword_strings('executable')) - {'robot_state_publisher'}
    assert executables <= set(declared_executables())
    assert executables == {'mock_hardware', 'servo_driver', 'gait_phase', 'estimator',
                           'state_publisher', 'recorder', 'foxglove_server',
                           'flipper_container'}


def test_robot_state_publisher_gets_only_parameters_it_declares():
    (call,) = [c for c in _calls('Node') if 'robot_state_publisher' in _keywords(c)]
    parameters = next(kw.value for kw in call.keywords if kw.arg == 'parameters')
    assert {ast.literal_eval(key) for key in parameters.elts[0].keys} <= RSP_PARAMETERS


def test_no_argument_is_pasted_into_an_expression():
    # PythonExpression(["'", port, "' == ''"]) broke on a port string with a quote in it.
    assert not _calls('PythonExpression')
    assert _calls('EqualsSubstitution')


def _keywords(call: ast.Call) -> set[str]:
    return {kw.value.value for kw in call.keywords if isinstance(kw.value, ast.Constant)}


def test_launch_file_uses_the_installed_params_file_with_every_node_section():
    import yaml

    tree = ast.parse(LAUNCH.read_text())
    constants = {n.targets[0].id: n.value.value for n in tree.body if isinstance(n, ast.Assign)
                 and isinstance(n.value, ast.Constant)}
    params = ROOT / 'config' / constants['PARAMS_FILE']
    sections = yaml.safe_load(params.read_text())
    assert all(key.startswith('/**/') for key in sections)   # any namespace
    # The recorder takes its own arguments; robot_state_publisher is not ours.
    assert set(_keyword_strings('executable')) - {'recorder', 'robot_state_publisher',
                                                  'flipper_container'} <= {
        key[len('/**/'):] for key in sections}


def _calls(name: str) -> list[ast.Call]:
    tree = ast.parse(LAUNCH.read_text())
    return [node for node in ast.walk(tree) if isinstance(node, ast.Call) and (
        getattr(node.func, 'id', None) == name or getattr(node.func, 'attr', None) == name)]


def test_launch_file_declares_the_arguments_users_set():
    declared = {call.args[0].value for call in _calls('DeclareLaunchArgument')}
    assert declared == {'namespace', 'port', 'params_file', 'use_sim_time', 'foxglove',
                        'state_publisher', 'record', 'bag', 'compose'}


def test_every_node_runs_in_the_namespace_argument_and_the_driver_is_a_lifecycle_node():
    nodes = _calls('Node') + _calls('LifecycleNode')
    assert len(nodes) == 10
    for call in nodes:
        namespace = next(kw.value for kw in call.keywords if kw.arg == 'namespace')
        assert ast.unparse(namespace) == 'namespace'
    (driver,) = _calls('LifecycleNode')
    assert ast.literal_eval(next(kw.value for kw in driver.keywords if kw.arg == 'executable')) \
        == 'servo_driver'
    transitions = {ast.unparse(call.args[1]) for call in _calls('_transition')}
    assert transitions == {'Transition.TRANSITION_CONFIGURE', 'Transition.TRANSITION_ACTIVATE'}


def test_the_consumers_share_a_container_when_recording_as_under_bringup():
    from flipper_control.tools.bringup import CONSUMERS

    containers = [c for c in _calls('Node') if 'flipper_container' in _keywords(c)]
    arguments = {ast.unparse(next(kw.value for kw in c.keywords if kw.arg == 'arguments'))
                 for c in containers}
    assert arguments == {'list(COMPOSED)', 'list(CONSUMERS)'} and CONSUMERS == (
        'estimator', 'recorder')
    conditions = {ast.unparse(next(kw.value for kw in c.keywords if kw.arg == 'condition'))
                  for c in [*containers, *(c for c in _calls('Node') if {'estimator', 'recorder'}
                                           & _keywords(c))]}
    # Exactly one of: the estimator alone, the consumers' container, the robot side's.
    assert conditions == {'composed', 'IfCondition(AndSubstitution(compose, record))',
                          'IfCondition(AndSubstitution(NotSubstitution(compose), record))',
                          'IfCondition(AndSubstitution(NotSubstitution(compose), '
                          'NotSubstitution(record)))'}

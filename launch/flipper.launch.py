"""Launch the flipper_control set on a full ROS 2 install (ros2 launch flipper_control ...).

Mirrors bringup: mock_hardware (unless port:=<a real Maestro>), servo_driver as a
LifecycleNode whose configure and activate transitions launch_ros drives (configure is
retried every second until the port answers, as bringup's autostart does), gait_phase,
estimator (the three in one flipper_container with compose:=true), a state publisher
(ours, or robot_state_publisher with our URDF: state_publisher:=robot_state_publisher),
the recorder on request (record:=true; in one flipper_container with the estimator, as
under bringup, unless compose:=true) and foxglove_server (unless foxglove:=false; on a
full install foxglove_bridge may serve instead), all under one namespace with one params
file (its /**/ keys apply under any namespace). Arguments are compared as substitutions,
never pasted into an expression, so any port string works.

  ros2 launch flipper_control flipper.launch.py namespace:=robot1 port:=/dev/ttyACM0
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    OpaqueFunction,
    RegisterEventHandler,
    TimerAction,
)
from launch.conditions import IfCondition, UnlessCondition
from launch.events import matches_action
from launch.substitutions import (
    AndSubstitution,
    EqualsSubstitution,
    LaunchConfiguration,
    NotSubstitution,
)
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from launch_ros.parameter_descriptions import ParameterValue
from lifecycle_msgs.msg import Transition

from flipper_control.hardware.pty_port import MOCK_LINK
from flipper_control.namespace import frame_id
from flipper_control.tools.bringup import COMPOSED, CONSUMERS
from launch import LaunchDescription

PACKAGE = 'flipper_control'
PARAMS_FILE = 'flipper_params.yaml'
CONFIGURE_RETRY_S = 1.0   # as servo_driver's AUTOSTART_RETRY_S
STATE_PUBLISHERS = ('ours', 'robot_state_publisher')
MOCK_STOP_LINGER_S = 3.0   # the driver's park (0.5 s) and its stop, with room
URDF = ('urdf', 'flipper_robot.urdf')


def _arguments() -> list[DeclareLaunchArgument]:
    default_params = os.path.join(get_package_share_directory(PACKAGE), 'config', PARAMS_FILE)
    return [
        DeclareLaunchArgument('namespace', default_value='',
                              description="the robot's namespace (one per robot), e.g. robot1"),
        DeclareLaunchArgument('port', default_value='', description=(
            f"serial port of a real Maestro; '' = start the mock, at {MOCK_LINK}[_<robot>]")),
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS parameters of every node'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='take time from /clock (replay with clock:=true)'),
        DeclareLaunchArgument('foxglove', default_value='true', description=(
            'start foxglove_server, the live view (its host and port: the params file)')),
        DeclareLaunchArgument('state_publisher', default_value='ours', choices=STATE_PUBLISHERS,
                              description=('robot_description, /tf and /tf_static: ours, or '
                                           'robot_state_publisher (ros/robot_state_publisher)')),
        DeclareLaunchArgument('record', default_value='false',
                              description='record every topic (the recorder node)'),
        DeclareLaunchArgument('compose', default_value='false', description=(
            f'run {", ".join(COMPOSED)} in one flipper_container (docs/architecture.md)')),
        DeclareLaunchArgument('bag', default_value='', description=(
            "the recorder's bag folder; '' = rosbag2_<date>-<time> in the working folder")),
    ]


def _state_publisher(context) -> list[Node]:
    """Our state_publisher, or robot_state_publisher with our URDF and our frame prefix."""
    namespace = LaunchConfiguration('namespace').perform(context)
    sim_time = LaunchConfiguration('use_sim_time').perform(context) == 'true'
    if LaunchConfiguration('state_publisher').perform(context) == 'ours':
        return [Node(package=PACKAGE, executable='state_publisher', name='state_publisher',
                     namespace=namespace, parameters=[LaunchConfiguration('params_file'),
                                                      {'use_sim_time': sim_time}])]
    urdf = os.path.join(get_package_share_directory(PACKAGE), *URDF)
    with open(urdf) as description:
        return [Node(package='robot_state_publisher', executable='robot_state_publisher',
                     name='robot_state_publisher', namespace=namespace, parameters=[{
                         'robot_description': ParameterValue(description.read(), value_type=str),
                         'frame_prefix': frame_id(namespace, ''), 'use_sim_time': sim_time}])]


def _transition(driver: LifecycleNode, transition_id: int) -> EmitEvent:
    return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(driver),
                                       transition_id=transition_id))


def _configure_later(driver: LifecycleNode, condition=None) -> TimerAction:
    return TimerAction(period=CONFIGURE_RETRY_S, condition=condition,
                       actions=[_transition(driver, Transition.TRANSITION_CONFIGURE)])


def generate_launch_description() -> LaunchDescription:
    namespace, port = LaunchConfiguration('namespace'), LaunchConfiguration('port')
    sim_time = ParameterValue(LaunchConfiguration('use_sim_time'), value_type=bool)
    params = [LaunchConfiguration('params_file'), {'use_sim_time': sim_time}]
    use_mock = EqualsSubstitution(port, '')
    compose, record = LaunchConfiguration('compose'), LaunchConfiguration('record')
    apart, composed = UnlessCondition(compose), IfCondition(compose)
    recorder_params = {'output': LaunchConfiguration('bag'), 'use_sim_time': sim_time}
    driver = LifecycleNode(package=PACKAGE, executable='servo_driver', name='servo_driver',
                           namespace=namespace, output='screen', condition=apart,
                           parameters=[*params, {'port': port, 'autostart': False}])
    return LaunchDescription([
        *_arguments(),
        # launch stops every process at once: the mock serves on while the driver parks.
        Node(package=PACKAGE, executable='mock_hardware', name='mock_hardware',
             namespace=namespace, parameters=[*params, {'stop_linger_s': MOCK_STOP_LINGER_S}],
             condition=IfCondition(use_mock)),
        driver,
        Node(package=PACKAGE, executable='gait_phase', name='gait_phase', namespace=namespace,
             parameters=params, condition=apart),
        Node(package=PACKAGE, executable='estimator', name='estimator', namespace=namespace,
             parameters=params, condition=IfCondition(AndSubstitution(
                 NotSubstitution(compose), NotSubstitution(record)))),
        # record:=true: the estimator and the recorder share one (bringup's default).
        Node(package=PACKAGE, executable='flipper_container', namespace=namespace,
             arguments=list(CONSUMERS), output='screen',
             parameters=[*params, recorder_params],
             condition=IfCondition(AndSubstitution(NotSubstitution(compose), record))),
        # compose:=true: the three in one flipper_container, the driver autostarting as under
        # bringup --compose (no name=: it would rename every node of the process).
        Node(package=PACKAGE, executable='flipper_container', namespace=namespace,
             arguments=list(COMPOSED), output='screen', condition=composed,
             parameters=[*params, {'port': port, 'autostart': True}]),
        OpaqueFunction(function=_state_publisher),
        Node(package=PACKAGE, executable='recorder', name='recorder', namespace=namespace,
             parameters=[recorder_params],
             condition=IfCondition(AndSubstitution(compose, record))),
        Node(package=PACKAGE, executable='foxglove_server', name='foxglove_server',
             namespace=namespace, parameters=params,
             condition=IfCondition(LaunchConfiguration('foxglove'))),
        RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=driver, goal_state='inactive',
            entities=[_transition(driver, Transition.TRANSITION_ACTIVATE)]), condition=apart),
        # A failed configure (the port not there yet, the mock still starting) goes back to
        # unconfigured: try again, as bringup's autostart does.
        RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=driver, start_state='configuring', goal_state='unconfigured',
            entities=[_configure_later(driver)]), condition=apart),
        _configure_later(driver, apart),
    ])

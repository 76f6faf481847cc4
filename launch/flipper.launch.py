"""Launch the flipper_control set on a full ROS 2 install (ros2 launch flipper_control ...).

Mirrors bringup: mock_hardware (unless port:=<a real Maestro>), servo_driver as a
LifecycleNode whose configure and activate transitions launch_ros drives (configure is
retried every second until the port answers, as bringup's autostart does), gait_phase,
estimator and foxglove_server (unless foxglove:=false; on a full install foxglove_bridge
may serve instead), all under one namespace with one params file (its /**/ keys apply
under any namespace).

  ros2 launch flipper_control flipper.launch.py namespace:=robot1 port:=/dev/ttyACM0
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler, TimerAction
from launch.conditions import IfCondition
from launch.events import matches_action
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from launch_ros.parameter_descriptions import ParameterValue
from lifecycle_msgs.msg import Transition

from flipper_control.hardware.pty_port import MOCK_LINK
from launch import LaunchDescription

PACKAGE = 'flipper_control'
PARAMS_FILE = 'flipper_params.yaml'
CONFIGURE_RETRY_S = 1.0   # as servo_driver's AUTOSTART_RETRY_S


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
    ]


def _transition(driver: LifecycleNode, transition_id: int) -> EmitEvent:
    return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(driver),
                                       transition_id=transition_id))


def _configure_later(driver: LifecycleNode) -> TimerAction:
    return TimerAction(period=CONFIGURE_RETRY_S,
                       actions=[_transition(driver, Transition.TRANSITION_CONFIGURE)])


def generate_launch_description() -> LaunchDescription:
    namespace, port = LaunchConfiguration('namespace'), LaunchConfiguration('port')
    sim_time = ParameterValue(LaunchConfiguration('use_sim_time'), value_type=bool)
    params = [LaunchConfiguration('params_file'), {'use_sim_time': sim_time}]
    use_mock = PythonExpression(["'", port, "' == ''"])
    driver = LifecycleNode(package=PACKAGE, executable='servo_driver', name='servo_driver',
                           namespace=namespace, output='screen',
                           parameters=[*params, {'port': port, 'autostart': False}])
    return LaunchDescription([
        *_arguments(),
        Node(package=PACKAGE, executable='mock_hardware', name='mock_hardware',
             namespace=namespace, parameters=params, condition=IfCondition(use_mock)),
        driver,
        Node(package=PACKAGE, executable='gait_phase', name='gait_phase', namespace=namespace,
             parameters=params),
        Node(package=PACKAGE, executable='estimator', name='estimator', namespace=namespace,
             parameters=params),
        Node(package=PACKAGE, executable='foxglove_server', name='foxglove_server',
             namespace=namespace, parameters=params,
             condition=IfCondition(LaunchConfiguration('foxglove'))),
        RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=driver, goal_state='inactive',
            entities=[_transition(driver, Transition.TRANSITION_ACTIVATE)])),
        # A failed configure (the port not there yet, the mock still starting) goes back to
        # unconfigured: try again, as bringup's autostart does.
        RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=driver, start_state='configuring', goal_state='unconfigured',
            entities=[_configure_later(driver)])),
        _configure_later(driver),
    ])

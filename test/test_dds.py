"""Our processes' DDS set-up (flipper_control/dds.py): what it sets, what it leaves alone."""

import os
import subprocess
import sys

import pytest

from flipper_control.dds import configure_dds, DiscoveryError, FASTDDS_PROFILE

LOCALHOST = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
SHARED_MEMORY_CHECK = (
    'import rclpy; rclpy.init(); node = rclpy.create_node("dds_profile_check"); '
    'maps = [line for line in open("/proc/self/maps") if "/dev/shm/fastrtps" in line]; '
    'node.destroy_node(); rclpy.shutdown(); print("participant up", len(maps), "shm maps")')


@pytest.mark.unit
def test_a_bare_environment_gets_our_profile_and_udp_only():
    environ = {}
    configure_dds(environ)
    assert environ['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith(f'config/{FASTDDS_PROFILE}')
    assert os.path.isfile(environ['FASTRTPS_DEFAULT_PROFILES_FILE'])
    assert environ['FASTDDS_BUILTIN_TRANSPORTS'] == 'UDPv4'
    assert environ['RMW_FASTRTPS_PUBLICATION_MODE'] == 'ASYNCHRONOUS'


@pytest.mark.unit
@pytest.mark.parametrize('user', [{'FASTRTPS_DEFAULT_PROFILES_FILE': '/site/dds.xml'},
                                  {'FASTDDS_DEFAULT_PROFILES_FILE': '/site/dds.xml'},
                                  {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}])
def test_a_users_own_profile_or_another_rmw_is_left_alone(user):
    environ = dict(user)
    configure_dds(environ)
    assert environ == user


@pytest.mark.unit
@pytest.mark.parametrize('discovery', [{}, LOCALHOST], ids=['subnet', 'localhost'])
def test_a_process_off_the_control_path_publishes_synchronously_even_under_bringup(discovery):
    bringup = dict(discovery)
    configure_dds(bringup)   # bringup, then a child that inherits what it chose
    estimator = dict(bringup)
    configure_dds(estimator, synchronous_publication=True)
    assert estimator['RMW_FASTRTPS_PUBLICATION_MODE'] == 'SYNCHRONOUS'
    driver = dict(estimator)   # inherited from a synchronous parent: ours still, so changed
    configure_dds(driver)
    assert driver['RMW_FASTRTPS_PUBLICATION_MODE'] == 'ASYNCHRONOUS'


@pytest.mark.unit
def test_a_users_publication_mode_is_kept_for_every_node():
    user = {'RMW_FASTRTPS_PUBLICATION_MODE': 'ASYNCHRONOUS'}   # no marker: not ours
    configure_dds(user, synchronous_publication=True)
    assert user['RMW_FASTRTPS_PUBLICATION_MODE'] == 'ASYNCHRONOUS'


@pytest.mark.unit
def test_only_nodes_off_the_control_path_publish_synchronously():
    # A stall of a synchronous publish (a participant joining) would stop the gait's tick
    # or the driver's I/O thread, which publishes under the port lock a command's write takes.
    from flipper_control.nodes import node_class

    synchronous = {name for name in ('servo_driver', 'gait_phase', 'estimator', 'recorder',
                                     'mock_hardware', 'state_publisher', 'foxglove_server')
                   if getattr(node_class(name), 'SYNCHRONOUS_PUBLICATION', False)}
    assert synchronous == {'estimator', 'recorder', 'mock_hardware', 'state_publisher'}


@pytest.mark.unit
def test_a_users_profile_replacing_ours_in_a_child_is_left_alone():
    environ = {}
    configure_dds(environ)
    child = {**environ, 'FASTRTPS_DEFAULT_PROFILES_FILE': '/site/dds.xml', **LOCALHOST}
    configure_dds(child)
    assert child['FASTRTPS_DEFAULT_PROFILES_FILE'] == '/site/dds.xml'
    assert child['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


@pytest.mark.unit
def test_a_users_transport_and_publication_mode_are_kept_under_our_profile():
    environ = {'FASTDDS_BUILTIN_TRANSPORTS': 'SHM', 'RMW_FASTRTPS_PUBLICATION_MODE': 'AUTO'}
    configure_dds(environ)
    assert environ['FASTDDS_BUILTIN_TRANSPORTS'] == 'SHM'
    assert environ['RMW_FASTRTPS_PUBLICATION_MODE'] == 'AUTO'
    assert 'FASTRTPS_DEFAULT_PROFILES_FILE' in environ


def _localhost_profile(environ: dict) -> str:
    configure_dds(environ)
    return open(environ['FASTRTPS_DEFAULT_PROFILES_FILE']).read()


@pytest.mark.unit
@pytest.mark.parametrize('discovery', [LOCALHOST, {'ROS_LOCALHOST_ONLY': '1'}])
def test_localhost_discovery_keeps_our_profile_on_udp_alone(discovery):
    environ = dict(discovery)
    profile = _localhost_profile(environ)
    # rmw_fastrtps adds shared memory under LOCALHOST: it must not see LOCALHOST.
    assert environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    assert '<useBuiltinTransports>false</useBuiltinTransports>' in profile
    assert '<type>UDPv4</type>' in profile and 'SHM' not in profile
    assert '<address>127.0.0.1</address>' in profile
    assert '<nanosec>500000000</nanosec>' in profile   # our announcement period kept


@pytest.mark.unit
def test_static_peers_are_announced_to_under_localhost_discovery():
    profile = _localhost_profile({**LOCALHOST, 'ROS_STATIC_PEERS': '192.168.1.20; localhost'})
    assert profile.count('<address>') == 3
    assert '<address>192.168.1.20</address>' in profile


@pytest.mark.unit
def test_a_child_that_sets_its_own_discovery_gets_a_profile_to_match():
    parent = dict(LOCALHOST)
    configure_dds(parent)
    inherited = dict(parent)
    configure_dds(inherited)
    assert inherited == parent
    child = {**parent, **LOCALHOST, 'ROS_STATIC_PEERS': '10.0.0.2'}
    configure_dds(child)
    assert '<address>10.0.0.2</address>' in open(child['FASTRTPS_DEFAULT_PROFILES_FILE']).read()
    assert child['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'


@pytest.mark.unit
def test_without_a_writable_temporary_folder_rmw_keeps_its_own_localhost(tmp_path, monkeypatch):
    import tempfile

    not_a_folder = tmp_path / 'file'
    not_a_folder.write_text('')
    monkeypatch.setattr(tempfile, 'gettempdir', lambda: str(not_a_folder))
    environ = dict(LOCALHOST)
    configure_dds(environ)
    assert environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert environ['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith(f'config/{FASTDDS_PROFILE}')


@pytest.mark.unit
@pytest.mark.parametrize('discovery', ['LOCALHOST', 'SUBNET'])
def test_an_unresolvable_static_peer_is_named_before_rmw_meets_it(discovery):
    environ = {'ROS_AUTOMATIC_DISCOVERY_RANGE': discovery,
               'ROS_STATIC_PEERS': '10.0.0.2;no-such-host.invalid'}
    with pytest.raises(DiscoveryError, match="ROS_STATIC_PEERS: 'no-such-host.invalid' does "
                                             'not resolve to an IPv4 address'):
        configure_dds(environ)


@pytest.mark.system
@pytest.mark.parametrize('command', [['flipperctl', '--timeout', '1', 'status'],
                                     ['bringup', '--no-foxglove'], ['mock_hardware']])
def test_an_unresolvable_static_peer_is_one_line_and_exit_2(command, tmp_path):
    import shutil

    environ = {**os.environ, **LOCALHOST, 'ROS_STATIC_PEERS': 'no-such-host.invalid'}
    environ.pop('FASTRTPS_DEFAULT_PROFILES_FILE')   # as a user's shell: no profile of ours
    result = subprocess.run([shutil.which(command[0]), *command[1:]], env=environ,
                            capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert 'Traceback' not in result.stderr
    assert "'no-such-host.invalid' does not resolve" in result.stderr.strip().splitlines()[-1]


@pytest.mark.install
@pytest.mark.parametrize('discovery', [{}, LOCALHOST], ids=['default', 'localhost'])
def test_fast_dds_loads_our_profile_without_a_parse_error_or_shared_memory(discovery):
    environ = {k: v for k, v in os.environ.items()
               if 'PROFILES_FILE' not in k and k != 'ROS_AUTOMATIC_DISCOVERY_RANGE'}
    environ.pop('FASTDDS_BUILTIN_TRANSPORTS', None)
    environ.update(discovery)
    configure_dds(environ)
    result = subprocess.run([sys.executable, '-c', SHARED_MEMORY_CHECK],
                            env=environ, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and 'participant up 0 shm maps' in result.stdout, \
        (result.stdout, result.stderr)
    assert 'XMLPARSER' not in result.stderr and 'Error' not in result.stderr, result.stderr


TALKER = (
    'import sys, time, rclpy; from std_msgs.msg import String; rclpy.init(); '
    'node = rclpy.create_node("dds_talker"); pub = node.create_publisher(String, "dds_chat", 10); '
    'end = time.monotonic() + 20\n'
    'while time.monotonic() < end:\n'
    '    pub.publish(String(data="hello")); time.sleep(0.05)')
LISTENER = (
    'import time, rclpy; from std_msgs.msg import String; rclpy.init(); '
    'node = rclpy.create_node("dds_listener"); heard = []; '
    'node.create_subscription(String, "dds_chat", heard.append, 10); '
    'end = time.monotonic() + 15\n'
    'while not heard and time.monotonic() < end:\n'
    '    rclpy.spin_once(node, timeout_sec=0.1)\n'
    'print("heard" if heard else "nothing")')


def _discovery_environ(ours: bool) -> dict:
    """Return this session's environment under LOCALHOST: ours (configure_dds) or rmw's own."""
    environ = {k: v for k, v in os.environ.items()
               if 'PROFILES_FILE' not in k and k not in ('FLIPPER_CONTROL_DDS_PROFILE',
                                                          'FASTDDS_BUILTIN_TRANSPORTS')}
    environ.update(LOCALHOST)
    if ours:
        configure_dds(environ)
    return environ


@pytest.mark.install
@pytest.mark.timeout(60)
@pytest.mark.parametrize('talker_is_ours', [True, False], ids=['ours_to_rmw', 'rmw_to_ours'])
def test_our_localhost_participants_talk_with_rmws_own(talker_is_ours):
    # The independent counterpart: rmw_fastrtps's LOCALHOST (shared memory and UDPv4).
    talker = subprocess.Popen([sys.executable, '-c', TALKER],
                              env=_discovery_environ(talker_is_ours),
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        listener = subprocess.run([sys.executable, '-c', LISTENER],
                                  env=_discovery_environ(not talker_is_ours),
                                  capture_output=True, text=True, timeout=40)
    finally:
        talker.kill()
        talker.wait()
    assert listener.stdout.strip() == 'heard', listener.stderr

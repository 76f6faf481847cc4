"""Our processes' DDS set-up (flipper_control/dds.py): what it sets, what it leaves alone."""

import os
import subprocess
import sys

import pytest

from flipper_control.dds import configure_dds, FASTDDS_PROFILE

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
def test_an_unresolvable_static_peer_is_left_for_rmw_to_report():
    environ = {**LOCALHOST, 'ROS_STATIC_PEERS': 'no-such-host.invalid'}
    configure_dds(environ)
    assert environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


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

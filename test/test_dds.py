"""Our processes' DDS set-up (flipper_control/dds.py): what it sets, what it leaves alone."""

import os
import subprocess
import sys

import pytest

from flipper_control.dds import configure_dds, FASTDDS_PROFILE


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
def test_a_users_transport_and_publication_mode_are_kept_under_our_profile():
    environ = {'FASTDDS_BUILTIN_TRANSPORTS': 'SHM', 'RMW_FASTRTPS_PUBLICATION_MODE': 'AUTO'}
    configure_dds(environ)
    assert environ['FASTDDS_BUILTIN_TRANSPORTS'] == 'SHM'
    assert environ['RMW_FASTRTPS_PUBLICATION_MODE'] == 'AUTO'
    assert 'FASTRTPS_DEFAULT_PROFILES_FILE' in environ


@pytest.mark.install
def test_fast_dds_loads_our_profile_without_a_parse_error():
    environ = {k: v for k, v in os.environ.items() if 'PROFILES_FILE' not in k}
    environ.pop('FASTDDS_BUILTIN_TRANSPORTS', None)
    configure_dds(environ)
    result = subprocess.run(
        [sys.executable, '-c', 'import rclpy; rclpy.init(); rclpy.create_node("dds_profile_check")'
         '.destroy_node(); rclpy.shutdown(); print("participant up")'],
        env=environ, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and 'participant up' in result.stdout, result.stderr
    assert 'XMLPARSER' not in result.stderr and 'Error' not in result.stderr, result.stderr

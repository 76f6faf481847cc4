"""The live view against an independent Foxglove client: channels, CDR payloads, operator input.

bringup's set with the mock and foxglove_server on a free port, in this process
(test/inprocess.py); the client is Foxglove's own protocol client and CDR codec
(test/foxglove_peer.py), in its own process.
"""

from foxglove_peer import FoxgloveClient, TWIST_DEFINITION
from geometry_msgs.msg import Twist
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from ros_helpers import executable, spin_until, wait_for
from scipy.spatial.transform import Rotation

from flipper_control.hardware.calibration import JOINTS
from flipper_control.model.kinematics import SIDES
from flipper_control.robot.description import toe_tip_frame, TOES
from flipper_control.robot.kinematic_tree import KinematicTree
from flipper_control.tools.bringup import foxglove_address

pytestmark = [pytest.mark.system, pytest.mark.beside, pytest.mark.timeout(180)]

ROS_CHANNELS = {
    '/flipper/estimate': 'flipper_interfaces_msgs/msg/FlipperEstimate',
    '/flipper/command': 'flipper_interfaces_msgs/msg/FlipperCommand',
    '/flipper/gait_state': 'flipper_interfaces_msgs/msg/GaitState',
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/mock/odometry': 'nav_msgs/msg/Odometry',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/robot_description': 'std_msgs/msg/String',
    '/tf': 'tf2_msgs/msg/TFMessage',
    '/tf_static': 'tf2_msgs/msg/TFMessage',
}
SERVICES = ('estop', 'reset_estop', 'flipper/start', 'flipper/stop')
SCENE_CHANNELS = {'/flipper/membrane': 'foxglove.SceneUpdate'}
TIP_TOLERANCE_M = 1e-9


@pytest.fixture(scope='module')
def live(graph, tmp_path_factory):
    """Bringup's set with the live view on a free port, in this process; a client on it."""
    folder = tmp_path_factory.mktemp('live')
    graph.start_set(folder, '--link', str(folder / 'maestro'), '--no-record',
                    '--foxglove-port', '0')
    client = FoxgloveClient(wait_for(lambda: foxglove_address(folder), 60.0,
                                     'foxglove_server to serve'))
    try:
        client.wait_for(lambda: ROS_CHANNELS.keys() <= client.channels().keys(), 30.0,
                        'the graph topics as channels')
        client.wait_for(lambda: len(_services(client)) == len(SERVICES), 30.0,
                        'the services, once their nodes are up')
        yield graph, client
    finally:
        client.close()


def _values(client: FoxgloveClient, topic: str) -> list[dict]:
    return [event['value'] for event in client.of('message', topic)]


def _call(client: FoxgloveClient, service: str) -> dict:
    before = len(client.of('response'))
    client.send('call', service=service, request={})
    return client.wait_for(lambda: client.of('response')[before:], 15.0,
                           f'the answer of {service}')[0]


def _services(client: FoxgloveClient) -> dict[str, str]:
    """Return the services advertised so far (name -> type)."""
    offered = {}
    for event in client.of('services'):
        offered.update({s['name']: s['type'] for s in event['services']})
    return offered


def _pose(transform: dict) -> tuple:
    t, r = transform['transform']['translation'], transform['transform']['rotation']
    return (np.array([t['x'], t['y'], t['z']]),
            Rotation.from_quat([r['x'], r['y'], r['z'], r['w']]))


def _check_toe_tips_against_the_kinematics(client: FoxgloveClient, urdf: str) -> None:
    """Odom -> base_link -> each toe tip from /tf and /tf_static, against the URDF's FK."""
    def stamp(message: dict) -> tuple:
        return message['sec'], message['nanosec']

    def matched() -> tuple | None:   # a /tf of the joints and the joint_states it came from
        joints = {stamp(m['header']['stamp']): m for m in _values(client, '/joint_states')}
        for message in reversed(_values(client, '/tf')):
            moving = message['transforms']
            if moving and moving[0]['child_frame_id'] != 'base_link':
                found = joints.get(stamp(moving[0]['header']['stamp']))
                if found and any(m['transforms'][0]['child_frame_id'] == 'base_link'
                                 for m in _values(client, '/tf')):
                    return message, found
        return None
    tf_joints, joint_state = client.wait_for(matched, 30.0, 'a /tf of a joint_states')
    body = next(m for m in reversed(_values(client, '/tf'))
                if m['transforms'][0]['child_frame_id'] == 'base_link')['transforms'][0]
    assert body['header']['frame_id'] == 'odom'   # REP 105
    edges = {t['child_frame_id']: t for m in (tf_joints, *_values(client, '/tf_static'))
             for t in m['transforms']}
    edges['base_link'] = body
    tree = KinematicTree(urdf)
    expected = tree.link_poses(dict(zip(joint_state['name'], joint_state['position'])))
    body_position, body_rotation = _pose(body)
    for side in SIDES:
        for toe in TOES:
            frame, position, rotation = toe_tip_frame(side, toe), np.zeros(3), Rotation.identity()
            while frame != 'odom':   # compose child -> parent up the chain
                step_position, step_rotation = _pose(edges[frame])
                position = step_position + step_rotation.apply(position)
                rotation = step_rotation * rotation
                frame = edges[frame]['header']['frame_id']
            want = body_position + body_rotation.apply(expected[toe_tip_frame(side, toe)][0])
            assert np.max(np.abs(position - want)) < TIP_TOLERANCE_M, (side, toe)


def test_every_topic_is_a_ros2msg_cdr_channel_and_the_services_are_offered(live):
    _, client = live
    channels = client.channels()
    for topic, type_name in ROS_CHANNELS.items():
        assert (channels[topic]['schemaName'], channels[topic]['encoding'],
                channels[topic]['schemaEncoding']) == (type_name, 'cdr', 'ros2msg'), topic
    for topic, schema in SCENE_CHANNELS.items():
        assert channels[topic]['schemaName'] == schema, topic
    [info] = client.of('serverInfo')
    assert {'clientPublish', 'services'} <= set(info['capabilities'])
    assert info['supportedEncodings'] == ['cdr']
    assert _services(client) == {f'/{name}': 'std_srvs/srv/Trigger' for name in SERVICES}


def test_a_swim_seen_live_then_cmd_vel_and_estop_from_foxglove(live, probe):
    _, client = live
    for topic in ('/flipper/estimate', '/joint_states', '/mock/joint_states',
                  '/mock/odometry', '/robot_description'):
        client.send('subscribe', topic=topic)
    for topic in ('/tf', '/tf_static'):   # decoded with Foxglove's own tf2_msgs definition
        client.send('subscribe', topic=topic, definitions='msgs-common')
    # The latched description and /tf_static reach a client that subscribed after them.
    description = client.wait_for(lambda: _values(client, '/robot_description'), 15.0,
                                  'the robot description')[0]['data']
    assert '<robot name="flipper_robot">' in description and 'mimic' in description
    client.wait_for(lambda: _values(client, '/tf_static'), 15.0, 'the fixed joints')

    started = _call(client, '/flipper/start')
    assert started['value']['success'], started

    def swinging() -> bool:
        swings = [m['position'][JOINTS.index('left_swing')]
                  for m in _values(client, '/joint_states')]
        return len(swings) > 10 and max(swings) - min(swings) > 0.3
    client.wait_for(swinging, 30.0, 'joint_states to show the swing')

    def pushed_and_closed() -> bool:   # the estimate channel may come a discovery later
        estimates = _values(client, '/flipper/estimate')
        return (any(e['left']['thrust'] > 0.0 for e in estimates)
                and len({round(e['left']['spread_angle'], 3) for e in estimates}) > 1)
    client.wait_for(pushed_and_closed, 30.0, 'estimates of a push, open and closed')
    estimates = _values(client, '/flipper/estimate')
    assert max(e['left']['thrust'] for e in estimates) > 0.0
    assert len({round(e['left']['spread_angle'], 3) for e in estimates}) > 1   # open and close
    assert {e['left']['frame_id'] for e in estimates} == {'left_flipper'}
    _check_toe_tips_against_the_kinematics(client, description)
    client.wait_for(lambda: _values(client, '/mock/odometry')
                    and _values(client, '/mock/odometry')[-1]['pose']['pose']['position']['x']
                    > 0.002, 30.0, 'the mock body to swim forward')

    heard: list[Twist] = []
    probe.create_subscription(Twist, 'cmd_vel', heard.append, 10)
    turn = {'linear': {'x': 0.05, 'y': 0.0, 'z': 0.0}, 'angular': {'x': 0.0, 'y': 0.0, 'z': 0.4}}
    spin_until(probe, lambda: client.send('publish', topic='/cmd_vel',
                                             schemaName='geometry_msgs/msg/Twist',
                                             definition=TWIST_DEFINITION, value=turn) or heard,
               20.0, 'the Foxglove Twist on cmd_vel')
    assert (heard[-1].linear.x, heard[-1].angular.z) == (0.05, 0.4)

    stopped = _call(client, '/estop')
    assert stopped['value']['success'] and 'e-stop' in stopped['value']['message']
    # Pulses off: the mock's channels go limp (NaN, which JSON carries as null).
    client.wait_for(lambda: _values(client, '/mock/joint_states') and all(
        p is None for p in _values(client, '/mock/joint_states')[-1]['position']), 10.0,
        'the e-stop to cut the pulses')
    assert _call(client, '/reset_estop')['value']['success']


def _server_readers(probe, topic: str) -> list:
    return [info for info in probe.get_subscriptions_info_by_topic(topic)
            if info.node_name.startswith('_foxglove_server')]


def test_the_membrane_streams_alone_and_the_servers_readers_do_not_hold_up_writers(live, probe):
    """A client watching only the membrane gets it at most scene_rate_hz (20 Hz).

    The server reads joint_states for it best effort, as every stream it forwards: a
    reliable reader's acknowledgements cost the robot side's writers a reply per message.
    The latched description stays reliable and transient local, for late clients.
    """
    scene_only = FoxgloveClient(live[1].url)
    try:
        scene_only.wait_for(lambda: '/flipper/membrane' in scene_only.channels(), 30.0,
                            'the membrane channel')
        scene_only.send('subscribe', topic='/flipper/membrane', raw=True)
        updates = scene_only.wait_for(lambda: len(scene_only.of('raw')) >= 20 and
                                      scene_only.of('raw'), 30.0, '20 membrane updates')
        [readers] = wait_for(lambda: [_server_readers(probe, '/joint_states')] if
                             _server_readers(probe, '/joint_states') else None, 10.0,
                             "the server's joint_states reader")
    finally:
        scene_only.close()
    span_s = (updates[-1]['recvMs'] - updates[0]['recvMs']) / 1000.0
    assert (len(updates) - 1) / span_s <= 20.0 * 1.15   # the rate's cap, and jitter
    assert [r.qos_profile.reliability for r in readers] == [ReliabilityPolicy.BEST_EFFORT]
    [description] = _server_readers(probe, '/robot_description')
    assert (description.qos_profile.reliability, description.qos_profile.durability) == (
        ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)


def test_in_a_burst_of_estop_and_reset_calls_no_estop_is_refused_by_us_or_lost(live):
    graph, client = live
    responses, failures = len(client.of('response')), len(client.of('callFailure'))
    names = ['/estop' if i % 2 == 0 else '/reset_estop' for i in range(203)]
    for name in names:   # back to back
        client.send('call', service=name, request={})
    client.wait_for(lambda: len(client.of('response')) - responses + len(
        client.of('callFailure')) - failures >= len(names), 60.0, 'an answer to every call')
    failed = client.of('callFailure')[failures:]
    # The Foxglove SDK itself refuses a client's 33rd call still in a handler, before our
    # code runs ("Too many requests"); nothing of ours refuses, drops or times out an e-stop.
    assert {f['message'] for f in failed if f['service'] == '/estop'} <= {'Too many requests'}
    assert not [f for f in failed if 'did not answer' in f['message']], 'a request was lost'
    ours = [f['message'] for f in failed if f['message'] != 'Too many requests']
    assert all('calls are waiting for ROS answers; try again (an e-stop is never refused)'
               in message for message in ours), ours[:3]
    estops = [r for r in client.of('response')[responses:] if r['service'] == '/estop']
    assert estops and all(r['value']['success'] for r in estops)
    # Each e-stop we accepted reached the driver: its answer is logged as it arrives.
    graph.wait_until(lambda: graph.log_text().count('called /estop: e-stop latched') >=
                     len(estops), 20.0, 'the driver answering every accepted e-stop')
    assert _call(client, '/reset_estop')['value']['success']


def _driver_estop_requests(client: FoxgloveClient) -> int | None:
    """Return the driver's estop_requests counter in its latest diagnostics, if any yet."""
    for array in reversed(_values(client, '/diagnostics')):
        for status in array['status']:
            values = {v['key']: v['value'] for v in status['values']}
            if 'estop_requests' in values:
                return int(values['estop_requests'])
    return None


def test_estops_published_on_estop_request_all_reach_the_driver_during_a_call_burst(live):
    """The SDK refuses calls beyond 32 in handlers; a client's message it never refuses."""
    _, client = live
    client.send('subscribe', topic='/diagnostics')
    client.wait_for(lambda: _driver_estop_requests(client) is not None, 15.0,
                    'the driver counting e-stop requests')
    before = _driver_estop_requests(client)
    answers = len(client.of('response')) + len(client.of('callFailure'))
    for _ in range(100):   # back to back, each e-stop beside a reset call
        client.send('call', service='/reset_estop', request={})
        client.send('publish', topic='/estop_request', schemaName='std_msgs/msg/Bool',
                    definition='bool data', value={'data': True})
    client.wait_for(lambda: len(client.of('response')) + len(client.of('callFailure'))
                    - answers >= 100, 60.0, 'an answer to every reset call')
    client.wait_for(lambda: _driver_estop_requests(client) >= before + 100, 15.0,
                    'the driver hearing all 100 e-stops')
    assert _driver_estop_requests(client) == before + 100
    assert _call(client, '/reset_estop')['value']['success']


def test_a_hostile_client_is_refused_and_counted_and_the_server_keeps_serving(live, probe):
    graph, client = live
    client.send('publish', topic='/flipper/command', schemaName='geometry_msgs/msg/Twist',
                definition=TWIST_DEFINITION, value={'linear': {'x': 1.0}, 'angular': {}})
    client.wait_for(lambda: any('/flipper/command refused' in s['message']
                                for s in client.of('status')), 15.0, 'the refusal')
    client.send('publishRaw', topic='/cmd_vel', schemaName='geometry_msgs/msg/Twist',
                hex='00010000ff')   # a Twist cut after one byte
    client.wait_for(lambda: any('is not a valid geometry_msgs/msg/Twist' in s['message']
                                for s in client.of('status')), 15.0, 'the malformed Twist')
    client.send('publish', topic='/cmd_vel', schemaName='std_msgs/msg/String',
                definition='string data', value={'data': 'x'})
    client.wait_for(lambda: any('must be geometry_msgs/msg/Twist' in s['message']
                                for s in client.of('status')), 15.0, 'the wrong type refused')
    client.send('publish', topic='/' + 'x' * 90_000, schemaName='std_msgs/msg/String',
                definition='string data', value={'data': 'x'})
    cut = client.wait_for(lambda: [s['message'] for s in client.of('status')
                                   if 'characters)' in s['message']], 15.0, 'the cut refusal')
    assert len(cut[0]) < 400 and cut[0].endswith('characters)'), cut[0][:400]
    graph.wait_until(lambda: 'refused so far)' in graph.log_text(), 10.0,
                     'the refusals in the log')
    graph.assert_healthy()
    assert _call(client, '/flipper/stop')['value']['success']   # still serving


def test_a_taken_port_is_one_clear_line_and_exit_2(tmp_path):
    import socket
    import subprocess

    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = subprocess.run([executable('foxglove_server'), '--ros-args', '-p',
                                 f'port:={port}'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert f'cannot serve Foxglove on 127.0.0.1:{port}' in result.stderr
    assert 'port:=' in result.stderr and 'Traceback' not in result.stderr


def test_an_unknown_client_topic_is_a_configuration_error():
    import subprocess

    result = subprocess.run([executable('foxglove_server'), '--ros-args', '-p', 'port:=0',
                             '-p', 'client_publish_topics:=[flipper/command]'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "unknown client topic or service ['flipper/command']" in result.stderr


# After the hostile client: a refusal here would throttle (1 s) the log line it waits for.
def _parameters(client: FoxgloveClient, op: str, **fields) -> dict:
    """Send getParameters or setParameters; return the values the server answered with."""
    request = str(len(client.of('parameterValues')) + len(client.events))
    client.send(op, id=request, **fields)
    return client.wait_for(lambda: next((e['parameters'] for e in client.of('parameterValues')
                                         if e['id'] == request), None), 15.0, f'{op} answered')


def test_the_parameters_panel_goes_through_each_nodes_own_validation(live):
    _, client = live
    assert 'parameters' in client.of('serverInfo')[0]['capabilities']
    everything = _parameters(client, 'getParameters', names=[])
    assert {'/servo_driver.command_timeout_s', '/gait_phase.default_preset',
            '/estimator.take_period_s'} <= everything.keys()
    timeout = everything['/servo_driver.command_timeout_s']
    # A safety parameter is read-only on the robot: the node refuses, the value stays.
    statuses = len(client.of('status'))
    assert _parameters(client, 'setParameters', parameters={
        '/servo_driver.command_timeout_s': 10.0}) == {'/servo_driver.command_timeout_s': timeout}
    client.wait_for(lambda: any('command_timeout_s' in s['message'] and 'read-only' in
                                s['message'] for s in client.of('status')[statuses:]),
                    10.0, "the node's reason")
    # A settable one: accepted and in effect; a bad value refused with the node's reason.
    preset = '/gait_phase.default_preset'
    assert _parameters(client, 'setParameters', parameters={preset: 'forward_155'}) == {
        preset: 'forward_155'}
    assert _parameters(client, 'getParameters', names=[preset]) == {preset: 'forward_155'}
    statuses = len(client.of('status'))
    assert _parameters(client, 'setParameters', parameters={preset: 'no_such_gait'}) == {
        preset: 'forward_155'}
    client.wait_for(lambda: any(preset in s['message'] and 'no_such_gait' in s['message']
                                for s in client.of('status')[statuses:]), 10.0, 'the reason')
    assert _parameters(client, 'setParameters', parameters={preset: 'forward_85'}) == {
        preset: 'forward_85'}


def test_with_sim_time_a_client_gets_the_replayed_bags_time(graph, probe, tmp_path):
    from bag_helpers import estimate_bag  # estimates at 500 Hz from t = 1 s to 5 s
    bag = estimate_bag(tmp_path / 'bag', 2000)
    graph.start('foxglove_server', '-p', 'use_sim_time:=true', '-p', 'port:=0', '-p',
                f'address_file:={tmp_path / "address"}', '-p', 'services:=[estop]',
                namespace='sim_time')
    graph.start('replay', '-p', f'bag:={bag}', '-p', 'loop:=true', '-p', 'delay_s:=0.0',
                namespace='sim_time')
    client = FoxgloveClient(wait_for(lambda: (tmp_path / 'address').exists() and (
        tmp_path / 'address').read_text().splitlines()[0], 30.0, 'the sim-time server'))
    try:
        assert 'time' in client.wait_for(lambda: client.of('serverInfo'), 15.0,
                                         'serverInfo')[0]['capabilities']
        times = client.wait_for(lambda: len(client.of('time')) > 20 and client.of('time'),
                                30.0, 'the bag time')
        assert all(1_000_000_000 <= int(t['ns']) <= 5_000_000_000 for t in times)
    finally:
        client.close()

"""foxglove_server: the live view of the running graph in Foxglove (viewer/live_view.py).

Every topic of the graph becomes a Foxglove channel (raw CDR, ros2msg schema), subscribed in
ROS only while a client watches it: robot_description, /tf and /tf_static from
state_publisher and the mock are forwarded like any topic, as foxglove_bridge does. The
membrane, which is not a rigid link, comes from joint_states through the URDF's kinematics
(a Foxglove SceneUpdate). Operators may publish cmd_vel and estop_request, call the
e-stop and gait services, and read and set the namespace's parameters through each node's
own services; with use_sim_time the server gives clients the /clock time. Everything else
a client sends is refused.
"""

from dataclasses import dataclass
import math
from pathlib import Path
import sys
import threading

from rclpy.clock import Clock as NodeClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from flipper_control.bag.reader import message_class
from flipper_control.bag.recording import is_hidden
from flipper_control.nodes.common import (
    arrival_ns,
    call_and_wait,
    ConfigurationError,
    describe,
    ESTOP_REQUEST_TOPIC,
    ESTOP_SERVICE_QOS,
    Lane,
    polled_node,
    qos_for,
    read_parameters,
    robot_frame,
    run_node,
    take_all,
)
from flipper_control.nodes.remote_parameters import RemoteParameters
from flipper_control.robot.description import urdf_file
from flipper_control.robot.errors import DescriptionError

try:
    from flipper_control.viewer.live_view import (
        DEFAULT_PORT,
        LiveView,
        LiveViewError,
        OfferedService,
    )
    from flipper_control.viewer.scene import joint_positions, RobotScene, SCENE_TOPIC
except ImportError as missing:   # foxglove-sdk is a pip package without a rosdep key
    SDK_MISSING: ImportError | None = missing
    DEFAULT_PORT = 8765
else:
    SDK_MISSING = None

# Topics a Foxglove client may publish on, with the type the graph expects there.
CLIENT_TOPIC_TYPES = {'cmd_vel': 'geometry_msgs/msg/Twist',
                      ESTOP_REQUEST_TOPIC: 'std_msgs/msg/Bool',
                      'water_current': 'geometry_msgs/msg/Vector3Stamped'}
TRIGGER_SERVICES = ('estop', 'reset_estop', 'flipper/start', 'flipper/stop')
SERVICE_TIMEOUT_S = 5.0
MAX_WAITING_CALLS = 16   # below the Foxglove SDK's 32 calls in handlers per client
QUEUE_DEPTH = 10
# What a forwarded topic's reader keeps between two forwards: the estimator's 0.1 s bursts
# (7 estimates) twice over, and a forward late by 0.5 s at 100 Hz.
FORWARD_DEPTH = 50


@dataclass(frozen=True)
class FoxgloveParameters:
    """The node's parameters as declared (names and meanings in the descriptors)."""

    host: str
    port: int
    client_publish_topics: list[str]
    services: list[str]
    include_hidden_topics: bool
    discovery_period_s: float
    scene_rate_hz: float
    forward_period_s: float
    address_file: str


class FoxgloveServer(Node):
    def __init__(self, node_name: str = 'foxglove_server', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.declare_parameter('host', '127.0.0.1', describe(
            'address to listen on; 127.0.0.1 keeps the view on this computer, 0.0.0.0 opens '
            'it to the network (anyone who reaches it can press e-stop and drive)', True))
        self.declare_parameter('port', DEFAULT_PORT, describe(
            'WebSocket port; 0 = any free port (the log and address_file say which)', True,
            int_range=(0, 65535)))
        self.declare_parameter('client_publish_topics', ['cmd_vel', ESTOP_REQUEST_TOPIC], describe(
            f'topics Foxglove clients may publish on, of {sorted(CLIENT_TOPIC_TYPES)}', True))
        self.declare_parameter('services', list(TRIGGER_SERVICES), describe(
            f'std_srvs/Trigger services offered to clients, of {list(TRIGGER_SERVICES)}', True))
        self.declare_parameter('include_hidden_topics', False, describe(
            'also forward hidden topics (action internals)', True))
        self.declare_parameter('discovery_period_s', 1.0, describe(
            'how often to look for new topics', True, float_range=(0.1, 60.0)))
        self.declare_parameter('scene_rate_hz', 20.0, describe(
            'most transforms and membrane updates per second (from joint_states)', True,
            float_range=(1.0, 100.0)))
        self.declare_parameter('forward_period_s', 0.05, describe(
            'how often to forward what arrived (one wake-up for every topic; the added '
            'latency is at most this; 0.05 s is 20 Hz, the rate of /tf and the membrane)',
            True, float_range=(0.001, 0.5)))
        self.declare_parameter('address_file', '', describe(
            'write the ws:// address and the Foxglove app link here once serving', True))
        self.params = params = read_parameters(self, FoxgloveParameters)
        self._check(params)
        try:
            self.scene = RobotScene(urdf_file().read_text(),
                                    lambda frame: robot_frame(self, frame))
        except (OSError, DescriptionError) as error:
            raise ConfigurationError(f'robot description: {error}') from error
        self.client_publishers = {
            self.resolve_topic_name(topic): self.create_publisher(
                message_class(CLIENT_TOPIC_TYPES[topic]), topic,
                ESTOP_SERVICE_QOS if topic == ESTOP_REQUEST_TOPIC else QUEUE_DEPTH)
            for topic in params.client_publish_topics}
        self.forwarding: dict = {}
        # The forward lane reads what the executor's discovery and client watches change.
        self._forwarding_lock = threading.RLock()
        self._waiting, self._waiting_lock = 0, threading.Lock()   # calls in _wait_for_answer
        self.topic_types: dict[str, str] = {}
        self.joints_topic = self.resolve_topic_name('joint_states')   # the membrane's source
        self.scene_watched = False
        self.side = polled_node(self)
        # The membrane on every n-th forward: where the forward period divides the scene's,
        # a clock test fails on the forwards' jitter half the time (20 Hz became 13).
        self._scene_every = max(1, math.ceil(1.0 / (params.scene_rate_hz
                                                    * params.forward_period_s) - 1e-9))
        self._forwards_since_scene = self._scene_every
        self._skipped: set[str] = set()
        self._wake = self.create_guard_condition(self._sync_subscriptions)
        prefix = self.resolve_topic_name(SCENE_TOPIC)
        self.scene_topics = {f'{prefix}/membrane'}
        self.remote_parameters = RemoteParameters(self)
        sim_time = self.get_parameter('use_sim_time').value
        try:
            self.view = LiveView(
                params.host, params.port, f'flipper_control {self.get_namespace()}',
                {topic: CLIENT_TOPIC_TYPES[topic.rsplit('/', 1)[-1]]
                 for topic in self.client_publishers},
                self._on_client_message, self._on_refusal, self._wake.trigger, prefix,
                self.remote_parameters, sim_time)
        except LiveViewError as error:
            raise ConfigurationError(f'{error} (another foxglove_server or bringup on this '
                                     'port? pick another with port:=, or 0 for any)') from error
        self.offered_services = [self._offered(name) for name in params.services]
        if sim_time:   # a replay's /clock: Foxglove shows bag time
            self.create_subscription(Clock, '/clock', lambda message: self.view.broadcast_time(
                message.clock.sec * 1_000_000_000 + message.clock.nanosec), 10)
        self.create_timer(params.discovery_period_s, self._discover)
        # Forwarding on a lane of its own: the executor, which rebuilds its wait set from
        # every service and client at each wake-up, then wakes for discovery and calls only.
        self.forwarder = Lane(self, 'forward')
        self.forwarder.timer(params.forward_period_s, self._forward,
                             NodeClock(clock_type=ClockType.STEADY_TIME))
        self.forwarder.pause()
        self._discover()
        self.forwarder.start()
        self._announce()

    def _check(self, params: FoxgloveParameters) -> None:
        if SDK_MISSING is not None:
            raise ConfigurationError(f'the Foxglove SDK is not installed ({SDK_MISSING}): '
                                     'pip install foxglove-sdk==0.30.3')
        unknown = [t for t in params.client_publish_topics if t not in CLIENT_TOPIC_TYPES]
        unknown += [s for s in params.services if s not in TRIGGER_SERVICES]
        if unknown:
            raise ConfigurationError(
                f'unknown client topic or service {unknown}: client_publish_topics are of '
                f'{sorted(CLIENT_TOPIC_TYPES)}, services of {list(TRIGGER_SERVICES)}')

    def _announce(self) -> None:
        url = self.view.url
        self.get_logger().info(f'Foxglove live view at {url} (Foxglove: Open connection -> '
                               f'Foxglove WebSocket -> {url})')
        if self.params.address_file:
            path = Path(self.params.address_file)
            path.with_suffix('.tmp').write_text(f'{url}\n{self.view.app_url()}\n')
            path.with_suffix('.tmp').replace(path)

    # Graph -> Foxglove.
    def _discover(self) -> None:
        with self._forwarding_lock:
            self._discover_topics(dict(self.get_topic_names_and_types()))
        self._sync_services()
        self.remote_parameters.sync_nodes()

    def _discover_topics(self, graph: dict[str, list[str]]) -> None:
        for topic in self.view.topics - set(graph):
            self.view.remove_topic(topic)
            self._unsubscribe(topic)
        for topic, types in graph.items():
            if topic in self.view.topics or topic in self._skipped:
                continue
            if is_hidden(topic) and not self.params.include_hidden_topics:
                continue
            if message_class(types[0]) is None:
                self._skipped.add(topic)
                self.get_logger().warn(f'not forwarding {topic}: type {types[0]} not installed')
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            latched = bool(publishers) and all(
                p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers)
            self.view.add_topic(topic, types[0], latched)
            self.topic_types[topic] = types[0]
        self._sync_subscriptions()
        self._forward_topics(self.view.latched_topics)   # rare, kept for late clients

    def _sync_services(self) -> None:
        """Offer a service only while its ROS server is there: a button that can work."""
        for service, client in self.offered_services:
            ready = client.service_is_ready()
            if ready and service.name not in self.view.offered:
                self.view.offer(service)
            elif not ready and service.name in self.view.offered:
                self.view.withdraw(service.name)

    def _sync_subscriptions(self) -> None:
        """Subscribe in ROS to what clients watch (and latched topics); drop the rest."""
        with self._forwarding_lock:
            self._sync_forwarding(self.view.wanted_topics())

    def _sync_forwarding(self, wanted: set[str]) -> None:
        self.scene_watched = bool(wanted & self.scene_topics)
        if self.scene_watched:   # the membrane comes from the forwarded joint_states bytes
            wanted = wanted | {self.joints_topic}
        for topic in set(self.forwarding) - wanted:
            self._unsubscribe(topic)
        for topic in (wanted & self.view.topics) - set(self.forwarding):
            publishers = self.get_publishers_info_by_topic(topic)
            if publishers:
                self.forwarding[topic] = self.side.create_subscription(
                    message_class(self.topic_types[topic]), topic, lambda _: None,
                    self._viewer_qos(topic, publishers), raw=True)
        if set(self.forwarding) - self.view.latched_topics:
            self.forwarder.resume()
        else:
            self.forwarder.pause()   # no wake-ups while no client watches

    def _viewer_qos(self, topic: str, publishers) -> QoSProfile:
        """Return the publishers' QoS, but best effort unless the topic is latched.

        A reliable reader acknowledges what it gets: for a viewer, that was a reply to every
        message a writer on the robot side had to take. A latched topic stays reliable, so
        a late client still gets its last message.
        """
        qos = qos_for(publishers, FORWARD_DEPTH)
        if topic not in self.view.latched_topics:
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        return qos

    def _forward_topics(self, topics) -> dict[str, bytes]:
        """Send what arrived on these forwarded topics, as it came, stamped on arrival.

        Return each topic's newest bytes, of those that had any.
        """
        sim_time = self.get_parameter('use_sim_time').value
        newest = {}
        for topic in topics:
            subscription = self.forwarding.get(topic)
            for data, info in take_all(subscription, raw=True) if subscription else ():
                self.view.forward(topic, data, arrival_ns(self, info, sim_time))
                newest[topic] = data
        return newest

    def _forward(self) -> None:
        """Forward every watched topic, then the membrane from the newest joints (the lane)."""
        with self._forwarding_lock:
            newest = self._forward_topics(list(self.forwarding))
            scene_watched = self.scene_watched
        self._forwards_since_scene += 1
        joints = newest.get(self.joints_topic)
        if scene_watched and joints and self._forwards_since_scene >= self._scene_every:
            self._forwards_since_scene = 0
            self._log_membrane(deserialize_message(joints, JointState))

    def _unsubscribe(self, topic: str) -> None:
        subscription = self.forwarding.pop(topic, None)
        if subscription is not None:
            self.side.destroy_subscription(subscription)

    def _log_membrane(self, joints: JointState) -> None:
        stamp = self.get_clock().now().nanoseconds
        self.view.membrane.log(self.scene.membrane(joint_positions(joints), stamp),
                               log_time=stamp)

    # Foxglove -> graph (called on the SDK's threads).
    def _on_client_message(self, topic: str, type_name: str, data: bytes) -> None:
        try:
            message = deserialize_message(data, message_class(type_name))
        except Exception as error:   # rclpy raises several types for malformed CDR
            self.view.refuse(f'client message on {topic} is not a valid {type_name} '
                              f'({type(error).__name__})')
            return
        self.client_publishers[topic].publish(message)

    def _on_refusal(self, reason: str) -> None:
        self.get_logger().warn(f'Foxglove client: {reason}', throttle_duration_sec=1.0)

    def _offered(self, name: str) -> tuple['OfferedService', object]:
        """Offer a Trigger service to clients: estop answers at once, the others when ROS does.

        The Foxglove SDK refuses a client's call ("Too many requests") while 32 of its
        calls are in a handler. An e-stop is sent and answered without waiting, and the
        other calls are capped at MAX_WAITING_CALLS, so an e-stop always finds a slot.
        """
        client = self.create_client(Trigger, name, qos_profile=ESTOP_SERVICE_QOS)
        resolved = self.resolve_service_name(name)

        def answered(response) -> None:
            if response is not None:
                self.get_logger().info(f'Foxglove client called {resolved}: {response.message}')

        def call(payload: bytes) -> bytes:
            deserialize_message(payload, Trigger.Request)   # raises on a malformed request
            if not client.service_is_ready():
                raise RuntimeError(f'{resolved} is not available (is its node running?)')
            if name == 'estop':
                client.call_async(Trigger.Request()).add_done_callback(
                    lambda future: answered(future.result()))
                return serialize_message(Trigger.Response(success=True, message=(
                    f'e-stop sent to {resolved}: estop_state shows the latch')))
            with self._waiting_lock:
                if self._waiting >= MAX_WAITING_CALLS:
                    raise RuntimeError(f'{resolved}: {self._waiting} calls are waiting for '
                                       'ROS answers; try again (an e-stop is never refused)')
                self._waiting += 1
            try:
                return serialize_message(self._wait_for_answer(client, resolved, answered))
            finally:
                with self._waiting_lock:
                    self._waiting -= 1
        return OfferedService(resolved, 'std_srvs/srv/Trigger', call), client

    @staticmethod
    def _wait_for_answer(client, resolved: str, answered) -> Trigger.Response:
        response = call_and_wait(client, Trigger.Request(), SERVICE_TIMEOUT_S)
        if response is None:
            raise TimeoutError(f'{resolved} did not answer within {SERVICE_TIMEOUT_S:g} s')
        answered(response)
        return response

    def finish(self) -> None:
        self.forwarder.close()
        self.view.stop()
        self.side.destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(FoxgloveServer, args)


if __name__ == '__main__':
    sys.exit(main())

"""The Foxglove WebSocket server of the live view, on the Foxglove SDK (no rclpy).

As foxglove_bridge does on a full install: every ROS topic is a channel with its ros2msg
schema and CDR messages, forwarded as the bytes DDS delivered (never deserialized here);
a topic is only worth subscribing to in ROS while a client subscribes to it, which
`wanted_topics` tells. Clients may publish on an allow-list of topics (cdr only) and call
the services they are offered; everything else is refused, counted, and told to the client.
The SDK runs its own threads: every callback into the node must be thread-safe.
"""

from collections.abc import Callable
from dataclasses import dataclass
import threading
from typing import Protocol

import foxglove
from foxglove import (
    Channel,
    MessageSchema,
    Parameter,
    ParameterType,
    Schema,
    Service,
    ServiceSchema,
)
from foxglove.channels import SceneUpdateChannel
from foxglove.websocket import Capability, ServerListener, StatusLevel

from flipper_control.bag.definitions import full_definition, service_definitions

ENCODING = 'cdr'
SCHEMA_ENCODING = 'ros2msg'
DEFAULT_PORT = 8765   # Foxglove's own default, as foxglove_bridge's
MAX_REFUSAL_CHARS = 300


class LiveViewError(RuntimeError):
    """The server cannot start (the port is taken, the host is not an address)."""


@dataclass(frozen=True)
class OfferedService:
    """A ROS service offered to clients: call(request CDR) returns the response CDR."""

    name: str
    type_name: str
    call: Callable[[bytes], bytes]


@dataclass(frozen=True)
class ClientTopic:
    topic: str
    type_name: str


class _Listener(ServerListener):
    def __init__(self, view: 'LiveView') -> None:
        self.view = view

    def on_subscribe(self, client, channel) -> None:
        self.view._subscribed(channel.topic, +1)

    def on_unsubscribe(self, client, channel) -> None:
        self.view._subscribed(channel.topic, -1)

    def on_client_advertise(self, client, channel) -> None:
        self.view._client_advertised(client.id, channel)

    def on_client_unadvertise(self, client, client_channel_id: int) -> None:
        self.view._client_channels.pop((client.id, client_channel_id), None)

    def on_message_data(self, client, client_channel_id: int, data: bytes) -> None:
        self.view._client_message(client.id, client_channel_id, data)

    def on_get_parameters(self, client, param_names: list[str],
                          request_id: str | None = None) -> list[Parameter]:
        return [_parameter(name, value) for name, value in self.view.parameters.get(param_names)]

    def on_set_parameters(self, client, parameters: list[Parameter],
                          request_id: str | None = None) -> list[Parameter]:
        now, refusals = self.view.parameters.set([(p.name, p.get_value()) for p in parameters])
        for refusal in refusals:
            self.view.refuse(f'parameter not set: {refusal}')
        return [_parameter(name, value) for name, value in now]


def _parameter(name: str, value) -> Parameter:
    """Build a Foxglove parameter; a float keeps its type (1.0 would read back as an int)."""
    if isinstance(value, float):
        return Parameter(name, value=value, type=ParameterType.Float64)
    if isinstance(value, list) and value and all(isinstance(v, float) for v in value):
        return Parameter(name, value=value, type=ParameterType.Float64Array)
    return Parameter(name, value=list(value) if isinstance(value, (list, tuple)) else value)


class ParameterAccess(Protocol):
    """Other nodes' parameters by `<node>.<parameter>` name (nodes/remote_parameters.py)."""

    def get(self, names: list[str]) -> list[tuple[str, object]]: ...

    def set(self, values: list[tuple[str, object]]) -> tuple[list[tuple[str, object]],
                                                             list[str]]: ...


class LiveView:
    """One Foxglove server: ROS topics as raw CDR channels, the robot's scene, operator input.

    on_client_message(topic, type_name, data) gets a client's message on an allowed topic;
    on_refusal(reason) each refused request; on_wanted_change() a change of wanted_topics;
    parameters serves the Parameters panel; broadcast_time gives clients the (sim) time.
    """

    def __init__(self, host: str, port: int, name: str, client_topics: dict[str, str],
                 on_client_message: Callable[[str, str, bytes], None],
                 on_refusal: Callable[[str], None],
                 on_wanted_change: Callable[[], None], scene_prefix: str,
                 parameters: ParameterAccess, sim_time: bool = False) -> None:
        self._lock = threading.Lock()
        self._channels: dict[str, Channel] = {}
        self._latched: dict[str, bytes | None] = {}
        self._subscribers: dict[str, int] = {}
        self._client_channels: dict[tuple[int, int], ClientTopic] = {}
        self.client_topics = client_topics      # topic -> the ROS type clients may publish
        self.on_client_message = on_client_message
        self.on_refusal = on_refusal
        self.on_wanted_change = on_wanted_change
        self.refused = 0
        self.parameters = parameters
        capabilities = [Capability.ClientPublish, Capability.Services, Capability.Parameters]
        try:
            self.server = foxglove.start_server(
                name=name, host=host, port=port, server_listener=_Listener(self),
                capabilities=capabilities + ([Capability.Time] if sim_time else []),
                supported_encodings=[ENCODING])
        except Exception as error:   # the SDK raises a bare RuntimeError (e.g. EADDRINUSE)
            raise LiveViewError(f'cannot serve Foxglove on {host}:{port}: {error}') from None
        self.host = host
        self.offered: set[str] = set()
        self.membrane = SceneUpdateChannel(f'{scene_prefix}/membrane')

    @property
    def url(self) -> str:
        return f'ws://{self.host}:{self.server.port}'

    def app_url(self) -> str:
        return self.server.app_url() or ''

    def broadcast_time(self, stamp_ns: int) -> None:
        """Give clients the graph's time (the /clock of a replay), so they show bag time."""
        self.server.broadcast_time(stamp_ns)

    # ROS topics -> channels.
    def add_topic(self, topic: str, type_name: str, latched: bool = False) -> None:
        """Advertise a ROS topic; latched (transient local) ones replay their last message."""
        schema = Schema(name=type_name, encoding=SCHEMA_ENCODING,
                        data=full_definition(type_name).encode())
        channel = Channel(topic, message_encoding=ENCODING, schema=schema)
        with self._lock:
            self._channels[topic] = channel
            if latched:
                self._latched[topic] = None

    def remove_topic(self, topic: str) -> None:
        with self._lock:
            channel = self._channels.pop(topic, None)
            self._latched.pop(topic, None)
        if channel is not None:
            channel.close()

    @property
    def topics(self) -> set[str]:
        with self._lock:
            return set(self._channels)

    @property
    def latched_topics(self) -> set[str]:
        with self._lock:
            return set(self._latched)

    def wanted_topics(self) -> set[str]:
        """Topics with at least one client subscribed, and latched ones (kept for late ones)."""
        with self._lock:
            return {t for t, n in self._subscribers.items() if n > 0} | set(self._latched)

    def forward(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Send one message's CDR bytes as they came (the hot path: no decoding)."""
        channel = self._channels.get(topic)
        if channel is None:
            return
        if topic in self._latched:
            self._latched[topic] = data
        channel.log(data, log_time=log_time_ns)

    def _subscribed(self, topic: str, change: int) -> None:
        with self._lock:
            self._subscribers[topic] = max(self._subscribers.get(topic, 0) + change, 0)
            last = self._latched.get(topic) if change > 0 else None
            channel = self._channels.get(topic)
        if last is not None and channel is not None:
            channel.log(last)   # a late subscriber gets the latched message, as in DDS
        self.on_wanted_change()

    # Clients -> ROS.
    def refuse(self, reason: str) -> None:
        """Tell the client (a status) and the log, with client-given text cut short."""
        if len(reason) > MAX_REFUSAL_CHARS:   # a 90 KB topic name must not come back whole
            reason = f'{reason[:MAX_REFUSAL_CHARS]}... (cut: {len(reason)} characters)'
        self.refused += 1
        self.server.publish_status(reason, StatusLevel.Warning)
        self.on_refusal(f'{reason} ({self.refused} refused so far)')

    def _client_advertised(self, client_id: int, channel) -> None:
        expected = self.client_topics.get(channel.topic)
        if expected is None:
            allowed = ', '.join(sorted(self.client_topics)) or 'none'
            return self.refuse(f'client publishing on {channel.topic} refused: allowed '
                                f'topics are {allowed}')
        if channel.encoding != ENCODING or channel.schema_name != expected:
            return self.refuse(
                f'client channel on {channel.topic} refused: it must be {expected} in '
                f'{ENCODING}, not {channel.schema_name or "?"} in {channel.encoding}')
        self._client_channels[(client_id, channel.id)] = ClientTopic(channel.topic, expected)

    def _client_message(self, client_id: int, channel_id: int, data: bytes) -> None:
        target = self._client_channels.get((client_id, channel_id))
        if target is None:
            return self.refuse(f'message on unadvertised or refused client channel {channel_id}')
        self.on_client_message(target.topic, target.type_name, bytes(data))

    def offer(self, service: OfferedService) -> None:
        """Advertise a service to clients (once its ROS server is there)."""
        self.server.add_services([self._service(service)])
        self.offered.add(service.name)

    def withdraw(self, name: str) -> None:
        """Stop advertising a service whose ROS server went away."""
        self.server.remove_services([name])
        self.offered.discard(name)

    def _service(self, offered: OfferedService) -> Service:
        request, response = service_definitions(offered.type_name)

        def message_schema(part: str, text: str) -> MessageSchema:
            return MessageSchema(encoding=ENCODING, schema=Schema(
                name=f'{offered.type_name}_{part}', encoding=SCHEMA_ENCODING, data=text.encode()))

        def handle(call) -> bytes:
            if call.encoding != ENCODING:
                self.refuse(f'{offered.name} called with encoding {call.encoding!r}; '
                             f'only {ENCODING} is served')
                raise ValueError(f'encoding {call.encoding!r} is not served; use {ENCODING}')
            return offered.call(bytes(call.payload))

        return Service(offered.name, handler=handle, schema=ServiceSchema(
            offered.type_name, request=message_schema('Request', request),
            response=message_schema('Response', response)))

    def stop(self) -> None:
        self.server.stop()
        for channel in [*self._channels.values(), self.membrane]:
            channel.close()

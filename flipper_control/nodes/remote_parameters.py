"""Other nodes' parameters through their own parameter services, for Foxglove's Parameters panel.

Names are foxglove_bridge's: `<node's fully qualified name>.<parameter>`
(`/servo_driver.command_timeout_s`). A set goes to the node's own set_parameters service,
so its validation, read-only rules and e-stop rules decide; a refusal comes back with the
node's reason. Clients are made on the node's executor thread (sync_nodes, from its
discovery timer); get and set run on the Foxglove SDK's threads and wait on the answers.
"""

from collections.abc import Iterable

from rcl_interfaces.msg import Parameter as ParameterMessage
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python

from flipper_control.nodes.common import call_and_wait

CALL_TIMEOUT_S = 2.0
ARRAY_OF = {ParameterType.PARAMETER_DOUBLE_ARRAY: float,
            ParameterType.PARAMETER_INTEGER_ARRAY: int}


class RemoteParameters:
    """The parameters of the nodes in one namespace, read and set through their services."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.clients: dict[str, tuple] = {}   # node FQN -> (list, get, set) service clients
        self.types: dict[str, int] = {}       # 'fqn.name' -> ParameterType, from the last get

    def sync_nodes(self) -> None:
        """Make clients for the namespace's nodes that serve parameters (executor thread)."""
        namespace = self.node.get_namespace()
        for name, node_namespace in self.node.get_node_names_and_namespaces():
            fqn = f'{node_namespace.rstrip("/")}/{name}'
            if node_namespace != namespace or name.startswith('_') or fqn in self.clients:
                continue
            self.clients[fqn] = tuple(self.node.create_client(kind, f'{fqn}/{service}')
                                      for kind, service in ((ListParameters, 'list_parameters'),
                                                            (GetParameters, 'get_parameters'),
                                                            (SetParameters, 'set_parameters')))

    def get(self, names: Iterable[str]) -> list[tuple[str, object]]:
        """Return (name, value) of the named parameters; every parameter for no names."""
        wanted = self._by_node(names)
        found = []
        for fqn, (lister, getter, _) in list(self.clients.items()):
            if wanted and fqn not in wanted:
                continue
            params = wanted.get(fqn) or self._list(lister)
            answer = _call(getter, GetParameters.Request(names=params)) if params else None
            for param, value in zip(params, answer.values if answer else ()):
                if value.type != ParameterType.PARAMETER_NOT_SET:
                    self.types[f'{fqn}.{param}'] = value.type
                    found.append((f'{fqn}.{param}', parameter_value_to_python(value)))
        return found

    def set(self, values: list[tuple[str, object]]) -> tuple[list[tuple[str, object]], list[str]]:
        """Set each through its node; return the values now in force and each refusal."""
        grouped = self._by_node(name for name, _ in values)
        refusals = [f'{name}: not a /<node>.<parameter> name' for name, _ in values
                    if name.partition('.')[0] not in grouped]
        for fqn, params in grouped.items():
            setter = self.clients.get(fqn, (None, None, None))[2]
            messages, problems = self._messages(fqn, params, dict(values))
            refusals += problems
            answer = _call(setter, SetParameters.Request(parameters=messages)) if (
                setter and messages) else None
            if setter is None:
                refusals.append(f'{fqn}: no such node serves parameters here')
            elif messages and answer is None:
                refusals.append(f'{fqn} did not answer within {CALL_TIMEOUT_S:g} s')
            for message, result in zip(messages, answer.results if answer else ()):
                if not result.successful:
                    refusals.append(f'{fqn}.{message.name}: {result.reason or "refused"}')
        return self.get(name for name, _ in values), refusals

    def _messages(self, fqn: str, params: list[str],
                  values: dict) -> tuple[list[ParameterMessage], list[str]]:
        """Build the set requests, each in the parameter's declared type where it is known."""
        messages, problems = [], []
        for param in params:
            value, kind = values[f'{fqn}.{param}'], self.types.get(f'{fqn}.{param}')
            if kind == ParameterType.PARAMETER_DOUBLE and isinstance(value, int):
                value = float(value)   # Foxglove sends a whole-valued number as an integer
            elif kind in ARRAY_OF and isinstance(value, list):
                value = [ARRAY_OF[kind](v) for v in value]
            try:
                messages.append(Parameter(param, value=value).to_parameter_msg())
            except (TypeError, ValueError) as error:
                problems.append(f'{fqn}.{param}: {value!r} is not a parameter value ({error})')
        return messages, problems

    def _list(self, lister) -> list[str]:
        answer = _call(lister, ListParameters.Request())
        return list(answer.result.names) if answer else []

    @staticmethod
    def _by_node(names: Iterable[str]) -> dict[str, list[str]]:
        grouped: dict[str, list[str]] = {}
        for name in names:
            fqn, _, param = name.partition('.')   # a node name has no dot; a parameter may
            if fqn.startswith('/') and param:
                grouped.setdefault(fqn, []).append(param)
        return grouped


def _call(client, request):
    """Call a node's parameter service and wait for its answer; None if it is not there."""
    return call_and_wait(client, request, CALL_TIMEOUT_S) if client.service_is_ready() else None

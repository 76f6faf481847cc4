"""Every interface type of flipper_interfaces_msgs imports, serializes and keeps its values."""

import importlib
from pathlib import Path

import pytest
from rclpy.serialization import deserialize_message, serialize_message

pytestmark = pytest.mark.install   # the generated message classes

SOURCE = Path(__file__).resolve().parents[1] / 'flipper_interfaces_msgs'
PARTS = {'msg': [''], 'srv': ['Request', 'Response'], 'action': ['Goal', 'Result', 'Feedback']}


def _interface_types():
    for kind, parts in PARTS.items():
        module = importlib.import_module(f'flipper_interfaces_msgs.{kind}')
        for path in sorted((SOURCE / kind).glob(f'*.{kind}')):
            base = getattr(module, path.stem)
            for part in parts:
                yield pytest.param(getattr(base, part) if part else base,
                                   id=f'{kind}/{path.stem}{"." + part if part else ""}')


def _fill_non_default(message) -> None:
    """Give every scalar field a distinctive non-default value (nested messages recursed)."""
    for index, (name, type_name) in enumerate(message.get_fields_and_field_types().items()):
        value = getattr(message, name)
        if type_name in ('double', 'float'):
            setattr(message, name, 0.5 + index)
        elif type_name.startswith(('uint', 'int', 'octet')):
            setattr(message, name, index + 1)
        elif type_name == 'boolean':
            setattr(message, name, True)
        elif type_name == 'string':
            setattr(message, name, f'value {index}')
        elif type_name.startswith('double['):
            setattr(message, name, [0.25 * (i + index) for i in range(len(value))])
        elif hasattr(value, 'get_fields_and_field_types'):
            _fill_non_default(value)


@pytest.mark.parametrize('message_type', list(_interface_types()))
def test_type_serializes_and_deserializes(message_type):
    message = message_type()
    _fill_non_default(message)
    restored = deserialize_message(serialize_message(message), message_type)
    assert restored == message
    assert restored != message_type() or not message.get_fields_and_field_types()


def test_constants_exist_with_contract_values():
    from flipper_control.gait import params
    from flipper_control.phases import Phase
    from flipper_interfaces_msgs.msg import FlipperCommand, FlipperEstimate, GaitParams

    # The plain-Python cores' copies of the contract (phases.py, gait/params.py) match it.
    assert {name: getattr(FlipperCommand, f'PHASE_{name}') for name in Phase.__members__} == {
        name: int(phase) for name, phase in Phase.__members__.items()}
    assert {n for n in vars(FlipperCommand) if n.startswith('PHASE_')} == {
        f'PHASE_{name}' for name in Phase.__members__}
    assert [GaitParams.MODE_STOP, GaitParams.MODE_SWIM, GaitParams.MODE_HOLD] == [
        params.MODE_STOP, params.MODE_SWIM, params.MODE_HOLD]
    assert [FlipperEstimate.SOURCE_COMMANDED, FlipperEstimate.SOURCE_MEASURED] == [0, 1]


def test_side_estimate_has_four_element_arrays():
    from flipper_interfaces_msgs.msg import FlipperSideEstimate

    estimate = FlipperSideEstimate()
    for name in ('toe_angles', 'sub_areas', 'tip_gaps', 'membrane_tension'):
        assert len(getattr(estimate, name)) == 4, name

"""foxglove/flipper_layout.json: current, and every topic, field and service in it is real."""

import json
import re

import pytest

from flipper_control.nodes.foxglove_server import CLIENT_TOPIC_TYPES, TRIGGER_SERVICES
from flipper_control.viewer.layout import layout_file, layout_json
from flipper_interfaces_msgs.msg import FlipperEstimate, GaitState

pytestmark = pytest.mark.install

MESSAGE_TYPES = {'/flipper/estimate': FlipperEstimate, '/flipper/gait_state': GaitState}
PATH = re.compile(r'^(?P<topic>/[\w/]+?)(\{(?P<field>\w+)==(?P<value>\d+)\})?'
                  r'(?P<fields>(\.\w+)*)$')


def _strings(node, key: str) -> list[str]:
    """Every value of a key anywhere in the layout."""
    if isinstance(node, dict):
        found = [node[key]] if isinstance(node.get(key), str) else []
        return found + [s for value in node.values() for s in _strings(value, key)]
    if isinstance(node, list):
        return [s for item in node for s in _strings(item, key)]
    return []


def _field_type(message_class, fields: list[str]):
    """Follow field names through nested message types; fail on one that does not exist."""
    message = message_class()
    for name in fields:
        assert name in message.get_fields_and_field_types(), f'{type(message).__name__}.{name}'
        message = getattr(message, name)
    return message


def test_the_checked_in_layout_is_what_the_code_builds():
    assert layout_file().read_text() == layout_json(), (
        'stale: python -m flipper_control.viewer.layout --out foxglove/flipper_layout.json')


def test_every_plotted_path_names_a_real_field_and_source():
    layout = json.loads(layout_file().read_text())
    paths = _strings(layout, 'value')
    assert len(paths) >= 14
    for path in paths:
        match = PATH.match(path)
        assert match, path
        message_class = MESSAGE_TYPES[match['topic']]
        leaf = _field_type(message_class, match['fields'].lstrip('.').split('.'))
        assert isinstance(leaf, (int, float)), path
        if match['field']:
            assert match['field'] == 'source'
            assert int(match['value']) in (FlipperEstimate.SOURCE_COMMANDED,
                                           FlipperEstimate.SOURCE_MEASURED)


def test_the_operator_panels_use_what_foxglove_server_offers():
    layout = json.loads(layout_file().read_text())
    services = set(_strings(layout, 'serviceName'))
    assert services == {f'/{name}' for name in TRIGGER_SERVICES}
    assert set(_strings(layout, 'panelType')) >= {'ThreeDee', 'Plot', 'Teleop', 'ServiceCall',
                                                   'DiagnosticsSummary', 'StateTransitions'}
    teleop = [t for t in _strings(layout, 'topic') if t == '/cmd_vel']
    assert teleop and 'cmd_vel' in CLIENT_TOPIC_TYPES
    assert '/robot_description' in _strings(layout, 'topic')

"""rosbag2's offered_qos_profiles, as Jazzy writes (v9) and reads (v8 and v9) them.

rosbag2_storage (qos.cpp) in metadata.yaml version 9: a YAML list of maps with history,
depth, reliability, durability, deadline, lifespan, liveliness, liveliness_lease_duration
and avoid_ros_namespace_conventions; policies by name (keep_last, reliable, volatile,
automatic ...), durations as {sec, nsec}. Version 8 and earlier: the same keys in a YAML
string, policies as the rmw enum integers. The MCAP channel metadata holds the list as a
YAML string in either version. An infinite duration is rmw's 9223372036 s 854775807 ns.
"""

from collections.abc import Mapping
from typing import Any

import yaml

from flipper_control.bag.errors import BagError
from flipper_control.yaml_file import safe_load

INFINITE_NS = 9223372036 * 10**9 + 854775807
POLICY_KEYS = ('history', 'reliability', 'durability', 'liveliness')
DURATION_KEYS = ('deadline', 'lifespan', 'liveliness_lease_duration')
# rmw's enum values (rmw/types.h) for the v8 integer form, by policy.
POLICY_NAMES = {
    'history': ('system_default', 'keep_last', 'keep_all', 'unknown'),
    'reliability': ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available'),
    'durability': ('system_default', 'transient_local', 'volatile', 'unknown',
                   'best_available'),
    'liveliness': ('system_default', 'automatic', 'deprecated', 'manual_by_topic', 'unknown',
                   'best_available'),
}
QosDict = dict[str, Any]


def qos_entry(history: str, depth: int, reliability: str, durability: str,
              deadline_ns: int = INFINITE_NS, lifespan_ns: int = INFINITE_NS,
              liveliness: str = 'automatic', liveliness_lease_ns: int = INFINITE_NS,
              avoid_ros_namespace_conventions: bool = False) -> QosDict:
    """One v9 profile from policy names (any case) and durations in ns."""
    entry = {'history': history.lower(), 'depth': int(depth),
             'reliability': reliability.lower(), 'durability': durability.lower(),
             'deadline': _duration(deadline_ns), 'lifespan': _duration(lifespan_ns),
             'liveliness': liveliness.lower(),
             'liveliness_lease_duration': _duration(liveliness_lease_ns),
             'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions)}
    for key in POLICY_KEYS:
        if entry[key] not in POLICY_NAMES[key]:
            raise BagError(f'QoS {key} {entry[key]!r} is not one of {POLICY_NAMES[key]}')
    return entry


def _duration(nanoseconds: int) -> dict[str, int]:
    nanoseconds = min(int(nanoseconds), INFINITE_NS)
    return {'sec': nanoseconds // 10**9, 'nsec': nanoseconds % 10**9}


def dump_channel_qos(profiles: list[QosDict]) -> str:
    """Write the MCAP channel metadata text: the list as a YAML string (none: '')."""
    return yaml.safe_dump(profiles, sort_keys=False).strip() if profiles else ''


def parse_offered_qos(value: object) -> list[QosDict]:
    """Profiles from metadata.yaml (v9 list or v8 string) or channel metadata (string).

    Raise BagError for text that is not a list of QoS maps.
    """
    if value in (None, '', []):
        return []
    if isinstance(value, str):
        try:
            value = safe_load(value)
        except yaml.YAMLError as error:
            raise BagError(f'offered_qos_profiles is not YAML: {error}') from error
    if not isinstance(value, list) or not all(isinstance(v, Mapping) for v in value):
        raise BagError(f'offered_qos_profiles must be a list of QoS maps, got {value!r}')
    return [_normalised(dict(v)) for v in value]


def _normalised(raw: dict) -> QosDict:
    """Integers (v8) to names, durations checked; the v9 form."""
    entry = dict(raw)
    for key in POLICY_KEYS:
        value = entry.get(key, 'system_default')
        if isinstance(value, int) and not isinstance(value, bool):
            names = POLICY_NAMES[key]
            value = names[value] if 0 <= value < len(names) else 'unknown'
        entry[key] = str(value).lower()
    for key in DURATION_KEYS:
        duration = entry.get(key) or {'sec': 0, 'nsec': 0}
        if not isinstance(duration, Mapping) or not {'sec', 'nsec'} <= set(duration):
            raise BagError(f'QoS {key} must be {{sec, nsec}}, got {duration!r}')
        entry[key] = {'sec': int(duration['sec']), 'nsec': int(duration['nsec'])}
    entry['depth'] = int(entry.get('depth', 0))
    entry['avoid_ros_namespace_conventions'] = bool(
        entry.get('avoid_ros_namespace_conventions', False))
    return entry


def playback_policies(profiles: list[QosDict]) -> tuple[str, str]:
    """(reliability, durability) to replay with, adapted to the recorded offers.

    As `ros2 bag play` adapts: reliable unless some publisher offered best effort,
    transient_local only if every publisher offered it; no record: reliable, volatile.
    """
    reliability = 'best_effort' if any(
        p['reliability'] == 'best_effort' for p in profiles) else 'reliable'
    durability = 'transient_local' if profiles and all(
        p['durability'] == 'transient_local' for p in profiles) else 'volatile'
    return reliability, durability

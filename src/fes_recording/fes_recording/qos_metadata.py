"""
The ``offered_qos_profiles`` channel metadata of rosbag2 (YAML), written and read back.

A profile is a plain dict: ``history``, ``reliability``, ``durability`` and ``liveliness`` as
lower-case policy names (``keep_last``, ``reliable``, ``transient_local``, ``automatic``, the
rosbag2 Jazzy spelling), ``depth``, the durations ``deadline_ns``, ``lifespan_ns`` and
``liveliness_lease_duration_ns``, and ``avoid_ros_namespace_conventions``.
"""

from typing import Dict, List, Mapping, Sequence

from fes_common.parameter_files import load_yaml

NS_PER_S = 1_000_000_000
DURATION_KEYS = ('deadline', 'lifespan', 'liveliness_lease_duration')


def profiles_to_yaml(profiles: Sequence[Mapping[str, object]]) -> str:
    """Return the YAML list rosbag2 stores as ``offered_qos_profiles``, one item per publisher."""
    lines: List[str] = []
    for profile in profiles:
        lines.append(f"- history: {profile['history']}")
        lines.append(f"  depth: {int(profile['depth'])}")
        lines.append(f"  reliability: {profile['reliability']}")
        lines.append(f"  durability: {profile['durability']}")
        for key in DURATION_KEYS[:2]:
            _append_duration(lines, key, int(profile[f'{key}_ns']))
        lines.append(f"  liveliness: {profile['liveliness']}")
        _append_duration(lines, DURATION_KEYS[2], int(profile[f'{DURATION_KEYS[2]}_ns']))
        avoid = 'true' if profile['avoid_ros_namespace_conventions'] else 'false'
        lines.append(f'  avoid_ros_namespace_conventions: {avoid}')
    return '\n'.join(lines) + '\n' if lines else ''


def _append_duration(lines: List[str], key: str, total_ns: int) -> None:
    """Append a ``key: {sec, nsec}`` block (rmw_time_t) for a duration in nanoseconds."""
    lines.append(f'  {key}:')
    lines.append(f'    sec: {total_ns // NS_PER_S}')
    lines.append(f'    nsec: {total_ns % NS_PER_S}')


def profiles_from_yaml(text: str) -> List[Dict[str, object]]:
    """Parse ``offered_qos_profiles`` YAML back into profile dicts (durations in ns)."""
    items = load_yaml(text) if text.strip() else []
    if not isinstance(items, list):
        raise ValueError('offered_qos_profiles is not a YAML list')
    profiles: List[Dict[str, object]] = []
    for item in items:
        profile: Dict[str, object] = {
            'history': str(item['history']).lower(),
            'depth': int(item['depth']),
            'reliability': str(item['reliability']).lower(),
            'durability': str(item['durability']).lower(),
            'liveliness': str(item['liveliness']).lower(),
            'avoid_ros_namespace_conventions': bool(item['avoid_ros_namespace_conventions']),
        }
        for key in DURATION_KEYS:
            duration = item[key]
            profile[f'{key}_ns'] = int(duration['sec']) * NS_PER_S + int(duration['nsec'])
        profiles.append(profile)
    return profiles

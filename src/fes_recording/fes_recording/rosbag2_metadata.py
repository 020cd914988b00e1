"""
rosbag2's bag metadata (``ros2 bag info``), version 9 as rosbag2 Jazzy writes it.

rosbag2's MCAP storage plugin stores it in every file as a metadata record named ``rosbag2``
whose one key, ``serialized_metadata``, is the YAML of the bag's BagMetadata; a bag directory
also holds it as ``metadata.yaml`` under the key ``rosbag2_bagfile_information``. Times are
``{nanoseconds_since_epoch: N}``, durations ``{nanoseconds: N}``, and from version 9 a topic's
``offered_qos_profiles`` is a YAML list of profiles (not a string).
"""

import dataclasses
import os
from typing import Dict, List, Mapping, Optional, Sequence

from fes_common.parameter_files import load_yaml
import yaml

VERSION = 9
RECORD_NAME = 'rosbag2'
RECORD_KEY = 'serialized_metadata'
BAG_FILE_KEY = 'rosbag2_bagfile_information'
METADATA_FILE = 'metadata.yaml'
STORAGE_ID = 'mcap'
SERIALIZATION_FORMAT = 'cdr'
# The stack is built on ROS 2 Jazzy; rosbag2 takes the distribution from ROS_DISTRO.
DEFAULT_DISTRO = 'jazzy'


@dataclasses.dataclass
class FileSpan:
    """One file of a bag: its path relative to the bag, and what it holds."""

    path: str
    start_ns: int
    duration_ns: int
    message_count: int


@dataclasses.dataclass
class TopicCount:
    """One recorded topic and how many messages of it the bag holds."""

    name: str
    type_name: str
    qos_profiles: List[Mapping[str, object]]      # fes_recording.qos_metadata dicts
    type_hash: str
    message_count: int


def _qos(profile: Mapping[str, object]) -> Dict[str, object]:
    def duration(total_ns: int) -> Dict[str, int]:
        return {'sec': int(total_ns) // 1_000_000_000, 'nsec': int(total_ns) % 1_000_000_000}
    return {
        'history': profile['history'], 'depth': int(profile['depth']),
        'reliability': profile['reliability'], 'durability': profile['durability'],
        'deadline': duration(profile['deadline_ns']),
        'lifespan': duration(profile['lifespan_ns']),
        'liveliness': profile['liveliness'],
        'liveliness_lease_duration': duration(profile['liveliness_lease_duration_ns']),
        'avoid_ros_namespace_conventions': bool(profile['avoid_ros_namespace_conventions']),
    }


def bag_metadata(files: Sequence[FileSpan], topics: Sequence[TopicCount],
                 custom_data: Optional[Mapping[str, str]] = None,
                 ros_distro: Optional[str] = None) -> Dict[str, object]:
    """Return the BagMetadata of a bag made of ``files`` (in order) holding ``topics``."""
    used = [f for f in files if f.message_count]
    start = min((f.start_ns for f in used), default=0)
    end = max((f.start_ns + f.duration_ns for f in used), default=0)
    return {
        'version': VERSION,
        'storage_identifier': STORAGE_ID,
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(t.message_count for t in topics),
        'topics_with_message_count': [{
            'topic_metadata': {
                'name': t.name, 'type': t.type_name,
                'serialization_format': SERIALIZATION_FORMAT,
                'offered_qos_profiles': [_qos(p) for p in t.qos_profiles],
                'type_description_hash': t.type_hash,
            },
            'message_count': t.message_count,
        } for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': [{'path': f.path, 'starting_time': {'nanoseconds_since_epoch': f.start_ns},
                   'duration': {'nanoseconds': f.duration_ns},
                   'message_count': f.message_count} for f in files],
        'custom_data': dict(custom_data or {}),
        'ros_distro': ros_distro or os.environ.get('ROS_DISTRO') or DEFAULT_DISTRO,
    }


def record_entries(metadata: Mapping[str, object]) -> Dict[str, str]:
    """Return the entries of the ``rosbag2`` MCAP metadata record."""
    return {RECORD_KEY: yaml.safe_dump(dict(metadata), sort_keys=False)}


def metadata_file_text(metadata: Mapping[str, object]) -> str:
    """Return the ``metadata.yaml`` of a bag directory."""
    return yaml.safe_dump({BAG_FILE_KEY: dict(metadata)}, sort_keys=False)


def parse_record(entries: Mapping[str, str]) -> Dict[str, object]:
    """Return the BagMetadata of a ``rosbag2`` record (ValueError if it has none)."""
    if RECORD_KEY not in entries:
        raise ValueError(f"the {RECORD_NAME} record has no '{RECORD_KEY}'")
    parsed = load_yaml(entries[RECORD_KEY])
    if not isinstance(parsed, dict) or 'version' not in parsed:
        raise ValueError(f'the {RECORD_NAME} record holds no bag metadata')
    return parsed

"""
The ros2msg schema text of a message type, with every dependency, as rosbag2 writes it.

rosbag2's MCAP convention: the type's own .msg text, then for each type it uses (recursively,
each once, in order of first use) a line of 80 '=' characters, a line ``MSG: pkg/Type`` and that
type's .msg text. The .msg files come from the installed packages (ament index), so the schema
is the exact definition the publishers were built from.
"""

import importlib
import pathlib
import re
from typing import Callable, Dict, List, Optional

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError

SEPARATOR = '=' * 80
PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
))
# A field line: type (with optional array/bound suffix), then a name; constants have '='.
_FIELD = re.compile(r'^\s*([A-Za-z0-9_/]+)(?:<=\d+)?(?:\[[^\]]*\])?\s+([A-Za-z0-9_]+)')


class SchemaError(LookupError):
    """A message type whose .msg definition cannot be found."""


def split_type_name(type_name: str) -> tuple:
    """Split ``pkg/msg/Type`` or ``pkg/Type`` into (package, Type)."""
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise SchemaError(f"'{type_name}' is not a message type name (pkg/msg/Type)")


def find_msg_file(package: str, name: str) -> pathlib.Path:
    """Return the installed .msg file of ``package/name`` (ament index)."""
    try:
        share = pathlib.Path(get_package_share_directory(package))
    except (PackageNotFoundError, ValueError) as error:
        raise SchemaError(f"package '{package}' is not installed: {error}") from None
    path = share / 'msg' / f'{name}.msg'
    if not path.is_file():
        raise SchemaError(f'{path} does not exist (type {package}/{name})')
    return path


def dependencies(msg_text: str, package: str) -> List[str]:
    """
    List the non-primitive types used by the fields of a .msg text, as ``pkg/Type``.

    A type without a package is of the same package (rosidl's rule). Constants need no
    special case: their types are always primitive.
    """
    found: List[str] = []
    for raw_line in msg_text.splitlines():
        line = raw_line.split('#', 1)[0]
        match = _FIELD.match(line)
        if match is None:
            continue
        base = match.group(1)
        if base in PRIMITIVE_TYPES:
            continue
        full = base if '/' in base else f'{package}/{base}'
        if full not in found:
            found.append(full)
    return found


def ros2msg_schema(type_name: str,
                   read_definition: Optional[Callable[[str, str], str]] = None) -> str:
    """
    Return the full ros2msg schema text of ``type_name`` (``pkg/msg/Type``).

    ``read_definition(package, name)`` returns a type's .msg text; by default it reads the
    installed file. Raises SchemaError if any type in the tree has no definition.
    """
    reader = read_definition or (lambda pkg, name: find_msg_file(pkg, name).read_text())
    package, name = split_type_name(type_name)
    top_text = reader(package, name)
    sections: List[str] = [top_text.rstrip('\n')]
    seen: Dict[str, bool] = {f'{package}/{name}': True}
    pending = dependencies(top_text, package)
    while pending:
        dependency = pending.pop(0)
        if dependency in seen:
            continue
        seen[dependency] = True
        dep_package, dep_name = split_type_name(dependency)
        text = reader(dep_package, dep_name)
        sections.append(f'{SEPARATOR}\nMSG: {dependency}\n{text.rstrip(chr(10))}')
        pending.extend(d for d in dependencies(text, dep_package) if d not in seen)
    return '\n'.join(sections) + '\n'


def import_message_class(type_name: str) -> type:
    """Import the Python class of ``pkg/msg/Type`` (its type support, for raw pub/sub)."""
    package, name = split_type_name(type_name)
    return getattr(importlib.import_module(f'{package}.msg'), name)

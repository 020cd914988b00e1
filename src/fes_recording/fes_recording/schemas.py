"""
The ros2msg schema text of a message type, with every dependency, as rosbag2 writes it.

rosbag2's MCAP convention: the type's own .msg text, then for each type it uses (recursively,
each once, in order of first use) a line of 80 '=' characters, a line ``MSG: pkg/Type`` and that
type's .msg text. The .msg files come from the installed packages (ament index), so the schema
is the exact definition the publishers were built from.
"""

import dataclasses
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
# A field line: type (string bound, array suffix), a name; a constant has '=' after its name.
_FIELD = re.compile(r'^\s*([A-Za-z0-9_/]+)(?:<=\d+)?(\[(?:<=)?(\d*)\])?\s+([A-Za-z0-9_]+)\s*(=)?')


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


@dataclasses.dataclass(frozen=True)
class Field:
    """One field of a message definition."""

    name: str
    type_name: str          # a primitive ('float64', 'string', ...) or 'pkg/Type'
    length: Optional[int]   # None: one value; -1: a sequence (bounded or not); n: an array of n


def fields(msg_text: str, package: str) -> List[Field]:
    """
    Return the fields of a .msg text in order (constants are not fields).

    A type without a package is of the same package (rosidl's rule); ``pkg/msg/Type`` is
    written ``pkg/Type``.
    """
    found: List[Field] = []
    for raw_line in msg_text.splitlines():
        match = _FIELD.match(raw_line.split('#', 1)[0])
        if match is None or match.group(5):
            continue
        base, suffix, size, name = match.group(1), match.group(2), match.group(3), match.group(4)
        if base not in PRIMITIVE_TYPES:
            parts = base.split('/')
            base = f'{package}/{base}' if len(parts) == 1 else f'{parts[0]}/{parts[-1]}'
        length = None if suffix is None else (int(size) if size and '<' not in suffix else -1)
        found.append(Field(name, base, length))
    return found


def dependencies(msg_text: str, package: str) -> List[str]:
    """List the non-primitive types used by the fields of a .msg text, as ``pkg/Type``."""
    found: List[str] = []
    for field in fields(msg_text, package):
        if field.type_name not in PRIMITIVE_TYPES and field.type_name not in found:
            found.append(field.type_name)
    return found


def definitions(schema_text: str, type_name: str) -> Dict[str, List[Field]]:
    """Return the fields of every type in a ros2msg schema, by ``pkg/Type``."""
    package, name = split_type_name(type_name)
    sections = schema_text.split(SEPARATOR + '\n')
    found = {f'{package}/{name}': fields(sections[0], package)}
    for section in sections[1:]:
        header, _, text = section.partition('\n')
        if not header.startswith('MSG: '):
            raise SchemaError(f"a schema section starts with '{header}', not 'MSG: pkg/Type'")
        dep_package, dep_name = split_type_name(header[len('MSG: '):].strip())
        found[f'{dep_package}/{dep_name}'] = fields(text, dep_package)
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

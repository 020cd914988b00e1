"""
Write a flat controller parameter mapping as a ros__parameters YAML file the nodes load.

The file has the layout of fes_control's config/controllers/controllers.yaml: one ``/**`` block
(so the supervisor reads the same sit_down thresholds), groups nested by their dotted names,
and a comment block at the top. Values are written as JSON scalars (valid YAML): floats keep
their decimal point, so a double parameter is never read back as an integer.
"""

import json
import math
import pathlib
from typing import Dict, List, Mapping, Sequence, Union

Tree = Dict[str, Union['Tree', object]]


def nest(values: Mapping[str, object]) -> Tree:
    """Return dotted names (``onzoff.left.ox_low_deg``) as nested groups."""
    tree: Tree = {}
    for key, value in values.items():
        *groups, name = key.split('.')
        node = tree
        for group in groups:
            child = node.setdefault(group, {})
            if not isinstance(child, dict):
                raise ValueError(f'parameter {key!r} lies under the value {group!r}')
            node = child
        if name in node:
            raise ValueError(f'parameter {key!r} is also a group')
        node[name] = value
    return tree


def scalar(value: object) -> str:
    """Return ``value`` as a YAML scalar or flow list."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str, list, tuple)):
        raise ValueError(f'cannot write {value!r} as a controller parameter')
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(scalar(item) for item in value) + ']'
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f'cannot write the non-finite value {value} as a parameter')
    return json.dumps(value)


def emit(tree: Tree, indent: int, notes: Mapping[str, str], prefix: str = '') -> List[str]:
    """Return the YAML lines of ``tree``; ``notes[dotted name]`` becomes that line's comment."""
    lines = []
    for key, value in tree.items():
        name = prefix + key
        pad = ' ' * indent
        if isinstance(value, dict):
            lines.append(f'{pad}{key}:')
            lines.extend(emit(value, indent + 2, notes, name + '.'))
        else:
            note = f'  # {notes[name]}' if name in notes else ''
            lines.append(f'{pad}{key}: {scalar(value)}{note}')
    return lines


def write(path: Union[str, pathlib.Path], values: Mapping[str, object],
          header: Sequence[str] = (), notes: Mapping[str, str] = {}) -> pathlib.Path:
    """Write ``values`` under ``/**: ros__parameters:`` with ``header`` as leading comments."""
    path = pathlib.Path(path)
    lines = [f'# {line}'.rstrip() for line in header]
    lines += ['/**:', '  ros__parameters:']
    lines += emit(nest(values), 4, notes)
    path.write_text('\n'.join(lines) + '\n')
    return path

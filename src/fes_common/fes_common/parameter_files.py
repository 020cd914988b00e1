"""YAML as the stack reads it, and a node's parameters from ros__parameters text (flat)."""

from typing import Dict, Mapping

import yaml

# libyaml's parser when PyYAML has it (the same types: the constructor is the safe one); about
# ten times faster than the pure-Python one, which was a sixth of an offline replay.
_SAFE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def load_yaml(text: str) -> object:
    """Return the YAML document in ``text``, as ``yaml.safe_load`` would."""
    return yaml.load(text, Loader=_SAFE_LOADER)


def flatten(tree: Mapping[str, object], prefix: str = '') -> Dict[str, object]:
    """Flatten nested parameter groups into dotted names (``onzoff.left.a_deg``)."""
    flat: Dict[str, object] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def node_parameters(text: str, node_name: str) -> Dict[str, object]:
    """
    Return the parameters a node named ``node_name`` gets from a ros__parameters YAML text.

    As rcl applies a params file: the ``/**`` block first, then the node's own block (by plain
    or fully qualified name), later keys overriding earlier ones.
    """
    document = load_yaml(text) or {}
    if not isinstance(document, Mapping):
        raise ValueError('a parameter file must be a YAML mapping of node names')
    merged: Dict[str, object] = {}
    base = node_name.rsplit('/', 1)[-1]
    for key in ('/**', base, '/' + base, node_name):
        block = document.get(key)
        if isinstance(block, Mapping) and isinstance(block.get('ros__parameters'), Mapping):
            merged.update(flatten(block['ros__parameters']))
    return merged

"""Controller parameters for a replay: from ros__parameters YAML text, as one flat mapping."""

from typing import Dict, Mapping

import yaml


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
    document = yaml.safe_load(text) or {}
    if not isinstance(document, Mapping):
        raise ValueError('a parameter file must be a YAML mapping of node names')
    merged: Dict[str, object] = {}
    base = node_name.rsplit('/', 1)[-1]
    for key in ('/**', base, '/' + base, node_name):
        block = document.get(key)
        if isinstance(block, Mapping) and isinstance(block.get('ros__parameters'), Mapping):
            merged.update(flatten(block['ros__parameters']))
    return merged

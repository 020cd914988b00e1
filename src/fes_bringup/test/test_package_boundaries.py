"""
The arrows between packages are the ones docs/contracts.md allows, read from the source.

Every import statement of every package (tests included) is parsed, not run; an import of another
package of the stack must be listed for the importing package below, which is the table of
docs/contracts.md ("Imports between packages"). Algorithm modules must not import rclpy.
"""

import ast
import pathlib
from typing import Dict, Iterator, Set, Tuple


SRC = pathlib.Path(__file__).resolve().parents[2]
PACKAGES = ('fes_common', 'fes_msgs', 'fes_sensors', 'fes_stimulator', 'fes_plant_sim',
            'fes_control', 'fes_recording', 'fes_bringup')
BASE = {'fes_common', 'fes_msgs'}
# What each package's code may import of the others: a package name allows all of it, a dotted
# name that module (or subpackage) only.
ALLOWED: Dict[str, Set[str]] = {
    'fes_common': set(),
    'fes_msgs': set(),
    'fes_sensors': BASE,
    'fes_stimulator': BASE,
    'fes_plant_sim': BASE,
    # The quiet-standing controller is model based: gravity compensation with the 12-DOF model,
    # the plant's muscle model inverted to turn torques into pulse widths, the patient's curves.
    'fes_control': BASE | {'fes_plant_sim.quiet_standing', 'fes_plant_sim.muscles',
                           'fes_plant_sim.patient'},
    'fes_recording': BASE | {'fes_control', 'fes_plant_sim'},
    'fes_bringup': set(PACKAGES) - {'fes_bringup'},
}
# Tests may also use what exercises the package from outside.
TEST_ALLOWED: Dict[str, Set[str]] = {
    'fes_msgs': {'fes_common'},
    'fes_control': {'fes_plant_sim', 'fes_sensors', 'fes_stimulator'},
    'fes_recording': {'fes_sensors', 'fes_stimulator'},
}


def imports(path: pathlib.Path) -> Iterator[Tuple[int, str, Tuple[str, ...]]]:
    """
    Yield (line, module, names) of every absolute import in a file, nested ones included.

    ``names`` are the dotted names a ``from`` import brings in (``fes_plant_sim.muscles`` for
    ``from fes_plant_sim import muscles``); empty for a plain ``import``.
    """
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, ()
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.lineno, node.module, tuple(f'{node.module}.{a.name}' for a in node.names)


def allowed(module: str, rules: Set[str]) -> bool:
    """Return whether ``module`` is a listed package or lies under a listed module."""
    return any(module == rule or module.startswith(rule + '.') for rule in rules)


def forbidden_imports() -> Iterator[str]:
    """Yield 'file:line: module' for every import that crosses a boundary it may not cross."""
    for package in PACKAGES:
        for path in sorted((SRC / package).rglob('*.py')):
            test = 'test' in path.relative_to(SRC / package).parts[:-1]
            rules = ALLOWED[package] | (TEST_ALLOWED.get(package, set()) if test else set())
            for line, module, names in imports(path):
                top = module.split('.')[0]
                if top not in PACKAGES or top == package or allowed(module, rules):
                    continue
                if names and all(allowed(name, rules) for name in names):
                    continue
                yield f'{path.relative_to(SRC)}:{line}: {module}'


def test_every_import_between_packages_is_allowed_by_the_contract() -> None:
    bad = list(forbidden_imports())
    assert not bad, 'imports that docs/contracts.md does not allow:\n' + '\n'.join(bad)


def test_the_table_is_the_one_in_docs_contracts() -> None:
    text = (SRC.parent / 'docs' / 'contracts.md').read_text()
    for package in PACKAGES:
        row = next((line for line in text.splitlines() if line.startswith(f'| {package} |')),
                   None)
        assert row is not None, f'docs/contracts.md has no row for {package}'
        listed = {name.strip(' `') for name in row.split('|')[2].split(',')} - {'', '-'}
        expected = ALLOWED[package] if package != 'fes_bringup' else {'all of the above'}
        assert listed == expected, package

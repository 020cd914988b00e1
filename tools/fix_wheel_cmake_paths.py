"""Rewrite the build machine's Python paths in the ROS wheels' exported CMake files.

The ros-jazzy-* wheels on PyPI were built in a manylinux image, and the CMake files they export
(``$VIRTUAL_ENV/share/**/*.cmake``) name that image's Python include directory and numpy include
directory. A rosidl package built against them (fes_msgs) needs the local ones instead. See
../shared/docs/ros2-jazzy-from-pypi.md. Idempotent: a second run changes nothing.
"""

import pathlib
import sys
import sysconfig

import numpy

BUILD_MACHINE_PATHS = {
    '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include': numpy.get_include(),
    '/opt/python/cp311-cp311/include/python3.11': sysconfig.get_paths()['include'],
}


def fix(prefix: pathlib.Path) -> int:
    """Rewrite every exported CMake file under ``prefix/share``; return how many changed."""
    changed = 0
    for cmake_file in (prefix / 'share').rglob('*.cmake'):
        text = cmake_file.read_text()
        fixed = text
        for old, new in BUILD_MACHINE_PATHS.items():
            fixed = fixed.replace(old, new)
        if fixed != text:
            cmake_file.write_text(fixed)
            changed += 1
    return changed


if __name__ == '__main__':
    count = fix(pathlib.Path(sys.prefix))
    print(f'fix_wheel_cmake_paths: {count} CMake files rewritten under {sys.prefix}/share')

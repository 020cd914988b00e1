"""
The installed parameter files: config/ of the source tree, installed by the package that owns it.

Each package installs its part of config/ into its share directory (``setup.py`` data_files):
fes_plant_sim the patients, fes_control the controllers, fes_stimulator the stimulator, fes_sensors
the sensors. Code finds them through the ament index, so a workspace built with or without
``--symlink-install``, or a package installed from a release, finds the same files.
"""

import pathlib

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError


class ConfigNotFound(FileNotFoundError):
    """A parameter file or directory that no installed package provides."""


def config_path(package: str, *parts: str) -> pathlib.Path:
    """Return ``share/<package>/config/<parts...>``; raise ConfigNotFound if it does not exist."""
    try:
        share = pathlib.Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise ConfigNotFound(f"package '{package}' is not installed (is the workspace built "
                             'and sourced?)') from None
    path = share.joinpath('config', *parts)
    if not path.exists():
        raise ConfigNotFound(f'{path} does not exist (installed by {package}: is the workspace '
                             'built?)')
    return path

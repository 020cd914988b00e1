"""Session naming and the software identity recorded with every session."""

import datetime
import pathlib
import re
import subprocess
from typing import Dict, Optional

_SAFE_NAME = re.compile(r'^[A-Za-z0-9_.-]+$')


def default_session_name(now: Optional[datetime.datetime] = None) -> str:
    """Return ``session_YYYYmmddTHHMMSSZ`` for the given (default: current) UTC time."""
    moment = now or datetime.datetime.now(datetime.timezone.utc)
    return moment.strftime('session_%Y%m%dT%H%M%SZ')


def session_path(output_dir: str, session_name: str, directory: bool = False) -> pathlib.Path:
    """
    Return a new path ``<output_dir>/<session_name>.mcap`` (a bag directory: without .mcap).

    An existing recording (file or bag directory) is never overwritten: a suffix ``_2``,
    ``_3``, ... is added.
    """
    if not _SAFE_NAME.match(session_name):
        raise ValueError(f"session name '{session_name}' may only hold letters, digits, '_.-'")
    parent = pathlib.Path(output_dir)
    parent.mkdir(parents=True, exist_ok=True)

    def taken(stem: str) -> bool:
        return (parent / stem).exists() or (parent / f'{stem}.mcap').exists()
    stem, index = session_name, 2
    while taken(stem):
        stem = f'{session_name}_{index}'
        index += 1
    return parent / (stem if directory else f'{stem}.mcap')


def software_identity(source_dir: Optional[str] = None) -> Dict[str, str]:
    """
    Return the package version and the git revision of the source tree (if it is a checkout).

    ``git_dirty`` is 'true' when tracked files differ from the revision, so a recording made
    with uncommitted code says so.
    """
    from importlib import metadata
    try:
        version = metadata.version('fes_control')
    except metadata.PackageNotFoundError:
        version = 'unknown'
    here = source_dir or str(pathlib.Path(__file__).resolve().parent)
    identity = {'fes_control_version': version, 'git_revision': 'unknown', 'git_dirty': 'unknown'}
    try:
        revision = subprocess.run(['git', '-C', here, 'rev-parse', 'HEAD'], capture_output=True,
                                  text=True, timeout=5.0, check=True).stdout.strip()
        status = subprocess.run(
            ['git', '-C', here, 'status', '--porcelain', '--untracked-files=no'],
            capture_output=True, text=True, timeout=5.0, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return identity
    identity['git_revision'] = revision
    identity['git_dirty'] = 'true' if status.strip() else 'false'
    return identity

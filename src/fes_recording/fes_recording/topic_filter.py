"""Which topics a recorder takes: include and exclude regular expressions over full names."""

import re
from typing import Sequence


class TopicFilter:
    """
    Accept a topic when it matches an include pattern (or there are none) and no exclude one.

    Patterns are Python regular expressions matched against the whole topic name (re.fullmatch),
    as rosbag2's ``--regex`` / ``--exclude-regex`` do against the fully qualified name.
    """

    def __init__(self, include: Sequence[str] = (), exclude: Sequence[str] = ()) -> None:
        try:
            self._include = [re.compile(p) for p in include if p]
            self._exclude = [re.compile(p) for p in exclude if p]
        except re.error as error:
            raise ValueError(f"bad topic pattern '{error.pattern}': {error}") from None

    def accepts(self, topic: str) -> bool:
        """Return whether ``topic`` (fully qualified, e.g. ``/stim/command``) is recorded."""
        if self._include and not any(p.fullmatch(topic) for p in self._include):
            return False
        return not any(p.fullmatch(topic) for p in self._exclude)

"""
``./fes session``: the main job, a simulated closed-loop session of the whole graph.

The whole graph (issue 6) is not assembled yet. Until it is, this runs the end-to-end slice that
exists and says so.
"""

import sys


def main() -> int:
    """Run the end-to-end slice that exists."""
    print('fes session: the closed-loop graph (supervisor, controllers) is not built yet.')
    print('Nothing end-to-end to run yet; `./fes test` exercises the message layer over DDS.')
    return 0


if __name__ == '__main__':
    sys.exit(main())

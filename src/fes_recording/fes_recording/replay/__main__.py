"""``python -m fes_recording.replay``: see ``fes_recording.replay.cli``."""

import sys

from fes_recording.replay.cli import main

sys.exit(main())

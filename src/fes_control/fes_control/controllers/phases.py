"""
The phases of the sit-stand-sit task, as the controllers and the supervisor use them.

Plain integers (the values of the fes_msgs/Phase constants, from fes_common.contract), so the
controllers and the supervisor stay free of ROS imports; a test checks them against the message.
"""

from fes_common.contract import BUCKLE1, BUCKLE2, ESTOP, FAULT, PHASE_NAMES, SIT_DOWN
from fes_common.contract import SIT_DOWN_PHASES, SITTING, STANDING, STANDING_PHASES, STANDING_UP

NAMES = dict(enumerate(PHASE_NAMES))

__all__ = ['BUCKLE1', 'BUCKLE2', 'ESTOP', 'FAULT', 'NAMES', 'SIT_DOWN', 'SIT_DOWN_PHASES',
           'SITTING', 'STANDING', 'STANDING_PHASES', 'STANDING_UP']

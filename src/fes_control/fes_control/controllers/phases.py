"""
The phases of the sit-stand-sit task, the values of the fes_msgs/Phase constants.

Kept here as plain integers so that the controllers and the supervisor stay free of ROS imports;
test_phases.py checks them against the generated message.
"""

SITTING = 0
STANDING_UP = 1
STANDING = 2
BUCKLE1 = 3
BUCKLE2 = 4
SIT_DOWN = 5
FAULT = 6
ESTOP = 7

NAMES = {
    SITTING: 'SITTING', STANDING_UP: 'STANDING_UP', STANDING: 'STANDING', BUCKLE1: 'BUCKLE1',
    BUCKLE2: 'BUCKLE2', SIT_DOWN: 'SIT_DOWN', FAULT: 'FAULT', ESTOP: 'ESTOP',
}

SIT_DOWN_PHASES = (BUCKLE1, BUCKLE2, SIT_DOWN)
STANDING_PHASES = (STANDING_UP, STANDING)

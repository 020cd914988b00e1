# The phase of the sit-stand-sit task, as decided by the supervisor (latched on `phase`).
# The sitting-down phases BUCKLE1, BUCKLE2 and SIT_DOWN are the sub-phases of paper 002's ONZOFF
# controller; the On/Off and open-loop sit-down controllers run in BUCKLE2 and end in SIT_DOWN too.

uint8 SITTING = 0       # seated, no stimulation
uint8 STANDING_UP = 1   # open-loop ramp of quadriceps and gluteal stimulation until upright
uint8 STANDING = 2      # upright, standing controller active
uint8 BUCKLE1 = 3       # sit-down start: quadriceps/gluteal ramp down, hamstrings up, until the knees unlock
uint8 BUCKLE2 = 4       # controlled descent (On/Off or ONZOFF switching in the knee state space)
uint8 SIT_DOWN = 5      # near the seat: all channels ramp to zero
uint8 FAULT = 6         # a sensor or stimulator fault; stimulation follows the fault table of the README
uint8 ESTOP = 7         # emergency stop: output stopped, re-arm required

std_msgs/Header header
uint8 phase             # one of the constants above
uint8 previous_phase    # the phase before this one (equal to phase for the first message)
string reason           # why the supervisor entered this phase, for people reading a log

# A request for the stimulation of all 8 channels, from the controller of the current phase.
# The stimulator node enforces its safety envelope on every command: these are requests, not what
# reaches the patient (that is on `stim/state`). Index 0 is channel 1 ... index 7 is channel 8;
# config/stimulator/ maps channels to muscles and sides.

uint8 NUM_CHANNELS = 8

std_msgs/Header header      # stamp: time of the sensor sample this command answers (for staleness checks)
string source               # the controller that produced this command (e.g. "onzoff"); exactly one is active
uint8 phase                 # the fes_msgs/Phase constant this command was computed for
uint32 sequence             # increments by one per command from one source
float32[8] pulse_width_us   # pulse width per channel, microseconds (0 = off); NaN/inf/negative are rejected
float32[8] current_ma       # pulse amplitude per channel, milliamperes (0 = off)

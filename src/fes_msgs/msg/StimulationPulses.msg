# The pulses a stimulator (the emulated device) actually delivers, per channel, from the bytes it
# received on its serial link. This is what the simulated plant's muscles respond to.

std_msgs/Header header
float32[8] pulse_width_us       # delivered pulse width per channel, microseconds (0 = no pulses)
float32[8] current_ma           # delivered current per channel, milliamperes
uint8[8] pulses_per_period      # 0 off, 1 single, 2 doublet, 3 triplet
float32[8] frequency_hz         # pulse (group) repetition frequency per channel, Hz (low-frequency channels lower)

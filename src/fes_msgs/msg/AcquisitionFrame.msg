# One frame of raw counts from an acquisition board (or the simulated plant standing in for it):
# what the hardware gives before calibration. Channel meaning, offset and gain come from config.

std_msgs/Header header          # stamp: sampling instant
string board                    # "goniometer", "insole", "gyro" or "handle"
uint32 sequence                 # frame counter of the board (wraps at 2^32)
int32[] counts                  # raw ADC counts per channel, in the board's channel order

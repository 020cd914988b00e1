# The health of one sensor node's signals (published on `sensors/health`, reliable, latched).

std_msgs/Header header
string sensor                   # node/board name, e.g. "goniometer"
bool healthy                    # true when every signal has flags == 0
SignalHealth[] signals
uint32 frames_received          # valid frames since start
uint32 frames_corrupted         # frames that failed sync or checksum
uint32 frames_dropped           # frames missing by sequence counter
uint32 nonfinite_samples        # NaN/inf samples
uint32 out_of_range_samples     # samples outside their physiological range
uint32 disconnects              # times the board vanished

# Both insoles at one sample instant (published on `insoles`, sensor-data QoS).

std_msgs/Header header          # frame_id: the foot frame family, from parameters
FootForce left
FootForce right

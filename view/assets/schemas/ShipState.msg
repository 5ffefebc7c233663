# One ship at one step: the columns of a telemetry.csv row, in its order.
# ROS 2 message definition; telemetry.mcap carries it CDR-encoded (little endian).
uint64 step        # fleet step
float64 t          # simulated time of the step, s
uint32 ship        # ship id (1 = first follower; the leader is the last)
float64 x          # position east, m
float64 y          # position north, m
float64 vx         # velocity east, m/s
float64 vy         # velocity north, m/s
float64 dx         # deviation from the leader, east, m
float64 dy         # deviation from the leader, north, m
float64 ddx        # rate of the deviation, east, m/s
float64 ddy        # rate of the deviation, north, m/s
uint8 mode         # 0 normal, 1 degraded, 2 hold, 3 stopped
uint8 leader_hops  # hops from the leader over live links; 255 without a path
float64 psi        # heading, rad, counter-clockwise from east; 0 under the point model
float64 r          # yaw rate, rad/s; 0 under the point model

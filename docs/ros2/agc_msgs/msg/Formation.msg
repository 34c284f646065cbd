# A follower's formation state from its telemetry (eqs. 17-19): range and bearing to the
# leader, their set-points, the errors, the gain.
std_msgs/Header header
string robot
float64 z_m
float64 theta_rad
float64 z0_m
float64 theta0_rad
float64 z_error_m
float64 theta_error_rad
float64 gain_k_per_s
bool target_lost

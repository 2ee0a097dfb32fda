# One sampled gait cycle as compact row-major arrays, for the batch services of the
# optimiser's service loop and packed get_pattern answers (a JointTrajectory of ~1000
# points costs milliseconds to build and parse in Python; these arrays cost microseconds).

string[] coordinate_names     # the columns: the six URDF joints, then hip_x, hip_z, trunk_pitch (any order, each once)
float64[] time                # sample times from the cycle start, s (N)
float64[] positions           # N x columns row-major: rad (joints, trunk_pitch), m (hip_x, hip_z; world frame)
float64[] velocities          # N x columns row-major: rad/s, m/s
float64[] accelerations       # N x columns row-major: rad/s^2, m/s^2
uint8[] right_foot_phase      # GaitPattern.PHASE_* per sample
uint8[] left_foot_phase       # GaitPattern.PHASE_* per sample
string robot_model_fingerprint  # sha256 of the robot model's numbers the cycle was planned for

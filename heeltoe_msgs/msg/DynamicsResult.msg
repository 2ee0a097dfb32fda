# Inverse dynamics of one sampled cycle (Section 3). Arrays of per-sample rows are row-major.

string[] joint_names          # URDF joint names, the column order of effort
float64[] time                # sample times from the cycle start, s
float64[] effort              # joint torques, N m, N x 6 row-major
float64[] right_wrench        # right foot ground reaction (Fx N, Fz N, My N m) per sample, N x 3, about the right sole point, world axes
float64[] left_wrench         # the same for the left foot
float64[] zmp_kinematic       # ZMP from the motion (Eq. 15), world x, m
float64[] zmp_reaction        # ZMP from the ground reactions (Eq. 16 at the actual contact points), world x, m
float64[] support_min         # rear end of the support interval, world x, m
float64[] support_max         # front end of the support interval, world x, m
float64[] foot_point_height   # world z of each foot's sole, heel and toe points, m, N x 2 x 3 row-major (right, left)
bool[] feasible               # per sample: the contact forces are physical (push only, inside friction, CoP under the foot)
string[] infeasibility_reasons  # distinct reasons over the cycle
string double_support_split   # "pseudoinverse" or "constrained"

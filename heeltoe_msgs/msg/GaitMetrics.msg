# What a gait costs and how stable it is (Eq. 17, 18 with the reading notes' corrections).

float64 energy_per_metre            # positive actuator work per metre walked, J/m (the default energy measure)
float64 energy_per_metre_absolute   # |tau * qdot| integrated per metre walked, J/m
float64 net_work_per_metre          # signed tau * qdot integrated per metre, J/m (about 0 for a periodic gait)
float64 stability_margin            # min over the cycle of the ZMP's distance inside the support interval, m (negative: outside)
bool feasible                       # false when any penalty applies
string[] infeasibility_reasons      # one human-readable reason per violated constraint
string[] joint_names                # URDF joint names, the order of the two arrays below
float64[] peak_torque               # max |tau| per joint over the cycle, N m
float64[] peak_power                # max |tau * qdot| per joint over the cycle, W
string double_support_split         # "pseudoinverse" (Eq. 14) or "constrained"
string constraints                  # what `feasible` counts: "realisable" (every realisability check) or "paper" (the three printed penalties)
bool realisable                     # every realisability check (heeltoe_optimizer.realisability) ran and passed: the robot can execute it
string[] checks_passed              # kinds of the realisability checks passed, e.g. "zmp_margin", "contact_forces", "joint_position"
string[] realisability_reasons      # one per failed realisability check: kind, amount and the first time it fails

# Defaults of the dynamics node; SI units.
dynamics_node:
  ros__parameters:
    urdf_path: ""                       # empty: the SURENA III planar URDF shipped with heeltoe_planner
    plan_topic: planned_gait            # heeltoe_msgs/GaitPattern from the planner node
    double_support_split: constrained   # "constrained" (Fz >= 0, friction, CoP under the foot; least torque) or "pseudoinverse" (Eq. 14, the paper's; not physically consistent)
    friction_coefficient: 0.6           # Coulomb mu of the constrained split
    rate_consistency_tolerance: 0.5     # largest |change - trapezoid integral of its rate| per step, as a fraction of a step at peak rate: catches wrong units or stale derivatives; planned 200 Hz gaits reach 0.23
    minimum_samples: 10                 # a shorter trajectory is refused

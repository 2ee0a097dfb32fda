# Defaults of the dynamics node; SI units.
/**:                               # any node name: renamed and repeated nodes find these too
  ros__parameters:
    urdf_path: ""                       # empty: the SURENA III planar URDF shipped with heeltoe_planner
    plan_topic: planned_gait            # heeltoe_msgs/GaitPattern from the planner node
    double_support_split: constrained   # "constrained" (Fz >= 0, friction, CoP under the foot; least torque) or "pseudoinverse" (Eq. 14, the paper's; not physically consistent)
    friction_coefficient: 0.6           # Coulomb mu of the constrained split
    rate_consistency_tolerance: 0.5     # largest |change - trapezoid integral of its rate| per step, as a fraction of a step at peak rate: catches wrong units or stale derivatives; planned 200 Hz gaits reach 0.23
    minimum_samples: 10                 # a shorter trajectory is refused
    playback_rate: 1.0                  # multiple of real time at which a plan's samples are published (stamps follow)
    max_cycles_per_batch: 1000          # compute_dynamics cycles in one request (a GA generation is 100); more is refused before reading
    max_samples_per_batch: 1000000      # samples summed over a compute_dynamics request; more is refused before reading

# Defaults of the planner node. The gait defaults are Table 3 of Sadedel et al. for the
# shipped SURENA III model (leg length L_an + L_sh + L_th = 0.813 m) at 1 km/h; SI units.
/**:                               # any node name: renamed and repeated nodes find these too
  ros__parameters:
    urdf_path: ""                  # empty: the SURENA III planar URDF shipped with heeltoe_planner
    plan_topic: planned_gait       # heeltoe_msgs/GaitPattern, transient local: late joiners get the latest plan
    publish_default_plan: true     # plan the default gait at start-up and publish it
    min_knee_angle: 0.001          # rad; a knee straighter than this is an inverse-kinematics failure
    # Bounds on the work of one request, refused with the reason before anything is planned.
    # Measured at 57,600 samples: planning peaks at ~1.1 kB per sample, a plan_gait message adds ~0.7 kB and
    # ~0.25 ms per sample (loaded 2-core machine), so the bound below costs at most ~40 MB and a few seconds.
    max_samples_per_cycle: 20000   # 100 s of walking at 200 Hz, or 2.88 s (1 km/h Table 3 cycle) at ~7 kHz
    max_gaits_per_batch: 1000      # plan_gaits entries; a GA generation is 100 (Eq. 19)
    max_samples_per_batch: 1000000 # summed over a plan_gaits batch (each entry counted up to max_samples_per_cycle)
    default_gait:
      speed: 0.2777777777777778    # m/s (1 km/h)
      step_length: 0.4             # D_c, m
      q_ff: 0.17453292519943295    # 10 deg: front-foot toe-up pitch at heel strike, rad
      q_fm: 0.0                    # swing-foot pitch at T_d + T_sm, rad
      q_fb: 0.17453292519943295    # 10 deg: rear-foot pitch at the end of double support, rad
      x_ed: 0.06                   # 0.15 D_c, m
      x_sd: 0.04                   # 0.1 D_c, m
      hip_height_min: 0.70731      # 0.87 * 0.813 m
      hip_height_max: 0.7317       # 0.9 * 0.813 m
      double_support_ratio: 0.4    # T_d / T_c
      swing_mid_ratio: 0.4         # T_sm / T_s
      heel_roll_ratio: 0.3         # T_dm1 / T_d
      toe_roll_start_ratio: 0.7    # T_dm2 / T_d
      swing_height: 0.1            # z_am, m
      swing_mid_x_ratio: 0.5       # x_am / D_c (the printed D_c/2)
      sample_rate: 200.0           # Hz

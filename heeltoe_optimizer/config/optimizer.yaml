# Defaults of the optimiser node; SI units.
/**:                               # any node name: renamed and repeated nodes find these too
  ros__parameters:
    urdf_path: ""                       # empty: the SURENA III planar URDF shipped with heeltoe_planner
    evaluation: service_loop            # "service_loop" (planner and dynamics services) or "in_process"
    planner_service: plan_gaits         # heeltoe_msgs/PlanGaits
    dynamics_service: compute_dynamics  # heeltoe_msgs/ComputeDynamics
    service_timeout: 60.0               # s, deadline of one batch call
    service_retries: 2                  # further attempts after a missed deadline
    service_availability_timeout: 5.0   # s a service may be absent from the ROS graph (before or during a call) before the attempt fails: a dead server is given up in about 3 x this plus the DDS lease
    service_loop_chunk_size: 20         # gaits per plan_gaits / compute_dynamics call: a generation goes in chunks, the next planned while the last is computed and scored
    max_concurrent_goals: 1             # goals running at once (1..3); more, or one identical to a running goal, is aborted at once with the reason
    min_goal_speed: 0.1                 # m/s; a goal outside [min, max] is refused: slower cycles grow long (12 s at 0.6 m steps), faster ones are too short to plan at 200 Hz
    max_goal_speed: 2.0                 # m/s
    max_population_size: 1000           # a larger goal population_size is refused before any allocation
    max_goal_generations: 1000          # a larger goal max_generations is refused
    max_goal_evaluations: 100000        # population_size * max_generations above this is refused (about a day of evaluation)
    max_gaits_per_evaluation: 1000      # evaluate_gaits entries in one request; more is refused
    population_size: 100                # Eq. 19; = heeltoe_optimizer.genetic.PAPER_POPULATION_SIZE (a test keeps them equal)
    crossover_probability: 0.8          # Eq. 19
    mutation_probability: 0.2           # Eq. 19
    max_generations: 100                # = heeltoe_optimizer.genetic.DEFAULT_MAX_GENERATIONS (the paper gives none)
    patience: 15                        # generations without improvement before stopping
    double_support_split: constrained   # "constrained" (physical contact forces, least torque) or "pseudoinverse" (Eq. 14, the paper's; not physically consistent)
    friction_coefficient: 0.6           # Coulomb mu of the constrained split and of the contact-force check
    constraints: realisable             # "realisable" (every realisability check, feasibility-first ranking) or "paper" (only the paper's three printed penalties)
    zmp_margin: 0.01                    # m the ZMP must keep inside the support: an ASSUMED 10 mm, ~4 % of SURENA III's 262 mm sole (see realisability.py)
    seed_reference_gaits: true          # under "realisable", start the GA from Table 3's gait and a stable reference gait too
    energy_measure: positive            # "positive" (energy consumed), "absolute" or "signed"
    knee_min_angle: 0.08726646259971647 # 5 deg, rad: the paper's singularity penalty
    power_limit: 400.0                  # W per joint: an ASSUMED actuator limit (the paper gives none; see penalties.py)
    sample_rate: 200.0                  # Hz of the evaluated cycles
    in_process_workers: 0               # processes for in_process evaluation (0: all cores, 1: serial)
    results_file: output/optimisation_results.jsonl
    pattern_store: ""                   # SQLite pattern store to put each optimum into; empty: none
    physics_check: all                  # MuJoCo check of each stored pattern's complete walk first: "all" (optima and front members), "optima" (front members stored unverified; the check costs ~0.5-1 s a member at 1 km/h), "none"; unchecked patterns are served only with allow_unverified
    physics_check_cycles: 2             # gait cycles of the checked complete walk: the pattern server's served_cycles (its default 2)
    checkpoint_dir: output/checkpoints
    feedback_subscribers: 0             # before a goal's first generation, wait until this node has discovered this many feedback subscribers (e.g. a recorder); 0: do not wait
    feedback_subscriber_wait: 10.0      # s, longest such wait; the goal then runs anyway (with a warning)

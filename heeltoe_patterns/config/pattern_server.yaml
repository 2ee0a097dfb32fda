# Defaults of the pattern server node; SI units.
/**:                               # any node name: renamed and repeated nodes find these too
  ros__parameters:
    urdf_path: ""                       # empty: the SURENA III planar URDF shipped with heeltoe_planner
    store_path: output/patterns.sqlite3 # the pattern store (heeltoe_patterns.pattern_store); missing at start-up: exit 2
    exact_speed_tolerance: 1.0e-6       # m/s: a stored speed this close to the request counts as exact
    controller_output: once             # "none", "once" (publish each served pattern's complete walk) or "stream" (in chunks)
    controller_topic: joint_trajectory_controller/joint_trajectory  # trajectory_msgs/JointTrajectory for ros2_control's JTC
    served_cycles: 2                    # gait cycles of the served complete walk, between its start and its stop
    stream_rate: 10.0                   # Hz: chunks per second in "stream" mode, each from its time to the walk's end
    stream_lead: 0.1                    # s from the request to the stream's first sample
    answer_cache: true                  # reuse a repeated get_pattern answer while the store is unchanged (any commit empties it)
    request_queue_depth: 200            # requests kept per service (KEEP_LAST); beyond it DDS drops the oldest
    request_deadline: 1.0               # s: a request that waited longer in the queue is answered at once with success=false and the reason (0: never)
    request_abandon_after: 5.0          # s: a request that waited longer is dropped without an answer (its client has given up; 0: never)

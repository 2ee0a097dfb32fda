# Defaults of the recorder node; SI units.
/**:                               # any node name: renamed and repeated nodes find these too
  ros__parameters:
    output_dir: ""                      # the recording folder; empty: output/bags/recording_<UTC time>
    storage: mcap                       # "mcap" (Jazzy's default) or "sqlite3"
    segment_seconds: 10.0               # s of messages per segment before the next one starts
    segment_megabytes: 64.0             # MiB of payload per segment at most
    flush_seconds: 1.0                  # s between pushes of the open segment's data to its file
    status_seconds: 1.0                 # s between log lines of messages recorded per topic (only when they changed)
    topics:                             # topic name per recorded stream; empty: not recorded
      planned_gait: planned_gait                        # heeltoe_msgs/msg/GaitPattern, transient local
      joint_states: joint_states                        # sensor_msgs/msg/JointState with efforts
      right_foot_wrench: right_foot_wrench              # geometry_msgs/msg/WrenchStamped
      left_foot_wrench: left_foot_wrench                # geometry_msgs/msg/WrenchStamped
      zmp: zmp                                          # geometry_msgs/msg/PointStamped
      zmp_kinematic: zmp_kinematic                      # geometry_msgs/msg/PointStamped
      walk_markers: walk_markers                        # visualization_msgs/msg/MarkerArray: stick figure, ZMP, support
      robot_description: robot_description              # std_msgs/msg/String: the URDF, transient local
      optimizer_feedback: optimize_gait/_action/feedback  # heeltoe_msgs/action/OptimizeGait_FeedbackMessage
      controller_trajectory: joint_trajectory_controller/joint_trajectory  # trajectory_msgs/msg/JointTrajectory from the pattern server

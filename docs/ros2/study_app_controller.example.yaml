# ROS 2 parameters of study_app_controller for a typical omni base beside Nav2 (docs/ros2.md).
#   study-app robot --ros2 --params-file docs/ros2/study_app_controller.example.yaml \
#       --param rotation:=false          # --param and --ros-args -p override this file
study_app_controller:
  ros__parameters:
    # the 2 x 2 condition (the study app sets it over its link before every task)
    rotation: true
    slide: true
    # REP 105 frames of the base
    map_frame: map
    odom_frame: odom
    base_frame: base_link
    laser_frame: base_laser
    # where the LiDAR sits on the body (base_link -> base_laser), m and rad: measure it;
    # a wrong mount puts the walls where people would be
    laser_x_m: 0.18
    laser_y_m: 0.0
    laser_yaw_rad: 0.0
    # tf: the mount from TF (base_link -> base_laser on /tf_static) where tf2_ros is
    # importable, falling back to the three above; parameters: always the three above
    laser_mount_source: tf
    # topics: the driver's names on the left of a remap are yours; ours stay out of Nav2's way
    scan_topic: scan
    odom_topic: odom
    cmd_vel_topic: cmd_vel
    cmd_vel_stamped: false           # true for drivers that take geometry_msgs/TwistStamped
    pose_topic: study_app/pose       # not amcl_pose: AMCL publishes there
    goal_topic: study_app/goal_pose  # not goal_pose: RViz's goal then moves Nav2 only
    initialpose_topic: initialpose   # shared with AMCL on purpose: one "2D Pose Estimate"
    ground_truth_topic: ""           # sim-base only
    # "external": the pose from Nav2's AMCL (our filter is set to each of its poses)
    localisation: internal
    external_pose_topic: amcl_pose
    # a motion-capture system's geometry_msgs/PoseStamped of the participant (map frame):
    # recorded as person_truth, the outside truth the app then measures the crossing on
    mocap_topic: ""

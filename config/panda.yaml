# Parameters of the ik_service node for a 7-DOF arm: Franka Emika Panda, solving full
# 6-D poses of its tool centre point. Copy it for another arm and change the robot,
# base_frame and tip_frame.
#   ros2 launch ik_service ik_service.launch.py params_file:=<this file>
#   ik_node --ros-args --params-file config/panda.yaml
# The URDF comes from example-robot-data (ros-jazzy-example-robot-data, or the pip
# package example-robot-data, found in its cmeel.prefix).
/**/ik_service:
  ros__parameters:
    robot_description_file: package://example-robot-data/robots/panda_description/urdf/panda.urdf
    # Its SRDF: the pairs of links that never or always touch are not checked.
    robot_description_semantic_file: package://example-robot-data/robots/panda_description/srdf/panda.srdf
    base_frame: panda_link0
    # The TCP between the fingers, 0.1034 m beyond the flange (the default tip too: the
    # fingers are skipped). The fingers stay locked at 0.
    tip_frame: panda_hand_tcp
    solver:
      method: levenberg_marquardt
      damping: -1.0  # the method's own default (config/ik_service.yaml)
      max_iterations: 100
      position_tolerance: 1.0e-6
      orientation_tolerance: 1.0e-6
      # [s] per solve, restarts included: an unreachable target takes this long.
      timeout: 0.05
      # Restart from random configurations until the timeout (TRAC-IK's default), so a
      # request without a seed, which starts from the last solution, is solved too.
      max_restarts: 100000
      random_seed: 42
      # [m/rad] 1.0: full 6-D poses (0 would leave the orientation free).
      orientation_weight: 1.0
      solution_choice: first
    following:
      max_joint_step: 0.0
      publish_best_effort: false
      joint_states_output_topic: joint_states
      joint_states_input_topic: ""
    collision:
      # true: collision-free answers only (self-collisions, and the obstacles of
      # ~/obstacles), about 3x the solve time (benchmark/results/collision.md); a request
      # can ask for it either way (SolveIK's collisions).
      avoid: false
      padding: 0.0
      package_dirs: ""
    markers:
      max_rate: 10.0

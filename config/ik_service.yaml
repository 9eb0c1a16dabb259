# Parameters of the ik_service node on the bundled 2-link planar arm.
# Use: ik_node --ros-args --params-file config/ik_service.yaml
# Every parameter can also be set live: ros2 param set /ik_service <name> <value>
ik_service:
  ros__parameters:
    # URDF XML of the robot. "" = take robot_description_file, else the topic.
    robot_description: ""
    # Path to a URDF file. "" = the bundled config/two_link.urdf when
    # robot_description is empty and nothing arrives on the topic.
    robot_description_file: ""
    # std_msgs/String topic (reliable, transient-local) carrying the URDF, as
    # robot_state_publisher publishes it. Read-only.
    robot_description_topic: /robot_description
    # Frame that targets and the solution are expressed in. "" = URDF root link.
    base_frame: ""
    # Frame to place on the target. "" = the end of the longest chain (tool0 here).
    tip_frame: ""
    solver:
      # jacobian_transpose | gauss_newton | damped_least_squares |
      # levenberg_marquardt | newton
      method: levenberg_marquardt
      # Damping of the chosen method (lambda of damped least squares, initial
      # lambda of Levenberg-Marquardt, initial r of regularized Newton). >= 0.
      damping: 0.01
      # Largest number of iterations per attempt. >= 1.
      max_iterations: 100
      # Success: position error below this [m]. > 0.
      position_tolerance: 1.0e-6
      # Success: orientation error below this [rad]. > 0.
      orientation_tolerance: 1.0e-6
      # Wall-clock budget of one solve, restarts included [s]. > 0.
      timeout: 0.05
      # Random restarts inside the timeout when an attempt fails. >= 0.
      max_restarts: 10
      # Seed of the restart RNG: the same request gives the same answer.
      random_seed: 42
      # Weight of the orientation error against the position error. 0 =
      # position only, as a planar arm cannot take an arbitrary orientation.
      orientation_weight: 0.0
      # first: return the first solution found; closest: the one closest to the seed.
      solution_choice: first
    following:
      # Largest change of any joint per target update [rad] or [m]. > 0.
      max_joint_step: 0.5
      # On an unreachable target publish the best-effort joints (true) or nothing (false).
      publish_best_effort: false
      # sensor_msgs/JointState topic of the real robot to warm-start from. "" = none.
      joint_states_input_topic: ""

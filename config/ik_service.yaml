# Parameters of the ik_service node, here for the bundled 2-link planar arm (position
# only). For a 6- or 7-DOF arm start from config/panda.yaml (full 6-D poses).
#   ik_node --ros-args --params-file config/ik_service.yaml
# Every parameter but the read-only ones can be set live:
#   ros2 param set /ik_service solver.method newton
# An invalid value is rejected with a reason and the old value kept. The valid ranges
# are those of `ros2 param describe` (ik_service/solvers/options.py's table).
/**/ik_service:
  ros__parameters:
    # URDF XML of the robot. Takes precedence over robot_description_file and the topic.
    robot_description: ""
    # URDF file, as a path or a package:// URI; used when robot_description is "".
    # With both "", the node waits for the robot on robot_description_topic.
    robot_description_file: package://ik_service/config/two_link.urdf
    # Largest robot_description_file (and robot_description_semantic_file) read [bytes];
    # only regular UTF-8 files are read.
    robot_description_file_max_bytes: 8388608
    # std_msgs/String topic (reliable, transient local) carrying the URDF, as
    # robot_state_publisher publishes it: relative, so in the node's namespace. Read-only.
    robot_description_topic: robot_description
    # SRDF XML of the robot: its disable_collisions pairs are not checked for collisions.
    # Takes precedence over robot_description_semantic_file and the topic.
    robot_description_semantic: ""
    # SRDF file, as a path or a package:// URI; used when robot_description_semantic is "".
    robot_description_semantic_file: ""
    # std_msgs/String topic (transient local) of the SRDF, like robot_description. Read-only.
    robot_description_semantic_topic: robot_description_semantic
    # Link the targets (with an empty frame_id) are expressed in. "" = the URDF root link.
    base_frame: ""
    # Link placed on the target. "" = the end of the longest chain that is not a gripper
    # finger (tool0 here).
    tip_frame: ""
    solver:
      # jacobian_transpose | gauss_newton | damped_least_squares |
      # levenberg_marquardt | newton | analytic (closed form where the chain has one)
      method: levenberg_marquardt
      # The method's one knob, in [0, 1e6]: the initial lambda of levenberg_marquardt over
      # 1 + max diag J^T J, the fixed lambda of damped_least_squares, the initial shift r of
      # newton, the bound mu of jacobian_transpose's first step length; gauss_newton
      # ignores it (docs/solvers.md). -1 = the method's own default (0.003 for
      # damped_least_squares and newton, 0.01 for levenberg_marquardt and
      # jacobian_transpose).
      damping: -1.0
      # Iterations (kinematics passes) per attempt, in [1, 100000]; jacobian_transpose
      # takes 50 times as many.
      max_iterations: 100
      # Success: every tip's position error norm below this [m], in [1e-12, 1].
      position_tolerance: 1.0e-6
      # Success: every tip's orientation error norm below this [rad], in [1e-12, pi].
      orientation_tolerance: 1.0e-6
      # Wall-clock budget of one solve, restarts included [s], in [1e-6, 3600].
      timeout: 0.05
      # Attempts from random configurations after the seeded one, within the timeout, in
      # [0, 1e9]. The node's default, 100000, restarts until the timeout; a 2-link arm
      # needs few, and an unreachable target is answered after 10.
      max_restarts: 10
      # Seed of the restarts: the same request gives the same answer.
      random_seed: 42
      # Weight of the orientation error [m/rad], in [0, 1000]. 0 = position only, since a
      # planar arm cannot take an arbitrary orientation.
      orientation_weight: 0.0
      # first: the first solution found; closest: the closest to the seed found
      # within the timeout.
      solution_choice: first
    following:
      # Largest change of a joint per published update [rad] or [m]; 0 = no limit.
      max_joint_step: 0.0
      # On an unreachable target: publish the best-effort joints (true) or nothing (false).
      publish_best_effort: false
      # sensor_msgs/JointState topic the solutions are published on. Read-only.
      # Beside a real robot that publishes /joint_states, set it to another topic
      # (e.g. ik_service/joint_command) and joint_states_input_topic to /joint_states.
      joint_states_output_topic: joint_states
      # sensor_msgs/JointState topic of the real robot to warm-start from; "" = warm
      # start from the last published solution. Read-only. Must differ from the output
      # topic, or the node refuses to start (a feedback loop).
      joint_states_input_topic: ""
    collision:
      # Answer only collision-free configurations (the robot's own links and the
      # obstacles of ~/obstacles and ~/apply_obstacles); a request may override it. The
      # 2-link arm has no collision geometry, so avoidance would be unavailable here.
      avoid: false
      # Clearance every pair keeps when avoiding [m], in [0, 1].
      padding: 0.0
      # Folders holding the packages of package:// collision meshes, separated by ':'
      # (the ament index, pip's cmeel.prefix/share and the folders above the URDF file are
      # searched too).
      package_dirs: ""
    markers:
      # Most MarkerArray updates a second on ~/markers (target, reached pose, error) [Hz];
      # 0 = no markers. Solves and followed targets beyond the rate draw nothing.
      max_rate: 10.0

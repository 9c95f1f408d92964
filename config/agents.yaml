# ROS 2 parameter file of the six consensus agents (consensus_agent/agent_node.py).
#
#   ros2 run consensus_agent agent --ros-args -r __ns:=/robot1 \
#       --params-file $(ros2 pkg prefix consensus_agent)/share/consensus_agent/config/agents.yaml
#
# The per-robot sections are matched by the node's full name, /robot<id>/agent,
# so give the namespace (-r __ns:=/robot<id>) as above; the fleet executable
# (consensus_agent.agent_node:fleet_main) puts each node there by itself.
#
# Units are SI on the ROS side: lengths m, speeds m/s, accelerations m/s^2,
# times s, angles rad. Every parameter left out takes the scenario's value
# (1 px = 1 mm in the paper's scenarios); a value equal to the scenario's keeps
# the scenario's exact value. The shared values below are those of the default
# scenario paper_set1_5pct: with another scenario, change or drop them.
# Adjacency: A[i][j] = 1 means agent i receives agent j's broadcast; the
# default neighbours of robot i are row i of the scenario's matrix.
# Floats are written as 1.0, not 1 (rclpy refuses an int for a double).
/**:
  ros__parameters:
    scenario: paper_set1_5pct
    behaviour: backtracking        # memoryless, peer, backtracking or history
    period: 0.2                    # control period T, s
    ccr: 0.03                      # consensus circle radius, m (30 px)
    v_max: 0.01                    # m/s (2 px/step)
    b1: 5                          # steps
    b2: 10                         # steps
    cmd_vel_stamped: false         # Twist; true: TwistStamped (diff_drive_controller, Nav2)
    odom_topic: odom               # a rosaria2 PatrolBot driver publishes on pose
    scan_topic: scan
    cmd_vel_topic: cmd_vel
    lockstep: false                # true with the simulator node in lock-step
    lockstep_timeout: 5.0          # s
    watchdog_timeout: 0.4          # s, stale odometry or scan stops the robot (zero within 0.5 s)
    executor: events               # events or single

/robot1/agent:
  ros__parameters:
    id: 1

/robot2/agent:
  ros__parameters:
    id: 2

/robot3/agent:
  ros__parameters:
    id: 3

/robot4/agent:
  ros__parameters:
    id: 4

/robot5/agent:
  ros__parameters:
    id: 5

/robot6/agent:
  ros__parameters:
    id: 6
